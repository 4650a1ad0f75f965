"""`mpbench profile` from a fresh process: CUDA where absent is exit status 2 and one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.cli.common import ROOT, assert_one_line_error


def test_profile_on_cuda_without_a_gpu_is_exit_status_2_and_one_line():
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    argv = [sys.executable, "-m", "mpbench", "profile", "set_transformer", "--device", "cuda"]
    out = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stdout == ""
    assert_one_line_error(out.stderr, "--device cuda: CUDA is not available")
