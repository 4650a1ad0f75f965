"""Paths as outputs show them: relative to the repository, ../shared/..., or a placeholder of the
option that gave them; run files written so, and resumed whatever the spelling."""

from __future__ import annotations

import json
import tempfile

import pytest

from mpbench.core.paths import (
    REPO_ROOT,
    SHARED_ROOT,
    legend,
    placeholders_of,
    shown_command,
    shown_json,
    shown_path,
    shown_tex,
    shown_text,
)

TMP = tempfile.gettempdir()


@pytest.mark.parametrize(
    ("path", "shown"),
    [
        (f"{REPO_ROOT}/mpbench/models/checkpoints/av1/x.pt", "mpbench/models/checkpoints/av1/x.pt"),
        (str(REPO_ROOT), "."),
        (f"{SHARED_ROOT}/data/osm", "../shared/data/osm"),
        (f"{TMP}/mpbench-onnx-1/a.onnx", "$TMPDIR/mpbench-onnx-1/a.onnx"),
        ("/elsewhere/seeds/av1/m/seed0.pt", "$CHECKPOINTS/m/seed0.pt"),
        ("/opt/unknown/a", "/opt/unknown/a"),  # no root holds it: kept
        ("results/x", "results/x"),  # relative: kept
    ],
)
def test_shown_path(path, shown):
    assert shown_path(path, {"$CHECKPOINTS": "/elsewhere/seeds/av1"}) == shown


def test_a_folder_beside_the_repository_is_not_in_it():
    assert not shown_path(f"{REPO_ROOT}x/a", {}).startswith(("x/", "a"))


def test_a_command_shows_its_own_options_paths():
    """--opt VALUE, --opt=VALUE and scheme:path alike; a file's folder stands for it; a path in
    the repository or the shared data needs no placeholder; each placeholder has a legend."""
    argv = ["mpbench", "run", "--checkpoints", "/x/seeds", "--map=osm:/y/osm", "--data"]
    argv += [f"av1:{SHARED_ROOT}/data/a.tar.xz", "--checkpoint", "/z/w/m.pt", "--out", "results/r"]
    assert placeholders_of(argv) == {
        "$CHECKPOINTS": "/x/seeds",
        "$MAP": "/y/osm",
        "$CHECKPOINT": "/z/w",
    }
    shown = shown_command(argv)
    assert shown == (
        "mpbench run --checkpoints $CHECKPOINTS --map=osm:$MAP --data "
        "av1:../shared/data/a.tar.xz --checkpoint $CHECKPOINT/m.pt --out results/r"
    )
    assert [line.split("`")[1] for line in legend([shown])] == [
        "$CHECKPOINT",
        "$CHECKPOINTS",
        "$MAP",
    ]
    assert "--checkpoints, outside the repository" in legend([shown])[1]


def test_text_tex_and_json():
    named = {"$WORK": "/w"}
    text = "see /w/a.pt, https://example.org/x and p50 / p90 (ms/scene)"
    assert (
        shown_text(text, named) == "see $WORK/a.pt, https://example.org/x and p50 / p90 (ms/scene)"
    )
    tex = "% run --work /w\n\\texttt{--work /w/a\\_b}\n"
    assert shown_tex(tex, named) == "% run --work $WORK\n\\texttt{--work \\$WORK/a\\_b}\n"
    doc = {"path": "/w/m.onnx", "sha1": "ab12" * 10, "n": 3, "xs": [1.5, "/w"]}
    assert shown_json(doc, named) == {
        "path": "$WORK/m.onnx",
        "sha1": "ab12" * 10,
        "n": 3,
        "xs": [1.5, "$WORK"],
    }


def test_a_run_file_shows_paths_and_resumes_under_another_spelling(tmp_path):
    """The file holds the paths shown (the run in memory keeps them real); a map given as an
    absolute path into the repository and as the relative one is the same run."""
    from mpbench.run.records import RunFile, RunHeader

    identity = {"data": "synthetic", "split": "val", "content_hash": "abc", "settings": {}}
    header = RunHeader.new(**identity, map=f"osm:{REPO_ROOT}/maps/x")
    header.notes.append(f"m: weights from {TMP}/ck/m.pt")
    run = RunFile.open(tmp_path, header)
    saved = json.loads((tmp_path / "run.json").read_text())
    assert saved["header"]["map"] == "osm:maps/x" and run.header.map == f"osm:{REPO_ROOT}/maps/x"
    assert saved["header"]["notes"] == ["m: weights from $TMPDIR/ck/m.pt"]
    del run  # its lock goes with it
    again = RunFile.open(tmp_path, RunHeader.new(**identity, map="osm:maps/x"))
    assert len(again.sessions) == 2
