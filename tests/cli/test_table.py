"""`mpbench table`: a run file's records rendered, without torch or the models."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.cli.common import ROOT, SYN, assert_one_line_error, run


def _tiny_run(path: Path) -> Path:
    from mpbench.run.records import Record, RunFile, RunHeader

    header = RunHeader(
        data=SYN, split="val", content_hash="c0ffee", map="auto", settings={"min_criterion": "fde"}
    )
    rf = RunFile.open(path, header)
    rf.add([Record("m_1", "ADE", 1.234, 1, "val", 4), Record("m_1", "FDE", 2.5, 1, "val", 4)])
    return path / "run.json"


def test_table(capsys, tmp_path):
    file = _tiny_run(tmp_path)
    code, out, _ = run(capsys, "table", str(file))
    assert code == 0 and "| m_1 " in out and "1.23" in out
    code, out, _ = run(capsys, "table", str(file), "--format", "tex", "--reported")
    assert code == 0 and r"m\_1" in out and r"\bottomrule" in out and "reported (paper" in out
    code, out, _ = run(capsys, "table", str(tmp_path), "--format", "csv")
    assert code == 0 and out.splitlines()[1].startswith("measured,m_1,,1.234,2.5")
    code, _, err = run(capsys, "table", str(tmp_path / "none.json"))
    assert code == 2
    assert_one_line_error(err, "none.json: no such run file")
    code, _, err = run(capsys, "table", str(file), "--format", "html")
    assert code == 2
    assert_one_line_error(err, "--format 'html'")


def test_table_does_not_import_torch_or_models(tmp_path):
    file = _tiny_run(tmp_path)
    code = f"""
import sys
from mpbench.cli import main
rc = main(["table", {str(file)!r}, "--format", "tex", "--reported"])
print("rc", rc, "torch", "torch" in sys.modules, "baselines", "baselines" in sys.modules)
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "rc 0 torch False baselines False", out.stdout


def test_table_paper_style(capsys, tmp_path):
    file = _tiny_run(tmp_path)
    argv = ["table", str(file), "--style", "paper", "--models", "m_*", "--columns", "k1_fde,ADE"]
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert_one_line_error(err, "--columns 'ADE'", "K=1 ADE (m) (K1_ADE)")
    code, out, _ = run(capsys, *argv[:-1], "K1_FDE,K=1 ADE (m)")
    assert code == 0 and "| Model   |   K=1 FDE (m) |   K=1 ADE (m) |" in out
    assert out.startswith("<!--\n") and "content hash c0ffee" in out
    code, _, err = run(capsys, "table", str(file), "--columns", "K1_ADE")
    assert code == 2
    assert_one_line_error(err, "--columns chooses rows and columns of --style paper only")
