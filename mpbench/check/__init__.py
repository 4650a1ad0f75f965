"""`mpbench check MODEL`: the contract checker a user runs first, on synthetic scenes of 1, 7
and 64 agents with the task's maps. One module per group of checks: `outputs` (predict against
the task, probability sums, determinism), `torch_inputs` (batch-first example inputs, the
module's outputs and declared scores, predict agreeing with the module), `export` (ONNX),
`compiled` (torch.compile), `coverage` (the MAC counters); `subject` makes the model and the
scenes, `items` the checklist, `model` runs them in order. `run` performs the cheap part
(`contract_checks`) before its suites, so a broken model fails in seconds with the same line.
"""

from mpbench.check.items import EXIT_FAILED, EXIT_OK, Checklist, Item
from mpbench.check.model import check_model, contract_checks, full_checks
from mpbench.check.settings import CheckSettings
from mpbench.check.subject import Subject, open_subject

__all__ = [
    "EXIT_FAILED",
    "EXIT_OK",
    "CheckSettings",
    "Checklist",
    "Item",
    "Subject",
    "check_model",
    "contract_checks",
    "full_checks",
    "open_subject",
]
