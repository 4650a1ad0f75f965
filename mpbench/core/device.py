"""Where torch work runs: `--device cpu|cuda[:N]`, resolved once, a one-line error where the
device is missing.

Everything device-specific goes through here, so that the CPU-only machines this project runs
on can test the logic: `resolve_device` refuses CUDA without a GPU (naming why), `synchronize`
waits for queued kernels before a clock is read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mpbench.core.errors import MpbenchError

if TYPE_CHECKING:
    import torch

DEFAULT_DEVICE = "cpu"
DEVICE_KINDS = ("cpu", "cuda")


def _cuda_missing() -> str | None:
    """Why CUDA cannot be used here, or None if it can."""
    import torch

    if torch.version.cuda is None:
        return f"this torch ({torch.__version__}) is built without CUDA"
    if not torch.cuda.is_available():
        return "no CUDA GPU is visible (torch.cuda.is_available() is False)"
    return None


def resolve_device(spec: str | None = None, flag: str = "--device") -> torch.device:
    """`spec` ("cpu", "cuda", "cuda:1"; None: the default) -> a torch.device that exists here.
    MpbenchError naming `flag` where it is malformed or the device is absent."""
    import torch

    spec = (spec or DEFAULT_DEVICE).strip().lower()
    kind, colon, index = spec.partition(":")
    if kind not in DEVICE_KINDS or (colon and (kind == "cpu" or not index.isdigit())):
        raise MpbenchError(f"{flag} {spec!r}: choose cpu, cuda or cuda:N")
    if kind == "cpu":
        return torch.device("cpu")
    why = _cuda_missing()
    if why is not None:
        raise MpbenchError(f"{flag} {spec}: CUDA is not available, {why}")
    n = torch.cuda.device_count()
    if index and int(index) >= n:
        raise MpbenchError(f"{flag} {spec}: this machine has {n} CUDA device(s), 0 to {n - 1}")
    return torch.device(spec if index else "cuda:0")


def is_cuda(device) -> bool:
    """Whether `device` (a torch.device, a string or None) is a CUDA device."""
    return device is not None and str(device).startswith("cuda")


def device_label(device) -> str | None:
    """What a record's `device` field holds: None for the CPU (the default, left out of the
    file), else the device's name, e.g. "cuda:0"."""
    return str(device) if is_cuda(device) else None


def synchronize(device) -> None:
    """Wait for the kernels queued on `device` (nothing to do on the CPU)."""
    if is_cuda(device):
        import torch

        torch.cuda.synchronize(device)


def place(model, device, name: str, flag: str = "--device"):
    """`model` moved to `device` where that is a CUDA device (`model.to`, as `TorchModel` has);
    on the CPU untouched. MpbenchError naming `flag` for a model without `to` (numpy
    baselines) on CUDA. Returns the model."""
    if not is_cuda(device):
        return model
    if not callable(getattr(model, "to", None)):
        raise MpbenchError(f"{flag} {device}: model {name} has no torch module to move there")
    return model.to(device)
