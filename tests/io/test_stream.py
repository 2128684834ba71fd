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
    stream.append_row(t=0.4, v=5)                                     # (a row of scalars: the step's)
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
    with pytest.raises(ValueError, match="expected columns"):
        stream.append_row(t=0.0, w=1)
    with pytest.raises(ValueError, match="column v has 1 rows, expected 2"):
        stream.append(t=np.array([0.0, 1.0]), v=np.array([1]))


def test_arrow_parts_read_and_fold_as_parquet_parts_do(tmp_path):
    """The trajectory table's Arrow parts: readable while the run goes on, and folded into the same parquet file."""
    tables = {}
    for parts in ("parquet", "arrow"):
        path = tmp_path / f"{parts}.parquet"
        stream = TableStream(path, ["t", "vehicle", "x"], rows_per_part=3, parts=parts)
        for k in range(4):
            stream.append(t=np.full(2, 0.1 * k), vehicle=np.arange(2), x=np.array([k, -k], float))
        stream.flush()   # the part on the writer thread is written
        assert sorted(p.suffix for p in stream.parts_dir.iterdir()) == [f".{parts}"] * 2   # two parts of 4 rows
        assert read_table(path)["x"].tolist() == [0, 0, 1, -1, 2, -2, 3, -3]                # a killed run's rows
        stream.close()
        tables[parts] = read_table(path)
        assert not stream.parts_dir.exists()
    pd.testing.assert_frame_equal(tables["arrow"], tables["parquet"])
    assert len(tables["arrow"]) == 8 and tables["arrow"]["x"].tolist() == [0, 0, 1, -1, 2, -2, 3, -3]


def test_a_part_that_fails_to_write_raises_at_the_next_flush_and_leaves_the_rest_readable(tmp_path):
    """Parts are written on the writer thread: its error reaches the caller, and the parts before it stay."""
    path = tmp_path / "t.parquet"
    stream = TableStream(path, ["t", "v"], rows_per_part=2)
    stream.append(t=np.array([0.0, 0.1]), v=np.array([1, 2]))        # part 0, handed over
    stream.flush()
    stream.append(t=np.array([0.2]), v=np.array(["text"]))           # a part arrow cannot encode (text and an
    stream.append(t=np.array([0.3]), v=np.array([object()]))         # object in one column), handed over
    with pytest.raises(TypeError):
        stream.flush()
    assert read_table(path)["v"].tolist() == [1, 2]
