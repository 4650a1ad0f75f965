"""Every torch model in the registry: sizes, shapes for 1 to 512 agents, invariance to the other
agents' order and to padding, focal identification, probabilities, checkpoints, maps and goals."""

from __future__ import annotations

import dataclasses
import importlib
import re
import sys
import warnings

import numpy as np
import pytest
import torch

from mpbench.contract import HORIZON
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.errors import MpbenchError
from mpbench.maps.provider import MapLookup, open_maps
from mpbench.models.base import CHECKPOINT_DIR, RandomWeightsWarning, TorchModel, to_city
from mpbench.registry import create_model, list_models, model_info
from mpbench.scene import Scene
from tests.scenes import make_scene

#: Parameter counts each model's docstring states must fall in (the paper's class).
SIZE_RANGE = {
    "lstm_mhsa": (10_000, 50_000),
    "lstm_mhsa_goals": (10_000, 50_000),
    "set_transformer": (80_000, 140_000),
    "set_transformer_goals": (80_000, 160_000),
    "vectornet": (50_000, 100_000),
}


def _is_torch(name: str) -> bool:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RandomWeightsWarning)
        return isinstance(create_model(name), TorchModel)


TORCH = [n for n in list_models() if _is_torch(n)]
GOALS = [n for n in TORCH if model_info(n).input_kind == "Map* + Traj."]


def fresh(name: str, **kw) -> TorchModel:
    return create_model(name, pretrained=False, **kw)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Small models on one thread: no waiting on cores that other processes keep busy."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def val():
    opts = LoadOptions(cache=False, progress=False)
    return load_source("synthetic:scenes=80,seed=3", "val", opts).scenes


@pytest.fixture(scope="module")
def maps():
    return open_maps("auto")


def maps_for(name, maps):
    return maps if model_info(name).needs_map else None


def permuted(scene: Scene, perm: np.ndarray, scene_id: str | None = None) -> Scene:
    """The same scene with its agents in the order `perm`."""
    inv = np.argsort(perm)
    return dataclasses.replace(
        scene,
        scene_id=scene_id or scene.scene_id,
        xy=scene.xy[perm],
        valid=scene.valid[perm],
        track_ids=scene.track_ids[perm],
        object_types=scene.object_types[perm],
        categories=scene.categories[perm],
        focal=int(inv[scene.focal]),
        av=int(inv[scene.av]) if scene.av >= 0 else -1,
    )


def test_the_paper_models_and_vectornet_are_registered():
    assert set(SIZE_RANGE) <= set(TORCH)
    assert set(list_models(family="ours")) == set(SIZE_RANGE) - {"vectornet"}
    vn = model_info("vectornet")
    assert (vn.input_kind, vn.modes, vn.needs_map) == ("Map + Traj.", 6, True)
    assert vn.qualname == "baselines.vectornet"


@pytest.mark.parametrize("name", TORCH)
def test_parameter_count_is_stated_and_in_range(name):
    model = fresh(name)
    n = model.n_parameters()
    lo, hi = SIZE_RANGE.get(name, (1, 10**6))
    assert lo <= n <= hi, f"{name}: {n:,} parameters"
    doc = sys.modules[model.module.__module__].__doc__
    stated = re.search(rf"`{name}`[^`]*?([\d,]+) parameters", doc)
    assert stated and int(stated.group(1).replace(",", "")) == n, f"{name}: docstring vs {n:,}"
    assert not hasattr(model, "fit"), "torch models train with `mpbench train`, not fit"


@pytest.mark.parametrize("name", TORCH)
def test_output_shapes_from_1_to_512_agents(name, maps):
    model = fresh(name)
    k = model_info(name).modes
    for n in (1, 2, 17, 512):
        inputs = model.example_inputs(n)
        with torch.inference_mode():
            traj, logits = model.module(*inputs)
        assert traj.shape == (1, k, HORIZON, 2) and traj.dtype == torch.float32
        assert logits.shape == (1, k)
        assert torch.isfinite(traj).all() and torch.isfinite(logits).all()
        if n == 512:
            continue  # predicted below
        batch = model.encode([make_scene(n, seed=n, with_gaps=False)], maps_for(name, maps))
        like = model.example_inputs(n, n_map=0) if name == "vectornet" else inputs  # no map here
        assert [tuple(x.shape) for x in batch.inputs] == [tuple(x.shape) for x in like]
        assert [x.dtype for x in batch.inputs] == [x.dtype for x in inputs]
    scenes = [make_scene(1, seed=1, scene_id="one"), make_scene(512, seed=2, scene_id="many")]
    pred = model.predict(scenes, maps_for(name, maps))
    assert pred.trajectories.shape == (2, k, HORIZON, 2)
    assert np.isfinite(pred.trajectories).all()
    np.testing.assert_allclose(pred.probabilities.sum(axis=1), 1.0, atol=1e-9)


@pytest.mark.parametrize("name", TORCH)
def test_encode_gives_targets_and_frames(name, val, maps):
    model = fresh(name)
    batch = model.encode(val[:3], maps_for(name, maps))
    assert batch.target.shape == (3, HORIZON, 2) and batch.target.dtype == torch.float32
    assert batch.target_valid.shape == (3, HORIZON) and batch.target_valid.dtype == torch.bool
    assert batch.origin.shape == (3, 2) and batch.origin.dtype == np.float64
    assert batch.heading.shape == (3,) and batch.scene_ids == tuple(s.scene_id for s in val[:3])
    s = val[0]
    truth = s.frame().to_local(s.xy_fut[s.focal, :HORIZON])
    np.testing.assert_allclose(batch.target[0].numpy(), truth, atol=1e-3)
    back = to_city(batch.target.double().numpy(), batch.origin, batch.heading)
    np.testing.assert_allclose(back[0], s.xy_fut[s.focal, :HORIZON], atol=1e-3)
    test_like = [dataclasses.replace(s, xy=s.xy_obs, valid=s.valid_obs) for s in val[:2]]
    assert model.encode(test_like, maps_for(name, maps)).target is None


@pytest.mark.parametrize("name", TORCH)
def test_invariant_to_the_other_agents_order(name, val, maps):
    model = fresh(name)
    scene = val[0]
    rng = np.random.default_rng(0)
    perm = rng.permutation(scene.n_agents)
    a = model.predict([scene], maps_for(name, maps))
    b = model.predict([permuted(scene, perm)], maps_for(name, maps))
    np.testing.assert_allclose(a.trajectories, b.trajectories, atol=1e-4)
    np.testing.assert_allclose(a.probabilities, b.probabilities, atol=1e-6)


@pytest.mark.parametrize("name", TORCH)
def test_padding_changes_nothing(name, val, maps):
    model = fresh(name)
    small = min(val, key=lambda s: s.n_agents)
    big = max(val, key=lambda s: s.n_agents)
    alone = model.predict([small], maps_for(name, maps))
    padded = model.predict([big, small], maps_for(name, maps))
    np.testing.assert_allclose(padded.trajectories[1:], alone.trajectories, atol=1e-4)
    np.testing.assert_allclose(padded.probabilities[1:], alone.probabilities, atol=1e-6)
    one = make_scene(1, scene_id="lonely")  # a single agent beside a crowded scene
    np.testing.assert_allclose(
        model.predict([big, one], maps_for(name, maps)).trajectories[1:],
        model.predict([one], maps_for(name, maps)).trajectories,
        atol=1e-4,
    )


def _swap_focal(inputs: tuple[torch.Tensor, ...], j: int) -> tuple[torch.Tensor, ...]:
    """The same inputs (same frame, same agents) with agent j made the focal one."""
    out = [x.clone() for x in inputs]
    order = torch.arange(inputs[0].shape[1])
    order[0], order[j] = j, 0
    for i, x in enumerate(out):
        if x.ndim >= 2 and x.shape[1] == inputs[0].shape[1]:
            out[i] = x[:, order]
    x = out[0]
    if x.shape[-1] == 6:  # traj: the focal channel
        x[..., 5] = 0.0
        x[:, 0, :, 5] = 1.0
    else:  # vectornet polylines: the focal one-hot, on real vectors only
        x[..., 5] = 0.0
        x[:, 0, :, 5] = out[1][:, 0].float()
    return tuple(out)


@pytest.mark.parametrize("name", TORCH)
def test_the_focal_agent_is_identified(name):
    """Same frame and agents, another agent named focal: a model that pooled over the agents
    without knowing which one to predict would not change its output."""
    model = fresh(name)
    inputs = model.example_inputs(6)
    with torch.inference_mode():
        a, _ = model.module(*inputs)
        b, _ = model.module(*_swap_focal(inputs, 4))
    assert (a - b).abs().max() > 1e-3


@pytest.mark.parametrize("name", TORCH)
def test_checkpoint_round_trip(name, val, maps, tmp_path):
    trained = fresh(name, seed=1)
    path = trained.save_checkpoint(tmp_path / "m.pt", {"epoch": 3})
    ckpt = torch.load(path, weights_only=True)
    assert ckpt["model"] == name and ckpt["config"] == trained.config and ckpt["epoch"] == 3
    again = create_model(name, checkpoint=path)
    assert again.config == trained.config
    for k, v in trained.state_dict().items():
        assert torch.equal(v, again.state_dict()[k]), k
    other = fresh(name)  # seed 0: other weights
    assert other.load_checkpoint(path) == {"epoch": 3}
    a = trained.predict(val[:4], maps_for(name, maps))
    b = other.predict(val[:4], maps_for(name, maps))
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    width = next(k for k in ("hidden", "dim") if k in trained.config)
    with pytest.raises(MpbenchError, match=rf"m\.pt: options contradict .*{width}="):
        create_model(name, checkpoint=path, **{width: 8})
    assert create_model(name, checkpoint=path, seed=7).config["seed"] == 7  # init only


def test_checkpoint_of_another_model_or_config(tmp_path):
    path = fresh("lstm_mhsa").save_checkpoint(tmp_path / "lstm.pt")
    with pytest.raises(MpbenchError, match=r"lstm\.pt: a checkpoint of model 'lstm_mhsa', not "):
        fresh("set_transformer").load_checkpoint(path)
    with pytest.raises(MpbenchError, match=r"lstm\.pt: a checkpoint of model 'lstm_mhsa'"):
        create_model("set_transformer", checkpoint=path)
    with pytest.raises(MpbenchError, match=r"lstm\.pt: checkpoint config differs.*hidden=32"):
        fresh("lstm_mhsa", hidden=16).load_checkpoint(path)
    # a config that rebuilds the model but weights that do not fit it
    ckpt = torch.load(path, weights_only=True)
    ckpt["state_dict"].pop("out.bias")
    torch.save(ckpt, tmp_path / "short.pt")
    with pytest.raises(MpbenchError, match=r"short\.pt: the weights do not fit lstm_mhsa"):
        create_model("lstm_mhsa", checkpoint=tmp_path / "short.pt")


def test_corrupt_or_missing_checkpoint(tmp_path):
    path = fresh("set_transformer").save_checkpoint(tmp_path / "st.pt")
    cut = tmp_path / "cut.pt"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    torch.save({"weights": 1}, tmp_path / "other.pt")
    cases = [
        (cut, r"cut\.pt: not a readable checkpoint"),
        (tmp_path / "junk.pt", r"junk\.pt: not a readable checkpoint"),
        (tmp_path / "other.pt", r"other\.pt: not an mpbench checkpoint"),
        (tmp_path / "none.pt", r"none\.pt: no such checkpoint file"),
    ]
    for bad, match in cases:
        with pytest.raises(MpbenchError, match=match) as e:
            create_model("set_transformer", checkpoint=bad)
        assert "\n" not in str(e.value)
        with pytest.raises(MpbenchError, match=match):
            fresh("set_transformer").load_checkpoint(bad)


def test_random_weights_warn_and_are_seeded():
    if (CHECKPOINT_DIR / "lstm_mhsa.pt").exists():
        pytest.skip("lstm_mhsa has shipped weights")
    with pytest.warns(RandomWeightsWarning, match="lstm_mhsa: no trained weights"):
        a = create_model("lstm_mhsa")
    b, c = fresh("lstm_mhsa"), fresh("lstm_mhsa", seed=1)
    assert all(torch.equal(v, b.state_dict()[k]) for k, v in a.state_dict().items())
    assert not torch.equal(a.state_dict()["out.weight"], c.state_dict()["out.weight"])


@pytest.mark.parametrize("name", GOALS)
def test_goal_models_without_maps_use_the_no_map_goals(name, val):
    from mpbench.goals import GoalSettings, goal_points_batch

    model = fresh(name)
    batch = model.encode(val[:3], None)
    want = goal_points_batch(val[:3], None, GoalSettings(n_goals=model.config["n_goals"]))
    np.testing.assert_array_equal(batch.inputs[2].numpy(), want)
    pred = model.predict(val[:3], None)
    assert np.isfinite(pred.trajectories).all()


@pytest.mark.parametrize("name", GOALS)
def test_goal_models_take_the_goals_they_are_given(name, val, maps, monkeypatch):
    goals = importlib.import_module("mpbench.goals")
    seen = []

    def stub(scenes, maps=None, settings=None):
        seen.append(maps)
        rng = np.random.default_rng(len(scenes))
        return rng.uniform(-20, 40, (len(scenes), 7, 2)).astype(np.float32)

    monkeypatch.setattr(goals, "goal_points_batch", stub)
    model = fresh(name)
    before = model.predict(val[:2], maps)
    assert seen == [maps] and model.encode(val[:2], maps).inputs[2].shape == (2, 7, 2)
    monkeypatch.setattr(goals, "goal_points_batch", lambda s, m=None, settings=None: stub(s) + 5)
    after = model.predict(val[:2], maps)
    assert np.abs(after.trajectories - before.trajectories).max() > 1e-4


class _Maps:
    """A lookup that serves each scene's own map through `change`."""

    def __init__(self, maps, change):
        self.maps, self.change = maps, change

    def lookup(self, scene):
        m = self.maps.lookup(scene).map
        return MapLookup(None if m is None else self.change(m), "test")


def test_vectornet_with_and_without_centre_lines(val, maps):
    from baselines.vectornet import BOUNDARY, LANE

    model = fresh("vectornet")
    plain = _Maps(maps, lambda m: dataclasses.replace(m, centerlines=()))
    kinds = {}
    for label, lookup in (("lanes", maps), ("boundary", plain), ("none", None)):
        poly = model.encode(val[:4], lookup).inputs[0]
        kinds[label] = (poly[..., LANE].sum().item(), poly[..., BOUNDARY].sum().item())
        pred = model.predict(val[:4], lookup)
        assert np.isfinite(pred.trajectories).all()
        np.testing.assert_allclose(pred.probabilities.sum(axis=1), 1.0, atol=1e-9)
    assert kinds["lanes"][0] > 0 and kinds["lanes"][1] == 0
    assert kinds["boundary"][0] == 0 and kinds["boundary"][1] > 0
    assert kinds["none"] == (0, 0)
    # boundary vectors lie on the edge of the drivable area: drivable and not within 1.5 m
    s = val[0]
    poly = model.encode([s], plain).inputs[0]
    ends = poly[0][(poly[0, ..., BOUNDARY] > 0)][:, 2:4].double().numpy()
    city = s.frame().to_city(ends)
    m = maps.lookup(s).map
    around = city[:, None] + 1.5 * np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [0, 0]])
    inside = m.contains(around)
    assert inside.any(axis=1).mean() > 0.95 and (~inside).any(axis=1).mean() > 0.95


def test_vectornet_example_inputs_have_map_polylines():
    model = fresh("vectornet")
    poly, vmask, pmask = model.example_inputs(3)
    assert poly.shape == (1, 3 + model.config["example_map_polylines"], 20, 9)
    assert pmask.all() and vmask.shape == poly.shape[:3]
    assert model.example_inputs(3, n_map=0)[0].shape == (1, 3, 20, 9)


def test_bad_inputs_give_clear_errors(val):
    model = fresh("lstm_mhsa")
    s = val[0]
    blind = s.valid.copy()
    blind[s.focal, : s.t_obs] = False
    bad = dataclasses.replace(s, valid=blind, scene_id="blind")
    with pytest.raises(MpbenchError, match="scene blind: the focal agent has no valid observed"):
        model.predict([bad])
    with pytest.raises(ValueError, match="at least one agent"):
        model.example_inputs(0)
    assert model.predict([]).trajectories.shape == (0, 1, HORIZON, 2)
    with pytest.raises(MpbenchError, match="bad option"):
        create_model("set_transformer", pretrained=False, no_such_option=1)
