"""The `mpbench` command line: `data info` on folders built in code, errors, and no torch."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mpbench.cli import main
from mpbench.data.splits import split_of
from tests.data.av1_files import av1_csv, write_files
from tests.data.test_info import counts, table_value

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
AV2_DIR = SHARED / "argoverse2" / "scenarios"
N_GOOD = 30


@pytest.fixture
def folder(tmp_path) -> Path:
    """Thirty good Argoverse 1 CSVs, 0.csv ... 29.csv."""
    write_files(tmp_path / "av1", {f"{i}.csv": av1_csv(seed=i % 3) for i in range(N_GOOD)})
    return tmp_path / "av1"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def info(capsys, source: str, cache_dir: Path, *more: str) -> tuple[int, str, str]:
    return run(capsys, "data", "info", source, "--cache-dir", str(cache_dir), *more)


def assert_one_line_error(err: str, *names: str) -> None:
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mpbench: error: "), err
    for name in names:
        assert name in lines[0], err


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


def test_help_exits_0(capsys):
    for argv in (["--help"], ["data", "info", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
        assert "usage: mpbench" in capsys.readouterr().out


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


# --- run, list, table, score ----------------------------------------------------------------
SYN = "synthetic:scenes=40,seed=2"


def test_run_writes_records_and_tables(capsys, tmp_path):
    argv = ["run", "--model", "constant_velocity", "--data", SYN, "--out", str(tmp_path / "r")]
    argv += ["--cache-dir", str(tmp_path / "c"), "--suite", "accuracy"]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    assert "| constant_velocity | Traj." in out
    assert f"Scored on {SYN}, the synthetic world's generated test split" in out
    for name in ("run.json", "accuracy.md", "accuracy.tex"):
        assert (tmp_path / "r" / name).is_file()
    md = (tmp_path / "r" / "accuracy.md").read_text()
    assert md.startswith(out.rstrip()) and "Command: `" in md and "Environment: git" in md
    code, out2, err = run(capsys, *argv)  # resumed: nothing left to do
    assert code == 0 and out2 == out and "constant_velocity: already in" in err
    code, _, err = run(capsys, *argv, "--redo", "constant_velocity")
    assert code == 0 and "already in" not in err
    code, _, err = run(capsys, *argv, "--redo", "nearest_neighbour")
    assert code == 2
    assert_one_line_error(err, "--redo 'nearest_neighbour' matches none of the models run")


def test_run_errors(capsys, tmp_path):
    code, out, err = run(capsys, "run", "--model", "constant_velocty", "--out", str(tmp_path))
    assert code == 2 and out == ""
    assert_one_line_error(err, "'constant_velocty'", "did you mean constant_velocity")
    code, _, err = run(
        capsys,
        "run",
        "--all",
        "--data",
        "synthetic:scenes=1",
        "--out",
        str(tmp_path),
        "--cache-dir",
        str(tmp_path / "c"),
    )
    assert code == 2
    assert_one_line_error(err, "split test of synthetic:scenes=1 has no scenes")
    code, _, err = run(capsys, "run", "--all", "--miss-threshold", "-1", "--out", str(tmp_path))
    assert code == 2
    assert_one_line_error(err, "--miss-threshold")
    for argv in (
        ["run"],
        ["run", "--all", "--model", "x"],
        ["run", "--all", "--min-criterion", "x"],
    ):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2


def test_list(capsys):
    code, out, _ = run(capsys, "list")
    assert code == 0
    row = next(line for line in out.splitlines() if "constant_velocity" in line)
    assert "baseline" in row and "Traj." in row and "| no " in row
    code, out, _ = run(capsys, "list", "baselines.*", "--family", "baseline")
    assert code == 0 and "constant_velocity" in out
    code, _, err = run(capsys, "list", "nothing*")
    assert code == 2
    assert_one_line_error(err, "no registered model matches 'nothing*'")
    code, _, err = run(capsys, "list", "--family", "nope")
    assert code == 2
    assert_one_line_error(err, "--family 'nope'")
    code, out, _ = run(capsys, "list", "--family", "reference")
    assert code == 0 and "r18_k3_c1_r400" in out and "random weights" in out


def test_run_family(capsys, tmp_path):
    code, _, err = run(capsys, "run", "--family", "nope", "--out", str(tmp_path))
    assert code == 2
    assert_one_line_error(err, "--family 'nope'", "reference")
    with pytest.raises(SystemExit) as e:
        main(["run", "--all", "--family", "reference"])
    assert e.value.code == 2


def _tiny_run(path: Path) -> Path:
    from mpbench.records import Record, RunFile, RunHeader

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


def test_score(capsys, tmp_path):
    import numpy as np

    from baselines.constant_velocity import ConstantVelocity
    from mpbench.data.bulk import LoadOptions
    from mpbench.evalset import load_eval_set

    cache = ["--cache-dir", str(tmp_path / "c")]
    scenes = load_eval_set(SYN, "test", LoadOptions(cache_dir=tmp_path / "c")).scenes
    p = ConstantVelocity().predict(scenes)
    ids = np.array([s.scene_id for s in scenes])
    pred = tmp_path / "mine.npz"
    np.savez(pred, scene_id=ids, trajectories=p.trajectories, probabilities=p.probabilities)
    out_dir = str(tmp_path / "r")
    code, out, err = run(
        capsys, "score", "--data", SYN, "--pred", str(pred), "--out", out_dir, *cache
    )
    assert code == 0, err
    row = next(line for line in out.splitlines() if line.startswith("| mine "))
    assert "| —" in row
    np.savez(
        pred, scene_id=ids[1:], trajectories=p.trajectories[1:], probabilities=p.probabilities[1:]
    )
    code, _, err = run(
        capsys, "score", "--data", SYN, "--pred", str(pred), "--name", "x", "--out", out_dir, *cache
    )
    assert code == 2
    assert_one_line_error(err, str(pred), "misses 1 of the 4 scenes", ids[0])


CUDA_ARGV = {
    "profile": ["profile", "set_transformer"],
    "run": ["run", "--model", "set_transformer", "--suite", "latency"],
    "predict": ["predict", "set_transformer", "--data", "synthetic", "--out", "p.npz"],
    "train": ["train", "set_transformer", "--out", "m.pt", "--epochs", "1"],
}


@pytest.mark.parametrize("command", sorted(CUDA_ARGV))
def test_device_cuda_without_a_gpu_exits_2_with_one_line(capsys, tmp_path, command):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    argv = [*CUDA_ARGV[command], "--device", "cuda"]
    argv = [str(tmp_path / a) if a.endswith((".npz", ".pt")) else a for a in argv]
    if command == "run":
        argv += ["--out", str(tmp_path / "r")]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert_one_line_error(err, "--device cuda: CUDA is not available, ")
    assert not any(tmp_path.iterdir())  # refused before any work


@pytest.mark.parametrize("command", sorted(CUDA_ARGV))
def test_device_malformed_is_refused_by_every_command(capsys, tmp_path, command):
    argv = [*CUDA_ARGV[command], "--device", "gpu"]
    argv = [str(tmp_path / a) if a.endswith((".npz", ".pt")) else a for a in argv]
    code, _, err = run(capsys, *argv, *(["--out", str(tmp_path / "r")] if command == "run" else []))
    assert code == 2
    assert_one_line_error(err, "--device 'gpu': choose cpu, cuda or cuda:N")


def test_profile_on_cuda_without_a_gpu_is_exit_status_2_and_one_line():
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    argv = [sys.executable, "-m", "mpbench", "profile", "set_transformer", "--device", "cuda"]
    out = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stdout == ""
    assert_one_line_error(out.stderr, "--device cuda: CUDA is not available")


# --- --out: a file where a folder is wanted (or the reverse), another writer -----------------
OUT_ARGV = {  # command: (arguments before --out, whether --out is a folder)
    "run": (["run", "--model", "constant_velocity", "--data", SYN], True),
    "score": (["score", "--data", SYN, "--pred", "p.npz"], True),
    "data export": (["data", "export", SYN], True),
    "predict": (["predict", "constant_velocity", "--data", SYN], False),
    "train": (["train", "set_transformer", "--epochs", "1"], False),
}


@pytest.mark.parametrize("under", [False, True], ids=["the-wrong-kind", "under-a-file"])
@pytest.mark.parametrize("command", sorted(OUT_ARGV))
def test_out_naming_a_file_is_one_line_before_any_work(capsys, tmp_path, command, under):
    argv, folder = OUT_ARGV[command]
    (tmp_path / "f.npz").write_text("a file")
    (tmp_path / "d.npz").mkdir()
    out = tmp_path / "f.npz" / "x.npz" if under else tmp_path / ("f.npz" if folder else "d.npz")
    code, _, err = run(capsys, *argv, "--out", str(out), "--cache-dir", str(tmp_path / "c"))
    assert code == 2
    if under:
        assert_one_line_error(err, f"--out {out}: {tmp_path / 'f.npz'} is a file, not a folder")
    else:
        kind = "is a file, not a folder" if folder else "is a folder, not a file"
        assert_one_line_error(err, f"--out {out}: {kind}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz", "f.npz"]  # nothing made


@pytest.mark.parametrize("command", ["run", "score", "train"])
def test_out_another_process_writes_is_refused_naming_it(capsys, tmp_path, command):
    """The lock taken here as another process would (a lock of its own, not this process's
    registered one): `run` and `score` refuse before loading the data, `train` before training."""
    from mpbench.locks import RUN_LOCK, acquire

    out = tmp_path / ("m.pt" if command == "train" else "r")
    lock_file = tmp_path / ".m.pt.lock" if command == "train" else out / RUN_LOCK
    lock_file.parent.mkdir(exist_ok=True)
    other = acquire(lock_file)
    argv = [*OUT_ARGV[command][0], "--out", str(out), "--cache-dir", str(tmp_path / "c")]
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert_one_line_error(err, f"--out {out} is being written by pid {os.getpid()} (")
    other.release()
    assert not lock_file.exists()
