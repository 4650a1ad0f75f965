"""The model registry: patterns, families, errors, overrides, imports."""

from __future__ import annotations

import pytest

import mpbench.models.registry as registry
from baselines.constant_velocity import ConstantVelocity
from mpbench.core.errors import MpbenchError
from mpbench.models.registry import (
    create_model,
    import_models,
    list_models,
    model_info,
    register_model,
)


@pytest.fixture
def scratch(monkeypatch):
    """A copy of the registry that throwaway registrations go into; restored afterwards."""
    registry._load()
    monkeypatch.setattr(registry, "_MODELS", dict(registry._MODELS))


def test_wildcard_patterns():
    assert list_models("*neighbour*") == ["nearest_neighbour", "nearest_neighbour_map"]
    base = list_models("baselines.*")
    assert {"constant_velocity", "nearest_neighbour", "nearest_neighbour_map"} <= set(base)
    assert list_models("constant_velocity") == ["constant_velocity"]
    assert list_models("baselines.constant_*") == ["constant_velocity"]
    assert list_models("no_such_*") == []
    assert list_models() == sorted(list_models())


def test_family_filter():
    base = list_models(family="baseline")
    assert {"constant_velocity", "nearest_neighbour", "nearest_neighbour_map"} <= set(base)
    assert not set(list_models(family="ours")) & set(base)
    assert list_models("*neighbour*", family="user") == []


def test_model_info():
    info = model_info("nearest_neighbour_map")
    assert (info.family, info.input_kind, info.modes, info.needs_map) == (
        "baseline",
        "Map + Traj.",
        6,
        True,
    )
    assert info.qualname == "baselines.nearest_neighbour_map"
    assert model_info("constant_velocity").summary.startswith("Constant velocity")


def test_throwaway_registration(scratch):
    @register_model(family="user", input_kind="Traj.", modes=1)
    def my_model(**kw):
        """A test model."""
        return ConstantVelocity(**kw)

    assert "my_model" in list_models(family="user")
    assert list_models("tests.*") == ["my_model"]
    assert model_info("my_model").summary == "A test model."
    assert isinstance(create_model("my_model"), ConstantVelocity)
    # Registering the same function again is harmless.
    register_model(family="user", input_kind="Traj.", modes=1)(my_model)


def test_the_throwaway_registration_is_gone():
    assert "my_model" not in list_models()


def test_duplicate_name_rejected(scratch):
    def constant_velocity(**kw):
        return ConstantVelocity(**kw)

    with pytest.raises(ValueError, match=r"already registered by baselines\.constant_velocity"):
        register_model(family="user", input_kind="Traj.", modes=1)(constant_velocity)
    with pytest.raises(ValueError, match="already registered"):
        register_model("nearest_neighbour", family="user", input_kind="Traj.", modes=1)(
            lambda **kw: None
        )
    assert model_info("constant_velocity").module == "baselines.constant_velocity"


def test_unknown_name_suggests_the_closest():
    with pytest.raises(MpbenchError, match="did you mean constant_velocity"):
        model_info("constant_velocty")
    with pytest.raises(MpbenchError, match="unknown model 'zzzz'; see `mpbench list`"):
        create_model("zzzz")


def test_overrides():
    model = create_model("constant_velocity", task="obs=20,horizon=12")  # sizes: the task's
    assert model.horizon == 12
    nn = create_model("nearest_neighbour", grid=(1, 3), folds=3)
    assert (nn.grid, nn.folds) == ((1, 3), 3)
    with pytest.raises(MpbenchError, match="bad option"):
        create_model("constant_velocity", no_such_option=1)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"family": "mine", "input_kind": "Traj.", "modes": 1}, "family"),
        ({"family": "user", "input_kind": "Traj+Map", "modes": 1}, "input kind"),
        ({"family": "user", "input_kind": "Traj.", "modes": 0}, "modes"),
    ],
)
def test_bad_registration(scratch, kw, match):
    with pytest.raises(ValueError, match=match):
        register_model("bad_model", **kw)(lambda **k: None)
    assert "bad_model" not in list_models()


def test_import_models():
    import_models(["baselines.constant_velocity"])  # already imported: fine
    with pytest.raises(MpbenchError, match=r"--import no\.such\.module: cannot import it"):
        import_models(["no.such.module"])


def test_import_models_finds_a_module_in_the_current_folder(tmp_path, monkeypatch):
    """As `python -m` does: the `mpbench` script's sys.path has its own folder, not the cwd."""
    import sys

    (tmp_path / "cwd_models_h4.py").write_text(
        "from baselines.constant_velocity import ConstantVelocity\n"
        "from mpbench.models.registry import register_model\n\n"
        "@register_model(family='user', input_kind='Traj.', modes=1)\n"
        "def cwd_model_h4():\n"
        "    return ConstantVelocity()\n"
    )
    (tmp_path / "broken_h4.py").write_text("raise RuntimeError('no weights here')\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.setattr(registry, "_MODELS", dict(registry._MODELS))
    monkeypatch.delitem(sys.modules, "cwd_models_h4", raising=False)
    import_models(["cwd_models_h4"])
    assert "cwd_model_h4" in list_models()
    assert sys.path[0] == str(tmp_path)
    with pytest.raises(MpbenchError, match=r"^--import broken_h4: importing it failed \(Runtime"):
        import_models(["broken_h4"])
    sys.modules.pop("cwd_models_h4", None)
