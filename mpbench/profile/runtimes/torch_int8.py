"""`torch-int8`: torch's dynamic quantisation (`torch.ao.quantization.quantize_dynamic`) of the
module's `nn.Linear` and `nn.LSTM` layers to qint8, on a deep copy (the model keeps its fp32
module). Deprecated in torch 2.13 but present: its deprecation warnings are caught and noted in
the details. CPU only; unavailable where no layer quantises. Not exact: its difference from
torch eager at `PARITY_AGENTS` is recorded as information.
"""

from __future__ import annotations

import copy
import time
import warnings

from mpbench.profile.runtimes.engine import TorchEngine, parity, parity_details
from mpbench.profile.runtimes.registry import RuntimeUnavailable, register_runtime
from mpbench.profile.settings import PARITY_AGENTS

TORCH_INT8 = "torch-int8"


def _quantised_layers(module) -> list[str]:
    """Names of the submodules that are torch's dynamically quantised layers."""
    return [n for n, m in module.named_modules() if ".quantized.dynamic" in type(m).__module__]


@register_runtime(
    TORCH_INT8,
    exact=False,
    description="torch dynamic quantisation of Linear and LSTM layers (qint8 weights)",
)
def torch_int8(model, workdir, device, threads) -> TorchEngine:
    import torch
    from torch import nn

    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = torch.ao.quantization.quantize_dynamic(
            copy.deepcopy(model.module).eval(), {nn.Linear, nn.LSTM}, dtype=torch.qint8
        )
    seconds = time.perf_counter() - start
    layers = _quantised_layers(module)
    if not layers:
        name = getattr(model, "name", type(model).__name__)
        raise RuntimeUnavailable(f"{TORCH_INT8}: model {name} has no Linear or LSTM layer")
    seen = dict.fromkeys(
        f"{w.category.__name__}: {str(w.message).splitlines()[0][:200]}" for w in caught
    )
    engine = TorchEngine(TORCH_INT8, False, module, device, prepare_s=seconds)
    result = parity(model, engine, PARITY_AGENTS)
    engine.details.update(
        quantised_layers=len(layers), warnings=list(seen), vs_eager=parity_details(result)
    )
    return engine
