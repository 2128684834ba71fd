"""Arrow columns for `RecordingStream.send_columns`, built from whole numpy arrays.

rerun's component Batch classes convert and validate their input item by item in Python; a recording of 2000
steps would spend most of its time there. `send_columns` takes any `ComponentBatchLike` (an object with
`as_arrow_array()`), so the arrays are built here in one piece, with rerun's own arrow type for each component,
and cut into rows by offsets. A slice of a column is zero-copy, so one array can feed many entities.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import rerun as rr

TIMELINE = "sim_time"


class Arrow(NamedTuple):
    """An arrow array as a rerun ComponentBatchLike."""

    array: pa.Array

    def as_arrow_array(self) -> pa.Array:
        return self.array


@functools.lru_cache(maxsize=None)
def arrow_type(descriptor) -> pa.DataType:
    """The arrow type rerun stores the component of `descriptor` as (e.g. fixed_size_list<float32>[3]): the one
    its generated Batch class declares (tests/recording/test_columns.py compares with what those classes build)."""
    batch = getattr(rr.components, descriptor.component_type.rsplit(".", 1)[-1] + "Batch")
    return batch._ARROW_DATATYPE


def values(descriptor, data, strip_lengths: np.ndarray | None = None) -> pa.Array:
    """One arrow array of the component of `descriptor`.

    data: (M, k) for fixed-size vectors (positions, quaternions), (M,) for scalars, packed colours and strings;
    for line strips, (P, 3) points that `strip_lengths` (S,) cut into S strips.
    """
    kind = arrow_type(descriptor)
    if pa.types.is_list(kind):   # a line strip: a list of fixed-size points
        points = values_of_type(kind.value_type, data)
        return pa.ListArray.from_arrays(offsets(strip_lengths), points, type=kind)
    return values_of_type(kind, data)


def values_of_type(kind: pa.DataType, data) -> pa.Array:
    if pa.types.is_fixed_size_list(kind):
        flat = np.ascontiguousarray(data, dtype=kind.value_type.to_pandas_dtype()).reshape(-1)
        return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=kind)
    if pa.types.is_string(kind):
        return data if isinstance(data, pa.Array) else pa.array(data, type=kind)
    return pa.array(np.asarray(data, dtype=kind.to_pandas_dtype()), type=kind)


def offsets(lengths) -> np.ndarray:
    """(R,) row lengths -> (R + 1,) int32 offsets: row r holds items offsets[r]:offsets[r + 1]."""
    out = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=out[1:])
    return out


def column(descriptor, array: pa.Array, row_offsets: np.ndarray | None = None) -> rr.ComponentColumn:
    """A component column with rows array[row_offsets[r]:row_offsets[r + 1]]; one item per row by default."""
    if row_offsets is None:
        row_offsets = np.arange(len(array) + 1, dtype=np.int32)
    return rr.ComponentColumn(descriptor, Arrow(array), offsets=row_offsets)


class TimeIndex(NamedTuple):
    """The sim_time column of R rows as a rerun TimeColumnLike (rr.TimeColumn validates in Python: ~50 us)."""

    nanos: pa.Array   # (R,) duration[ns]

    def timeline_name(self) -> str:
        return TIMELINE

    def as_arrow_array(self) -> pa.Array:
        return self.nanos


def times(t) -> list[TimeIndex]:
    """t: (R,) [s] -> the sim_time index, in ns rounded to nearest as `set_time` rounds (so rows line up)."""
    nanos = np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return [TimeIndex(pa.array(nanos).view(pa.duration("ns")))]   # a view: converting to duration is ~40x slower
