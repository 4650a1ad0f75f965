"""The training options of the Set Transformer ranking ablation (issue 33, item 1): the epoch
selected on val brier-minFDE, and --alpha, --select-metric and --p-rotate reaching the settings."""

from __future__ import annotations

import pytest

from mpbench.cli import build_parser
from mpbench.cli.train import _settings
from mpbench.core.errors import MpbenchError
from mpbench.train import TrainSettings
from tests.train.standin import cache_fixture, registered, train_standin  # noqa: F401


def test_brier_selection_keeps_the_epoch_of_least_val_brier_min_fde(tmp_path, cache):
    info = train_standin(tmp_path / "b.pt", cache, epochs=2, max_scenes=16, patience=None,
                         select_metric="brier-minFDE")  # fmt: skip
    values = [row["val"]["value"] for row in info["history"]]
    assert values == [row["val"]["k6"]["brier-minFDE"] for row in info["history"]]
    assert info["val"]["select"] == "brier-minFDE@6" and info["val"]["value"] == min(values)
    assert info["settings"]["select_metric"] == "brier-minFDE"


def test_an_unknown_select_metric_is_one_line_naming_the_choices():
    with pytest.raises(MpbenchError, match="select_metric must be one of minFDE, brier-minFDE"):
        TrainSettings(select_metric="minADE")


def test_the_ablation_options_reach_the_settings_and_default_to_the_recipe():
    parse = build_parser().parse_args
    given = _settings(parse(["train", "m", "--out", "x.pt", "--alpha", "0", "--p-rotate", "0",
                             "--select-metric", "brier-minFDE"]))  # fmt: skip
    assert (given.alpha, given.select_metric, given.p_rotate) == (0.0, "brier-minFDE", 0.0)
    default, recipe = _settings(parse(["train", "m", "--out", "x.pt"])), TrainSettings()
    assert (default.alpha, default.select_metric, default.p_rotate) == (
        recipe.alpha, recipe.select_metric, recipe.p_rotate,
    )  # fmt: skip
    with pytest.raises(SystemExit):
        parse(["train", "m", "--out", "x.pt", "--select-metric", "minADE"])


def test_a_set_transformer_without_quarter_turns_trains_with_p_rotate_0(tmp_path, cache):
    from mpbench.data.bulk import LoadOptions
    from mpbench.train import train
    from tests.train.standin import DATA

    settings = TrainSettings(epochs=1, batch=16, max_scenes=16, max_val_scenes=8)
    for turns in (True, False):
        info = train("set_transformer", DATA, "auto", tmp_path / f"{turns}.pt", settings,
                     model_args={"quarter_turns": turns}, progress=False,
                     load_options=LoadOptions(cache_dir=cache))  # fmt: skip
        assert info["config"]["quarter_turns"] is turns
        assert info["settings"]["p_rotate"] == (settings.p_rotate if turns else 0.0)
