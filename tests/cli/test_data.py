"""`mpbench data info` on folders built in code, its errors, `data export`, and no torch."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mpbench.cli import main
from mpbench.data.splits import split_of
from tests.cli.common import ROOT, assert_one_line_error, run
from tests.data.av1_files import av1_csv, write_files
from tests.data.test_info import counts, table_value

SHARED = ROOT.parent / "shared" / "data"
AV2_DIR = SHARED / "argoverse2" / "scenarios"
N_GOOD = 30


@pytest.fixture
def folder(tmp_path) -> Path:
    """Thirty good Argoverse 1 CSVs, 0.csv ... 29.csv."""
    write_files(tmp_path / "av1", {f"{i}.csv": av1_csv(seed=i % 3) for i in range(N_GOOD)})
    return tmp_path / "av1"


def info(capsys, source: str, cache_dir: Path, *more: str) -> tuple[int, str, str]:
    return run(capsys, "data", "info", source, "--cache-dir", str(cache_dir), *more)


def test_data_info(capsys, folder, tmp_path):
    code, out, err = info(capsys, f"av1:{folder}", tmp_path / "cache")
    assert code == 0, err
    assert table_value(out, "source") == f"av1:{folder}"
    assert table_value(out, "scenes") == str(N_GOOD)
    assert table_value(out, "files rejected") == "0"
    assert counts(table_value(out, "future steps")) == [("30", N_GOOD)]
    assert table_value(out, "cache").startswith("miss")
    assert "Rejected" not in out
    assert any((tmp_path / "cache").iterdir())
    code, out, _ = info(capsys, f"av1:{folder}", tmp_path / "cache")
    assert code == 0 and table_value(out, "cache").startswith("hit")


def test_no_cache(capsys, folder, tmp_path):
    code, out, _ = info(capsys, f"av1:{folder}", tmp_path / "cache", "--no-cache")
    assert code == 0 and table_value(out, "cache").startswith("off")
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_rejected_files_listed(capsys, folder, tmp_path):
    (folder / "bad.csv").write_bytes(b"")
    code, out, _ = info(capsys, f"av1:{folder}", tmp_path / "cache")
    assert code == 0
    assert table_value(out, "files rejected") == "1"
    assert "Rejected files by reason:" in out and f"{folder / 'bad.csv'}: empty file" in out


def test_missing_path(capsys, tmp_path):
    missing = tmp_path / "no" / "such"
    code, out, err = info(capsys, f"av1:{missing}", tmp_path / "cache")
    assert code == 2 and out == ""
    assert_one_line_error(err, str(missing))


def test_strict_names_bad_file(capsys, folder, tmp_path):
    (folder / "15b.csv").write_bytes(b"TIMESTAMP,TRACK_ID\n1,2\n")
    code, out, err = info(capsys, f"av1:{folder}", tmp_path / "cache", "--strict")
    assert code == 2 and out == ""
    assert_one_line_error(err, str(folder / "15b.csv"), "missing column")


@pytest.mark.parametrize("workers", ["0", "-3"])
def test_workers_must_be_positive(capsys, folder, tmp_path, workers):
    code, _, err = info(capsys, f"av1:{folder}", tmp_path / "cache", "--workers", workers)
    assert code == 2
    assert_one_line_error(err, f"--workers {workers}")


def test_unknown_scheme(capsys, tmp_path):
    code, _, err = info(capsys, f"av3:{tmp_path}", tmp_path / "cache")
    assert code == 2
    assert_one_line_error(err, "'av3'", "av1:PATH", "av2:PATH")


def test_unknown_split(capsys, folder, tmp_path):
    code, _, err = info(capsys, f"av1:{folder}", tmp_path / "cache", "--split", "validation")
    assert code == 2
    assert_one_line_error(err, "--split 'validation'")


def test_split_val(capsys, folder, tmp_path):
    val = [str(i) for i in range(N_GOOD) if split_of(str(i)) == "val"]
    assert val  # the fixture has scenes in val
    code, out, err = info(capsys, f"av1:{folder}", tmp_path / "cache", "--split", "val")
    assert code == 0, err
    assert table_value(out, "split") == "val (mpbench's 80/10/10 split by scene id hash)"
    assert table_value(out, "scenes") == str(len(val))


def test_split_val_counts_files_read(capsys, folder, tmp_path):
    (folder / "bad.csv").write_bytes(b"")
    code, out, _ = info(capsys, f"av1:{folder}", tmp_path / "cache", "--split", "val")
    assert code == 0 and table_value(out, "files rejected") == "1"
    assert table_value(out, "files read") == str(N_GOOD + 1)


def test_data_commands_do_not_import_torch(folder, tmp_path):
    code = f"""
import sys
from mpbench.cli import main
rc = main(["data", "info", {f"av1:{folder}"!r}, "--cache-dir", {str(tmp_path / "c")!r}])
for argv in (["--help"], ["data", "info", "--help"]):
    try:
        main(argv)
    except SystemExit:
        pass
print("rc", rc, "torch", "torch" in sys.modules)
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "rc 0 torch False", out.stdout + out.stderr


@pytest.mark.shared
def test_real_av2_sample(capsys, tmp_path):
    if not sorted(AV2_DIR.glob("*/scenario_*.parquet")):
        pytest.skip(f"no Argoverse 2 scenarios under {AV2_DIR}")
    code, out, err = info(capsys, f"av2:{AV2_DIR}", tmp_path / "cache")
    assert code == 0, err
    assert table_value(out, "scenes") == "4" and table_value(out, "files rejected") == "0"
    assert counts(table_value(out, "observed steps")) == [("50", 4)]
    assert counts(table_value(out, "future steps")) == [("60", 3), ("0", 1)]
    cities = counts(table_value(out, "cities"))
    assert sorted(cities) == [("austin", 2), ("pittsburgh", 1), ("washington-dc", 1)]


def test_data_info_synthetic_prints_calibration(tmp_path, capsys):
    code = main(
        [
            "data",
            "info",
            "synthetic:scenes=20,seed=4",
            "--cache-dir",
            str(tmp_path),
            "--against",
            "synthetic:scenes=20,seed=5",
            "--map",
            "auto",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "Calibration: synthetic:scenes=20,seed=4 beside synthetic:scenes=20,seed=5" in out
    assert "constant velocity ADE, focal (m)" in out and "scenes with a map" in out


def test_data_export_round_trip(tmp_path, capsys):
    out_dir = tmp_path / "exp"
    args = ["--cache-dir", str(tmp_path / "c")]
    assert main(["data", "export", "synthetic:scenes=10,seed=2", "--out", str(out_dir), *args]) == 0
    assert len(list((out_dir / "data").glob("*.csv"))) == 10
    capsys.readouterr()
    code = main(
        ["data", "info", f"av1:{out_dir / 'data'}", "--map", f"av1:{out_dir / 'map_files'}", *args]
    )
    out = capsys.readouterr().out
    assert code == 0 and "100.0% (10 of 10)" in out


def test_data_export_refuses_real_sources(tmp_path, capsys):
    assert main(["data", "export", f"av1:{tmp_path}", "--out", str(tmp_path / "x")]) == 2
    assert "only synthetic" in capsys.readouterr().err
