"""Atomic writes: all or nothing, and the permissions of an ordinary file."""

import os
import stat

import pytest

from mpbench.core.atomic import atomic_write, atomic_write_text, umask_mode


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_a_new_file_gets_the_umask_mode_not_mkstemps_0600(tmp_path, umask_022):
    path = atomic_write_text(tmp_path / "sub" / "table.md", "x\n")
    assert path.read_text() == "x\n"
    assert _mode(path) == 0o644 == umask_mode()
    assert umask_mode(directory=True) == 0o755


def test_a_replaced_file_keeps_its_mode(tmp_path, umask_022):
    path = tmp_path / "run.json"
    path.write_text("old")
    path.chmod(0o640)
    atomic_write_text(path, "new")
    assert (path.read_text(), _mode(path)) == ("new", 0o640)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "run.json"
    path.write_text("old")

    def fail(f):
        f.write(b"half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write(path, fail)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["run.json"]
