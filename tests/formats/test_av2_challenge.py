"""av2-api's challenge parquet: the file `predict` writes reads as av2-api reads it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mpbench.core.task import AV2
from mpbench.formats.av2_challenge import AV2_COLUMNS
from mpbench.formats.registry import write_submission
from tests.formats.common import prediction, top6


def test_av2_parquet_reads_as_av2_api_reads_it(tmp_path):
    """By hand: the six most probable of eight modes, renormalised, most probable first, one row
    per (scenario, focal track, mode), the columns and types of av2-api's SUBMISSION_COL_NAMES;
    read back as `from_parquet` does (pandas, grouped by scenario, lists stacked), exact."""
    pred = prediction()
    tracks = ["11", "22", "33"]
    path = tmp_path / "sub.parquet"
    assert write_submission(path, pred, tracks, AV2) == "av2"
    table = pq.read_table(path)
    assert tuple(table.column_names) == AV2_COLUMNS
    kinds = [table.schema.field(c).type for c in AV2_COLUMNS]
    assert all(pa.types.is_string(k) for k in kinds[:2]) and pa.types.is_float64(kinds[2])
    assert all(pa.types.is_list(k) and pa.types.is_float64(k.value_type) for k in kinds[3:])
    df = pd.read_parquet(path)
    assert len(df) == 3 * 6
    want_t, want_p = top6(pred)
    for i, (sid, rows) in enumerate(df.groupby("scenario_id", sort=False)):
        assert sid == pred.scene_ids[i] and set(rows["track_id"]) == {tracks[i]}
        xy = np.stack(
            [np.stack(rows["predicted_trajectory_x"]), np.stack(rows["predicted_trajectory_y"])],
            axis=-1,
        )
        np.testing.assert_array_equal(xy, want_t[i])
        np.testing.assert_allclose(rows["probability"].to_numpy(), want_p[i], rtol=1e-15)
        assert np.isclose(1.0, rows["probability"].sum())
