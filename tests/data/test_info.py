"""`mpbench data info`'s table, from a LoadResult built in code."""

from __future__ import annotations

import re

from mpbench.core.errors import DataError
from mpbench.data.av1 import parse_av1_csv
from mpbench.data.bulk import LoadResult
from mpbench.data.info import rejection_rows, render, summary_rows
from tests.data import av1_files

DROP = sorted(av1_files.OTHERS)  # OTHERS track ids: dropping some changes a scene's agent count


def _scene(name: str, drop: int = 0, **kw):
    rows = [r for r in av1_files.av1_rows(**kw) if r[1] not in DROP[:drop]]
    return parse_av1_csv(name, av1_files.render(rows))


def _result() -> LoadResult:
    scenes = [
        _scene("d/1.csv", drop=2),  # 4 agents
        _scene("d/2.csv", city="MIA", gap_after=10, seed=1),  # 6 agents, a 0.3 s gap
        _scene("d/3.csv", n_steps=20, seed=2),  # 5 agents (one OTHERS is future only), no future
    ]
    rejected = [
        DataError("d/4.csv", "empty file"),
        DataError("d/5.csv", "no AGENT track", "0 AGENT tracks (need exactly one)"),
        DataError("d/6.csv", "empty file", "no rows below the header"),
    ]
    return LoadResult(
        "av1:d", scenes, rejected, n_files=6, seconds=1.234, cache="miss", content_hash="ab" * 20
    )


def table_value(text: str, label: str) -> str:
    """The value of the summary row whose label starts with `label`."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0].startswith(label):
            return cells[1]
    raise AssertionError(f"no row {label!r} in\n{text}")


def counts(value: str) -> list[tuple[str, int]]:
    """'PIT 2 · MIA 1' (or 'PIT (2) · MIA (1)') -> [("PIT", 2), ("MIA", 1)], in order."""
    if value == "-":
        return []
    parts = [re.fullmatch(r"(.+?) \(?([\d,]+)\)?", p) for p in value.split(" · ")]
    assert all(parts), value
    return [(m[1], int(m[2].replace(",", ""))) for m in parts]


def test_agent_counts_of_the_fixture():
    assert [s.n_agents for s in _result().scenes] == [4, 6, 5]


def test_render_summary():
    text = render(_result(), "all")
    assert table_value(text, "source") == "av1:d" and table_value(text, "split").startswith(
        "all (mpbench's 80/10/10"
    )
    assert table_value(text, "files read") == "6" and table_value(text, "files rejected") == "3"
    assert table_value(text, "scenes") == "3"
    assert counts(table_value(text, "cities")) == [("PIT", 2), ("MIA", 1)]
    assert table_value(text, "agents per scene (min / median / max)") == "4 / 5 / 6"
    assert counts(table_value(text, "observed steps")) == [("20", 3)]
    assert counts(table_value(text, "future steps")) == [("30", 2), ("0", 1)]
    assert counts(table_value(text, "time step")) == [("0.1 s", 3)]
    timing = table_value(text, "irregular timing")
    assert timing.startswith("33.3% (1 scenes)") and "largest gap 0.30 s" in timing
    assert table_value(text, "load time") == "1.23 s"
    assert table_value(text, "cache") == "miss (key abababababab)"


def test_render_rejections():
    text = render(_result(), "all")
    _, _, table = text.partition("Rejected files by reason:")
    assert table, text
    lines = [line for line in table.splitlines() if line.startswith("|")]
    assert "reason" in lines[0] and "files" in lines[0] and "first example" in lines[0]
    body = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    assert body == [
        ["empty file", "2", "d/4.csv: empty file"],  # most common first, with its first example
        ["no AGENT track", "1", "d/5.csv: 0 AGENT tracks (need exactly one)"],
    ]
    assert rejection_rows(_result())[0] == ("empty file", 2, "d/4.csv: empty file")


def test_render_without_rejections():
    result = _result()
    result.rejected = []
    text = render(result, "val")
    assert "Rejected" not in text and table_value(text, "split").startswith("val (")


def test_render_without_scenes():
    result = LoadResult("av1:d", [], [DataError("d/4.csv", "empty file")])
    text = render(result, "test")
    assert table_value(text, "scenes") == "0" and table_value(text, "cities") == "-"
    assert (
        table_value(text, "agents per scene") == "-"
        and table_value(text, "irregular timing") == "-"
    )
    assert [value for _, value in summary_rows(result, "test")].count("-") >= 5
    assert "d/4.csv: empty file" in render(result, "test")


def test_summary_from_a_store_equals_the_summary_of_its_scenes(tmp_path):
    """The columns read from a store (no scene built) say what the scenes themselves say."""
    from dataclasses import replace

    from mpbench.data.cache import SceneCache

    listed = _result()
    cache = SceneCache(tmp_path / "c")
    cache.save("k", "av1:d", listed.scenes)
    stored, _ = cache.load("k")
    assert summary_rows(replace(listed, scenes=stored), "all") == summary_rows(listed, "all")
    picked = replace(listed, scenes=[listed.scenes[2], listed.scenes[0]])
    assert summary_rows(replace(listed, scenes=stored.select([2, 0])), "all") == summary_rows(
        picked, "all"
    )
