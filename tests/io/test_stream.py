"""Streamed tables: rows appended one at a time and as arrays come back in order, from parts or the folded file."""

import numpy as np
import pandas as pd
import pytest

from codrive_cli.io.stream import TableStream, read_table


def test_single_rows_and_array_appends_keep_their_order_across_parts(tmp_path):
    path = tmp_path / "t.parquet"
    stream = TableStream(path, ["t", "v"], rows_per_part=4)
    stream.append(t=0.0, v=1)                                         # single rows ...
    stream.append(t=np.float64(0.1), v=np.int64(2))
    stream.append(t=np.array([0.2, 0.3]), v=np.array([3, 4]))         # ... then arrays: a part of 4 rows
    stream.append(t=0.4, v=5)
    stream.append(t=np.array([0.5]), v=np.array([6]))
    expected = pd.DataFrame({"t": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], "v": [1, 2, 3, 4, 5, 6]})
    stream.flush()
    pd.testing.assert_frame_equal(read_table(path), expected)        # a killed run's parts
    stream.close()
    pd.testing.assert_frame_equal(read_table(path), expected)        # the folded file
    assert stream.rows == 6


def test_bad_appends_name_the_column(tmp_path):
    stream = TableStream(tmp_path / "t.parquet", ["t", "v"])
    with pytest.raises(ValueError, match="expected columns"):
        stream.append(t=0.0)
    with pytest.raises(ValueError, match="column v has 1 rows, expected 2"):
        stream.append(t=np.array([0.0, 1.0]), v=np.array([1]))
