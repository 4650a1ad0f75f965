"""Data sources by scheme: usage errors, missing paths, and registering a source."""

from __future__ import annotations

import pytest

import mpbench.data.av1  # noqa: F401  (registers av1, so that tests can collide with it)
from mpbench.core.errors import DataError, MpbenchError
from mpbench.core.scene import Scene
from mpbench.data import sources
from mpbench.data.bulk import LoadOptions, LoadResult
from mpbench.data.sources import known_sources, load_source, register_source
from mpbench.data.splits import split_of
from tests.scenes import make_scene

OPTS = LoadOptions(cache=False, workers=1, progress=False)


def scene(scene_id: str) -> Scene:
    """A one-agent scene: all a split or a source registry looks at is the id."""
    return make_scene(1, scene_id=scene_id)


@pytest.fixture
def registry(monkeypatch):
    """A private copy of the source registry, so test sources do not outlive the test."""
    monkeypatch.setattr(sources, "_SOURCES", dict(sources._SOURCES))
    monkeypatch.setattr(sources, "_USAGE", dict(sources._USAGE))


def _error(spec: str, cls=MpbenchError, **kw) -> MpbenchError:
    with pytest.raises(cls) as e:
        load_source(spec, options=OPTS, **kw)
    assert "\n" not in str(e.value)
    return e.value


@pytest.mark.parametrize("spec", ["nope:/data", "AV1:/data", "/data/train.tar.gz", ""])
def test_unknown_scheme(spec):
    msg = str(_error(spec))
    assert "unknown scheme" in msg and "av1:PATH" in msg and "av2:PATH" in msg
    assert repr(spec) in msg


@pytest.mark.parametrize("spec", ["av1:", "av2:", "av1"])
def test_scheme_without_path(spec):
    e = _error(spec)
    assert not isinstance(e, DataError)
    assert "give a path" in str(e) and f"{spec.rstrip(':')}:PATH" in str(e)


@pytest.mark.parametrize("scheme", ["av1", "av2"])
@pytest.mark.parametrize("name", ["missing", "missing.tar.xz"])
def test_missing_path(tmp_path, scheme, name):
    e = _error(f"{scheme}:{tmp_path / name}", DataError)
    assert (e.kind, e.path) == ("not found", str(tmp_path / name))


def test_unknown_split_checked_first(tmp_path):
    e = _error(f"av1:{tmp_path / 'missing'}", split="validation")
    assert str(e).startswith("--split 'validation'")


def test_register_rejects_another_function(registry):
    with pytest.raises(ValueError, match="'av1' is already registered"):
        register_source("av1")(lambda arg, opts: LoadResult(f"av1:{arg}", []))
    loader = sources._SOURCES["av1"]
    assert register_source("av1")(loader) is loader  # the same function again: a no-op


def test_custom_source(registry):
    calls = []

    @register_source("fake", "fake:N")
    def load_fake(arg: str, opts: LoadOptions) -> LoadResult:
        calls.append((arg, opts))
        return LoadResult(f"fake:{arg}", [scene(str(i)) for i in range(int(arg))])

    assert "fake" in known_sources()
    result = load_source("fake:40", options=OPTS)
    assert calls == [("40", OPTS)]
    assert result.spec == "fake:40" and [s.scene_id for s in result.scenes] == [
        str(i) for i in range(40)
    ]
    val = load_source("fake:40", split="val", options=OPTS)
    assert [s.scene_id for s in val.scenes] == [
        str(i) for i in range(40) if split_of(str(i)) == "val"
    ]
    assert "fake:N" in str(_error("other:x"))  # listed among the known sources


def test_custom_source_default_usage(registry):
    register_source("plain")(lambda arg, opts: LoadResult(f"plain:{arg}", [scene("a")]))
    assert "plain:ARG" in str(_error("other:x"))
    assert [s.scene_id for s in load_source("plain", options=OPTS).scenes] == ["a"]  # no ARG: fine
