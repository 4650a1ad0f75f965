"""`--device`: resolved once, a one-line error naming the flag where the device is missing."""

import pytest
import torch

from mpbench.core.device import device_label, is_cuda, resolve_device, synchronize
from mpbench.core.errors import MpbenchError


def test_cpu_is_the_default():
    assert resolve_device(None) == torch.device("cpu")
    assert resolve_device(" CPU ") == torch.device("cpu")
    assert device_label(resolve_device("cpu")) is None
    synchronize("cpu")  # nothing queued, nothing to wait for


@pytest.mark.parametrize("spec", ["gpu", "cuda:x", "cpu:1", "cuda:"])
def test_malformed_devices_are_refused_naming_the_flag(spec):
    with pytest.raises(MpbenchError, match=r"^--device .*choose cpu, cuda or cuda:N$"):
        resolve_device(spec)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA GPU")
def test_cuda_without_a_gpu_is_one_line_saying_why():
    with pytest.raises(MpbenchError) as e:
        resolve_device("cuda", flag="--device")
    assert "\n" not in str(e.value)
    assert str(e.value).startswith("--device cuda: CUDA is not available, ")


def test_cuda_labels():
    assert is_cuda("cuda:0") and is_cuda(torch.device("cuda", 1))
    assert not is_cuda(None) and not is_cuda("cpu")
    assert device_label(torch.device("cuda:0")) == "cuda:0"
