"""What every format shares: the checks of a file read, over the one value rule of predictions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mpbench.core.contract import OUTPUT_FAULTS, value_faults
from mpbench.core.errors import MpbenchError
from mpbench.formats.av2_challenge import ROW_FAULTS
from mpbench.formats.common import FILE_FAULTS, PredictionFile, check_file


def _file(t, p, ids=("a", "b", "c")) -> PredictionFile:
    return PredictionFile(Path("f.npz"), "npz", np.array(ids), t, p)


def test_the_value_rule_is_worded_by_every_check():
    """A model's output, a file's scenes and av2-api's rows obey one rule: each of its faults
    has a wording in each of the three, and the rule flags exactly the scenes at fault."""
    t, p = np.zeros((3, 2, 4, 2)), np.full((3, 2), 0.5)
    t[1, 0, 3, 1], p[2, 1], p[0, 0] = np.inf, -0.1, np.nan
    faults = value_faults(t, p)
    for wording in (FILE_FAULTS, ROW_FAULTS, OUTPUT_FAULTS):
        assert set(wording) == {fault for fault, _ in faults}
    assert [np.flatnonzero(bad).tolist() for _, bad in faults] == [[1], [0], [2]]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda t, p: (t, p * [[1, -1]] * [[1], [0], [1]]),
            "negative probabilities of 2 scene\\(s\\): a, c",
        ),
        (lambda t, p: (t * np.nan, p), "NaN or inf in the trajectories of 3 scene\\(s\\): a, b, c"),
        (lambda t, p: (t[:, :0], p[:, :0]), r"f\.npz: no predictions"),
    ],
    ids=["negative", "nan", "empty"],
)
def test_check_file(change, message):
    t, p = change(np.zeros((3, 2, 4, 2)), np.full((3, 2), 0.5))
    with pytest.raises(MpbenchError, match=message):
        check_file(_file(t, p))
    with pytest.raises(MpbenchError, match=r"f\.npz: duplicate scene ids: a"):
        check_file(_file(np.zeros((3, 2, 4, 2)), np.ones((3, 2)), ids=("a", "b", "a")))
    ok = _file(np.zeros((3, 2, 4, 2)), np.ones((3, 2)))
    assert check_file(ok) is ok
