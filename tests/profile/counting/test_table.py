"""`profile_table`: the module tree, ops, counter totals with coverage, free and unsupported."""

from __future__ import annotations

from mpbench.core.task import Task
from mpbench.profile.counting.table import TableSettings, profile_table


def test_profile_table_of_a_torch_model():
    text = profile_table("lstm_mhsa", [4, 1])
    for part in ("modules (fvcore", "encoder", "social.q", "aten::lstm", "encoder LSTM"):
        assert part in text
    assert "N=1" in text and text.index("N=1") < text.index("N=4")
    for counter in ("fvcore-raw", "torch-raw", "thop", "analytic", "paper's method"):
        assert counter in text
    assert "aten::mkldnn_rnn_layer" in text  # torch-raw's gap, with its MACs
    assert "19,410" in text  # parameters
    assert text.startswith("lstm_mhsa (AV1 task: 2 s observed, 3 s predicted): ")


def test_profile_table_settings_and_a_model_without_torch():
    text = profile_table("set_transformer", [2], TableSettings(depth=1, counters=("torch",)))
    assert "encoder.0.mab0" not in text and "encoder" in text
    assert "fvcore-raw" not in text
    assert "not a torch model" in profile_table("constant_velocity", [1])
    own = profile_table("constant_velocity", [1], task=Task("mine", t_obs=20, horizon=30))
    assert own.startswith("constant_velocity (Task mine: 2 s observed, 3 s predicted): ")
