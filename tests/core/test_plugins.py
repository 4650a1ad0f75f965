"""Plug-ins by entry point: an installed package's models, runtimes and sources are found by
their registries, and a broken one is a one-line error naming it."""

from __future__ import annotations

import sys
import textwrap

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.core.plugins import GROUPS, load_entry_points
from mpbench.data import sources
from mpbench.profile.runtimes import registry as runtimes

PLUGIN = """
from mpbench.data.bulk import LoadResult
from mpbench.data.sources import register_source
from mpbench.profile.runtimes import register_runtime


@register_source("plugsrc", "plugsrc:ARG")
def load(arg, options):
    return LoadResult(f"plugsrc:{arg}", [])


@register_runtime("plug-runtime", exact=True, description="a plug-in's runtime")
def prepare(model, workdir, device, threads):
    raise NotImplementedError
"""


def _install(tmp_path, monkeypatch, entry_points: str, module: str = PLUGIN) -> None:
    """A distribution `plugdemo` on sys.path: a module and a dist-info with `entry_points`."""
    (tmp_path / "plugdemo_mod.py").write_text(module)
    info = tmp_path / "plugdemo-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: plugdemo\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "plugdemo_mod", raising=False)
    monkeypatch.setattr(sources, "_SOURCES", dict(sources._SOURCES))
    monkeypatch.setattr(sources, "_USAGE", dict(sources._USAGE))
    monkeypatch.setattr(sources, "_plugins_loaded", False)
    monkeypatch.setattr(runtimes, "_RUNTIMES", dict(runtimes._RUNTIMES))
    monkeypatch.setattr(runtimes, "_plugins_loaded", False)


def test_runtime_and_source_by_entry_point(tmp_path, monkeypatch):
    builtin = runtimes.list_runtimes()
    _install(
        tmp_path,
        monkeypatch,
        """
        [mpbench.sources]
        plugsrc = plugdemo_mod
        [mpbench.runtimes]
        plug-runtime = plugdemo_mod
        """,
    )
    assert "plugsrc" in sources.known_sources()
    assert sources.load_source("plugsrc:x").scenes == []
    assert runtimes.list_runtimes() == [*builtin, "plug-runtime"]
    assert runtimes.get_runtime("plug-runtime").exact


def test_broken_plugin_is_one_line(tmp_path, monkeypatch):
    _install(tmp_path, monkeypatch, "[mpbench.runtimes]\nbad = plugdemo_mod\n", "1 / 0\n")
    with pytest.raises(MpbenchError) as e:
        runtimes.list_runtimes()
    msg = str(e.value)
    assert "\n" not in msg and "'bad'" in msg and "mpbench.runtimes" in msg
    assert "division by zero" in msg


def test_unknown_group():
    assert "mpbench.models" in GROUPS
    with pytest.raises(ValueError, match="unknown entry-point group"):
        load_entry_points("mpbench.nope")
