"""`mpbench score`: a file of predictions scored; one missing a scene refused."""

from __future__ import annotations

from tests.cli.common import SYN, assert_one_line_error, run


def test_score(capsys, tmp_path):
    import numpy as np

    from baselines.constant_velocity import ConstantVelocity
    from mpbench.data.bulk import LoadOptions
    from mpbench.data.evalset import load_eval_set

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
