"""Streamed episode tables: readable at every moment, bounded in memory, one file when the episode ends.

While an episode runs, a table is written as numbered parts in `<name>.parquet.parts/`, each one complete and
atomically renamed into place, so a run killed at any moment (even SIGKILL) leaves readable rows up to the last
part. A part is a parquet file, or (parts="arrow", for the large trajectory table) an uncompressed Arrow IPC file:
25x cheaper to write than parquet (8 against 194 ms for 200,000 rows of 8 columns), so a run encodes its parquet
once, at the end, instead of once per part in the loop and again when folding. `close()` folds the parts into
`<name>.parquet`, one row group per part, read one at a time (memory stays bounded), then removes them.
`read_table` reads either form. A part is encoded and written on the stream's writer thread while the loop
goes on (pyarrow and the fsync release the GIL): 0.16 s of a 600-s Helsinki run's loop at 200 taxis, and the
loop's own thread is the one that decides its speed. At most one part is in flight; the next part, and `close`,
wait for it, and raise its error if it failed. JSON lines are appended and flushed line by line, so every complete
line of a killed run is there.
"""

from __future__ import annotations

import json
import shutil
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.feather as feather
import pyarrow.parquet as pq

from codrive_cli.io.atomic import atomic_path

PARTS_SUFFIX = ".parts"
PART_SUFFIXES = {"parquet": ".parquet", "arrow": ".arrow"}
_SEQUENCES = (np.ndarray, list, tuple)   # what append takes as a column of rows (np.ndim is slow per value)


class TableStream:
    """Rows of one table, sent as column arrays and written every `rows_per_part` rows or `part_wall_s` seconds
    of wall time, whichever comes first (so a slow, large run loses at most the last few seconds when killed).

    columns: the column names; `append(**arrays)` takes equal-length 1-D arrays (or scalars for one row); parts:
    the parts' format, "parquet" or "arrow" (the module docstring).
    """

    def __init__(self, path: Path, columns: list[str], rows_per_part: int = 200_000, part_wall_s: float = 5.0,
                 parts: str = "parquet"):
        self.path, self.columns, self.rows_per_part = Path(path), list(columns), int(rows_per_part)
        self.part_suffix = PART_SUFFIXES[parts]
        self.part_wall_s = float(part_wall_s)
        self._last_part = time.monotonic()
        self.parts_dir = self.path.with_name(self.path.name + PARTS_SUFFIX)
        shutil.rmtree(self.parts_dir, ignore_errors=True)
        self.path.unlink(missing_ok=True)
        self.parts_dir.mkdir(parents=True)
        self._column_set = set(self.columns)
        self._chunks: dict[str, list[np.ndarray]] = {c: [] for c in self.columns}
        self._rows: list[list] = []   # single rows not yet folded into _chunks
        self._buffered = 0
        self._parts = 0
        self.rows = 0
        self._writer: ThreadPoolExecutor | None = None   # started at the first part
        self._in_flight: Future | None = None            # the part being written

    def append_row(self, **values: Any) -> None:
        """One row of scalars (a step's metrics), folded into columns at the flush: `append` without its test for
        sequences, which cost more than the row."""
        if values.keys() != self._column_set:
            raise ValueError(f"expected columns {self.columns}, got {sorted(values)}")
        self._rows.append([values[name] for name in self.columns])
        self._appended(1)

    def append(self, **arrays: Any) -> None:
        if arrays.keys() != self._column_set:
            raise ValueError(f"expected columns {self.columns}, got {sorted(arrays)}")
        values = [arrays[name] for name in self.columns]
        if not any(isinstance(v, _SEQUENCES) for v in values):   # one row, folded at the flush
            self._rows.append(values)
            length = 1
        else:
            columns = [v if isinstance(v, np.ndarray) and v.ndim == 1 else np.atleast_1d(np.asarray(v))
                       for v in values]
            length = len(columns[0])
            for name, a in zip(self.columns, columns):
                if len(a) != length:
                    raise ValueError(f"column {name} has {len(a)} rows, expected {length}")
            self._fold_rows()
            for name, a in zip(self.columns, columns):
                self._chunks[name].append(a)
        self._appended(length)

    def _appended(self, length: int) -> None:
        """Count `length` rows in; hand a part over once there are enough of them or it is time."""
        self._buffered += length
        self.rows += length
        if self._buffered >= self.rows_per_part or time.monotonic() - self._last_part > self.part_wall_s:
            self.flush(wait=False)

    def _fold_rows(self) -> None:
        """Turn the rows appended one at a time into column arrays, in order."""
        if self._rows:
            for name, column in zip(self.columns, zip(*self._rows)):
                self._chunks[name].append(np.asarray(column))
            self._rows = []

    def flush(self, wait: bool = True) -> None:
        """Write the buffered rows as the next complete part, on the writer thread after the part in flight; with
        `wait`, return once it is written (append hands parts over without waiting)."""
        if not self._buffered:
            if wait:
                self._wait()
            return
        self._fold_rows()
        self._wait()
        if self._writer is None:
            self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"parts-{self.path.stem}")
        target = self.parts_dir / f"part-{self._parts:06d}{self.part_suffix}"
        self._in_flight = self._writer.submit(_write_part, target, self.columns, self._chunks)
        self._parts += 1
        self._last_part = time.monotonic()
        self._chunks = {c: [] for c in self.columns}
        self._buffered = 0
        if wait:
            self._wait()

    def _wait(self) -> None:
        """Wait for the part in flight; raise its error if writing it failed."""
        if self._in_flight is not None:
            in_flight, self._in_flight = self._in_flight, None
            in_flight.result()

    def close(self) -> Path:
        """Fold the parts into `path` (one row group each) and remove them."""
        try:
            self.flush()
        finally:
            if self._writer is not None:
                self._writer.shutdown()
                self._writer = None
        parts = _parts(self.parts_dir)
        with atomic_path(self.path) as tmp:
            if parts:
                first = _read_part(parts[0])
                with pq.ParquetWriter(tmp, first.schema) as writer:
                    writer.write_table(first)
                    for part in parts[1:]:
                        writer.write_table(_read_part(part))
            else:
                pq.write_table(pa.table({c: pa.array([], type=pa.float64()) for c in self.columns}), tmp)
        shutil.rmtree(self.parts_dir, ignore_errors=True)
        return self.path


def _write_part(target: Path, columns: list[str], chunks: dict[str, list[np.ndarray]]) -> None:
    """One part from the column chunks, atomically: Arrow IPC (uncompressed) or parquet by its suffix."""
    table = pa.table({c: np.concatenate(chunks[c]) for c in columns})
    with atomic_path(target) as tmp:
        if target.suffix == ".arrow":
            feather.write_feather(table, tmp, compression="uncompressed")
        else:
            pq.write_table(table, tmp)


def read_table(path: Path) -> pd.DataFrame:
    """A streamed table: the finished file, or the parts a killed run left behind (possibly none)."""
    path = Path(path)
    if path.is_file():
        return pd.read_parquet(path)
    parts = _parts(path.with_name(path.name + PARTS_SUFFIX))
    if not parts:
        raise FileNotFoundError(f"neither {path} nor any of its parts exist")
    return pd.concat([_read_part(p).to_pandas() for p in parts], ignore_index=True)


def _parts(folder: Path) -> list[Path]:
    """A table's complete parts in order (either format; a part being written is a hidden .tmp file)."""
    return sorted(p for suffix in PART_SUFFIXES.values() for p in folder.glob(f"part-*{suffix}"))


def _read_part(path: Path) -> pa.Table:
    return feather.read_table(path) if path.suffix == ".arrow" else pq.read_table(path)


class JsonLines:
    """An append-only JSON-lines file, flushed after every line; counts lines per `kind` key if present."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", encoding="utf-8")
        self.count = 0

    def write(self, record: dict) -> None:
        self._file.write(json.dumps(record, default=str) + "\n")
        self._file.flush()
        self.count += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
