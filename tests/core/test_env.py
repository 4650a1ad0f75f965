"""The environment: OpenMP's defaults, applied before torch loads and only then."""

from __future__ import annotations

import os
import sys

from mpbench.core.env import OPENMP_DEFAULTS, apply_openmp_defaults, thread_settings


def test_openmp_defaults_fill_only_what_is_unset(monkeypatch):
    monkeypatch.delitem(sys.modules, "torch", raising=False)
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    assert apply_openmp_defaults() == {"OMP_WAIT_POLICY": "PASSIVE"} == OPENMP_DEFAULTS
    assert os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    assert apply_openmp_defaults() == {}
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"  # the user's choice stands


def test_openmp_defaults_are_not_set_once_torch_is_loaded(monkeypatch):
    import torch  # noqa: F401

    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    assert apply_openmp_defaults() == {}
    assert "OMP_WAIT_POLICY" not in os.environ  # too late to matter: not pretended


def test_thread_settings_record_the_wait_policy_and_torch_backends(monkeypatch):
    import torch  # noqa: F401

    monkeypatch.setenv("OMP_WAIT_POLICY", "PASSIVE")
    monkeypatch.setenv("KMP_BLOCKTIME", "0")
    t = thread_settings()
    assert t["env"]["OMP_WAIT_POLICY"] == "PASSIVE" and t["env"]["KMP_BLOCKTIME"] == "0"
    assert any("parallel backend" in line for line in t["torch_parallel"])


def test_a_module_run_with_dash_m_is_recorded_as_such(tmp_path):
    """`python -m pkg.mod` records that, not the module file's name."""
    import subprocess
    import sys

    code = "from mpbench.core.env import invocation; print(' '.join(invocation()))"
    mod = tmp_path / "probe_mod.py"
    mod.write_text(code + "\n")
    as_module = subprocess.run(
        [sys.executable, "-m", "probe_mod"], cwd=tmp_path, capture_output=True, text=True
    )
    as_script = subprocess.run([sys.executable, str(mod)], capture_output=True, text=True)
    assert as_module.stdout.strip() == "python -m probe_mod"
    assert as_script.stdout.strip() == "probe_mod.py"
