"""The analysis modules behind results/av1_goal_analysis/ (`mpbench.bench.analysis`): importing
one does no work, each answers `--help`, and their data checks and sums hold on tiny inputs."""

from __future__ import annotations

import json
import os
import pkgutil
import subprocess
import sys
from importlib import import_module
from pathlib import Path

import numpy as np
import pytest

import mpbench.bench.analysis as analysis
from mpbench.core.errors import MpbenchError

ROOT = Path(__file__).resolve().parents[2]
MODULES = sorted(m.name for m in pkgutil.iter_modules(analysis.__path__))
TINY = "synthetic:agents=5,scenes=20"


def test_the_package_holds_the_six_analyses_and_results_holds_no_code():
    assert MODULES == [
        "coarse_synthetic_map",
        "flat_map",
        "future_stats",
        "goal_info",
        "groups",
        "per_scene",
    ]
    assert not sorted((ROOT / "results").rglob("*.py"))


def test_importing_every_analysis_does_no_work(tmp_path):
    # argv that a script reading sys.argv at import time would act on (and fail with)
    code = (
        "import sys; sys.argv = ['x', 'missing-a.json', 'missing-b.json', 'missing-dir']\n"
        "import importlib\n"
        f"for m in {MODULES!r}: importlib.import_module('mpbench.bench.analysis.' + m)\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", MODULES)
def test_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        import_module(f"mpbench.bench.analysis.{name}").main(["--help"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: python -m mpbench.bench.analysis.{name}")


def _write(path: Path, obj) -> Path:
    path.write_text(json.dumps(obj))
    return path


def _inputs(tmp_path: Path, ps_ids=("a", "b", "c", "d")) -> tuple[Path, Path]:
    """Four scenes: a and b on the CV line, c where only the map holds the end, d neither."""
    gi = {
        "per_scene": {
            "map": [0.5, 3.0, 1.0, 5.0],
            "cv_line": [1.0, 1.5, 3.0, 6.0],
            "scene_id": ["a", "b", "c", "d"],
        }
    }
    ps = {
        "scene_id": list(ps_ids),
        "minFDE6": {"st-s0": [1.0, 2.0, 3.0, 4.0], "st-s1": [3.0, 2.0, 1.0, 0.0]},
    }
    return _write(tmp_path / "gi.json", gi), _write(tmp_path / "ps.json", ps)


def test_groups_averages_seeds_per_group(tmp_path, capsys):
    from mpbench.bench.analysis import groups

    gi, ps = _inputs(tmp_path)
    assert groups.main([str(gi), str(ps), "--json", str(tmp_path / "rows.json")]) == 0
    rows = {r["group"]: r for r in json.loads((tmp_path / "rows.json").read_text())}
    helps = rows["map goal <= 2 m, CV-line goal > 2 m"]
    assert (helps["n"], helps["st_seeds"], helps["oracle_map_goal"]) == (1, [3.0, 1.0], 1.0)
    on = rows["on the CV line (CV-line goal <= 2 m)"]
    assert (on["n"], on["share"], on["st"], on["st_seeds"]) == (2, 0.5, 2.0, [1.5, 2.5])
    table = capsys.readouterr().out.splitlines()
    assert table[0].startswith("| group | n | share | st minFDE@6 |")
    assert table[2] == "| all | 4 | 100.0% | 2.00 (2.50, 1.50) | 2.38 | 2.88 |"


def test_groups_refuses_per_scene_files_of_other_scenes(tmp_path):
    from mpbench.bench.analysis import groups

    gi, ps = _inputs(tmp_path, ps_ids=("a", "b", "d", "c"))
    with pytest.raises(MpbenchError, match=r"ps\.json: its scenes are not .*gi\.json's"):
        groups.main([str(gi), str(ps)])
    (tmp_path / "gi.json").write_text(json.dumps({"nearest_goal": {}}))
    with pytest.raises(MpbenchError, match=r"gi\.json: no per-scene arrays"):
        groups.main([str(gi), str(ps)])


def test_per_scene_refuses_a_malformed_run_before_loading_anything(tmp_path):
    from mpbench.bench.analysis import per_scene

    argv = ["--data", TINY, "--goal-info", str(tmp_path / "none.json"), "--out", "x.json"]
    for bad in ("set_transformer:ckpt.pt:none", "st-s0=set_transformer:ckpt.pt", "=m:c:none"):
        with pytest.raises(MpbenchError, match="expected LABEL=MODEL:CKPT:MAPSPEC"):
            per_scene.main([*argv, bad])
    run = per_scene.Run.parse("stg-s0=set_transformer_goals:c.pt:osm:../shared/data/osm")
    assert (run.label, run.checkpoint, run.map) == ("stg-s0", "c.pt", "osm:../shared/data/osm")


def test_coarse_map_refuses_a_negative_dilation(tmp_path):
    from mpbench.bench.analysis import coarse_synthetic_map

    with pytest.raises(MpbenchError, match="K: the dilation must be 0 or more metres"):
        coarse_synthetic_map.main(["-1", str(tmp_path)])
    assert not list(tmp_path.iterdir())


def test_goal_info_agrees_with_mpbench_goals(tmp_path, capsys):
    """The map and CV-line columns are `mpbench goals`' figures (goal_report.goal_quality)."""
    from mpbench.bench.analysis import goal_info
    from mpbench.data.sources import load_source
    from mpbench.maps.provider import open_maps
    from mpbench.report.goals import goal_quality

    out = tmp_path / "gi.json"
    goal_info.main(["--data", TINY, "--map", "auto", "--split", "all", "--out", str(out)])
    goal_info.main(
        ["--data", TINY, "--map", "auto", "--split", "all", "--out", str(out), "--per-scene"]
    )
    capsys.readouterr()
    gi = json.loads(out.read_text())
    scenes = load_source(TINY, "all").scenes
    for key, maps in (("map", open_maps("auto")), ("cv_line", None)):
        q = goal_quality(scenes, maps)["all"]
        got = gi["nearest_goal"][key]
        assert (got["n"], got["within_2m"]) == (q["n"], q["within_2m"])
        assert np.isclose(got["mean_m"], q["mean_m"]) and np.isclose(got["median_m"], q["median_m"])
    per = gi["per_scene"]
    assert gi["scenes"] == len(per["scene_id"]) == len(per["map"]) > 0
    assert gi["end_on_map_share"] == 1.0  # the synthetic map is exact: every end point drivable
