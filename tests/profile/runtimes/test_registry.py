"""The runtime registry: lookup, errors, and where runtimes do not apply."""

from __future__ import annotations

import pytest
import torch

from baselines.constant_velocity import ConstantVelocity
from mpbench.core.errors import MpbenchError
from mpbench.profile.runtimes import (
    RuntimeUnavailable,
    check_runtimes,
    get_runtime,
    list_runtimes,
    prepare_runtime,
    register_runtime,
    registry,
)
from tests.profile.runtimes.tiny import NoLinear, TinyModel

BUILTIN = ["torch-eager", "torch-compile", "onnxruntime", "onnxruntime-int8", "torch-int8"]


def test_builtin_runtimes_in_order_with_exactness():
    assert list_runtimes() == BUILTIN
    assert list_runtimes("*int8") == ["onnxruntime-int8", "torch-int8"]
    exact = {n: get_runtime(n).exact for n in BUILTIN}
    assert exact == {
        "torch-eager": True,
        "torch-compile": True,
        "onnxruntime": True,
        "onnxruntime-int8": False,
        "torch-int8": False,
    }
    assert all(get_runtime(n).description for n in BUILTIN)
    assert get_runtime("torch-int8").devices == ("cpu",)


def test_unknown_runtime_is_one_line_listing_the_known():
    with pytest.raises(MpbenchError) as e:
        get_runtime("tensorrt")
    msg = str(e.value)
    assert "\n" not in msg and "'tensorrt'" in msg and all(n in msg for n in BUILTIN)
    with pytest.raises(MpbenchError):
        check_runtimes(["torch-eager", "nope"])
    assert check_runtimes(None) == tuple(BUILTIN)
    assert check_runtimes(["torch-int8", "torch-eager", "torch-int8"]) == (
        "torch-int8",
        "torch-eager",
    )


def test_a_registered_runtime_is_prepared_through_its_factory(tmp_path):
    seen = {}

    def factory(model, workdir, device, threads):
        seen.update(model=model, workdir=workdir, device=device, threads=threads)
        return "engine"

    register_runtime("test-rt", exact=True, description="a test")(factory)
    try:
        model = TinyModel()
        assert prepare_runtime("test-rt", model, tmp_path / "w", threads=(2, 1, 2)) == "engine"
        assert seen["model"] is model and seen["workdir"].is_dir()
        assert seen["device"] == torch.device("cpu") and seen["threads"] == (1, 2)
        with pytest.raises(ValueError, match="already registered"):
            register_runtime("test-rt", exact=True, description="other")(lambda *a: None)
    finally:
        registry._RUNTIMES.pop("test-rt")


@pytest.mark.parametrize("runtime", BUILTIN)
def test_numpy_models_have_no_runtime(runtime, tmp_path):
    with pytest.raises(RuntimeUnavailable, match="no torch module"):
        prepare_runtime(runtime, ConstantVelocity(), tmp_path)


def test_cpu_only_runtime_refuses_cuda(tmp_path):
    with pytest.raises(RuntimeUnavailable, match="cpu only, not on cuda"):
        prepare_runtime("torch-int8", TinyModel(), tmp_path, device=torch.device("cuda"))


def test_torch_int8_needs_a_layer_to_quantise(tmp_path):
    with pytest.raises(RuntimeUnavailable, match="no Linear or LSTM"):
        prepare_runtime("torch-int8", NoLinear(), tmp_path)
    assert issubclass(RuntimeUnavailable, MpbenchError)


def test_onnxruntime_int8_needs_a_node_to_quantise(tmp_path):
    with pytest.raises(RuntimeUnavailable, match="nothing in model no_linear's graph quantises"):
        prepare_runtime("onnxruntime-int8", NoLinear(), tmp_path)
