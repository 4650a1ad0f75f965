"""Runtimes a model's module is timed and predicted on: a registry (`registry`), what a prepared
runtime gives (`engine`), and the built-in runtimes, registered on first use: torch-eager and
torch-compile (`torch_runtimes`), onnxruntime and onnxruntime-int8 (`ort`), torch-int8
(`torch_int8`)."""

from mpbench.profile.runtimes.engine import Engine
from mpbench.profile.runtimes.registry import (
    RuntimeSpec,
    RuntimeUnavailable,
    check_runtimes,
    get_runtime,
    list_runtimes,
    prepare_runtime,
    register_runtime,
)

__all__ = [
    "Engine",
    "RuntimeSpec",
    "RuntimeUnavailable",
    "check_runtimes",
    "get_runtime",
    "list_runtimes",
    "prepare_runtime",
    "register_runtime",
]
