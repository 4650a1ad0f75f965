"""Analyses behind `results/av1_goal_analysis/`: why the map-based goal points help on the
synthetic world but not on the real Argoverse 1 sample.

One module per step, each run as `python -m mpbench.bench.analysis.NAME ...` from the repository
root (its `--help` gives the arguments): `goal_info` (how close the goal points come to the true
end point), `future_stats` (how far real futures leave the heading line), `flat_map` and
`coarse_synthetic_map` (the map files of the no-information and coarse-map variants),
`per_scene` (per-scene minFDE@6 of trained checkpoints) and `groups` (that error grouped by
`goal_info`'s per-scene distances). Importing a module does no work; `main(argv)` does.
"""
