"""torch.compile's warnings go to OUT/compile.log, one block per model, are counted in the
record (`compile_warnings`) and cost stderr one line, not the warnings themselves."""

from __future__ import annotations

import warnings

from mpbench.profile.runtimes.dynamo import watch
from mpbench.profile.runtimes.engine import Engine
from mpbench.run.cost.compile_log import LOG_FILE, log_warnings


def test_python_warnings_in_a_watched_stretch_are_kept_not_shown(recwarn):
    with watch() as seen:
        warnings.warn("a warning from forward", UserWarning, stacklevel=1)
    assert seen.warnings == ["UserWarning: a warning from forward"]
    assert len(recwarn) == 0


class _Compiled(Engine):
    """A compiling engine as the suite sees one: an account and the warnings it kept."""

    def __init__(self, kept: list[str]):
        super().__init__("torch-compile", True)
        self.kept = kept

    def account(self) -> dict:
        return {"regions": {}}

    def warnings(self) -> list[str]:
        return self.kept


def test_warnings_logged_counted_and_said_in_one_line(tmp_path, capsys):
    kept = ["1 threads: 1x1x20x6 1x1: torch._dynamo: recompile_limit reached\nlast reason: x"]
    engines = {"torch-eager": Engine("torch-eager", True), "torch-compile": _Compiled(kept)}
    out = tmp_path / "run"
    (record,) = log_warnings(out, "tiny", engines)  # eager keeps no account: no record
    assert record.metric == "compile_warnings" and record.value == 1.0
    assert record.runtime == "torch-compile" and record.kind == "latency"
    err = capsys.readouterr().err.splitlines()
    assert err == [f"mpbench: torch.compile: 1 warnings for tiny, see {out / LOG_FILE}"]
    log_warnings(out, "other", engines)  # a second model (or session) appends
    capsys.readouterr()
    text = (out / LOG_FILE).read_text()
    assert text.startswith("== tiny, torch-compile, ") and ": 1 warnings ==\n" in text
    assert "== other, torch-compile, " in text and "\n    last reason: x\n" in text
    (none,) = log_warnings(out, "quiet", {"torch-compile": _Compiled([])})
    assert none.value == 0.0 and capsys.readouterr().err == ""
    assert "quiet" not in (out / LOG_FILE).read_text()
