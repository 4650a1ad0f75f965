"""The registry of formats: a file's format from its suffix and content, --out's format from its
suffix and the task; bad requests are one line naming --out or --pred."""

from __future__ import annotations

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2
from mpbench.formats import av2_challenge, mpbench_parquet, npz
from mpbench.formats.registry import FORMATS, reading_format, submission_format
from tests.formats.common import prediction


@pytest.mark.parametrize(
    ("name", "task", "message"),
    [
        ("sub.parquet", AV1, "challenge submission parquet is for the av2 task, not av1"),
        ("sub.h5", AV2, "argoverse-api's h5 is for the av1 task, not av2"),
        ("sub.csv", AV2, "give a file ending in .npz .*, .parquet .*, .h5"),
    ],
)
def test_format_for_the_task(tmp_path, name, task, message):
    with pytest.raises(MpbenchError, match=message) as e:
        submission_format(tmp_path / name, task)
    assert str(e.value).startswith(f"--out {tmp_path / name}: ")
    assert submission_format(tmp_path / "ok.npz", task) == "npz"


def test_a_file_is_read_in_the_format_its_suffix_and_columns_say(tmp_path):
    """Both parquet formats share .parquet: av2-api's columns tell its files apart, mpbench's
    takes the rest (an unreadable file too, whose reader names the problem); .pq reads as
    .parquet; a suffix no format reads is one line naming --pred."""
    pred = prediction(s=2, k=2, horizon=5)
    av2_challenge.write(tmp_path / "a.parquet", pred, ["1", "2"])
    mpbench_parquet.write(tmp_path / "m.PQ", pred)
    npz.write(tmp_path / "n.npz", pred)
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    got = {p: reading_format(tmp_path / p).name for p in ("a.parquet", "m.PQ", "n.npz")}
    assert got == {"a.parquet": "av2", "m.PQ": "parquet", "n.npz": "npz"}
    assert reading_format(tmp_path / "bad.parquet") is mpbench_parquet.FORMAT
    with pytest.raises(MpbenchError, match=r"^--pred .*x\.h5: give an \.npz or \.parquet pred"):
        reading_format(tmp_path / "x.h5")


def test_every_format_is_one_module_with_unique_names():
    """Each FORMAT names itself once, and each --out suffix `predict` writes is one format's."""
    names = [f.name for f in FORMATS]
    written = [f.predict_suffix for f in FORMATS if f.predict_suffix is not None]
    assert len(set(names)) == len(names) and len(set(written)) == len(written)
    assert all(f.read is not None or f.write is not None for f in FORMATS)
