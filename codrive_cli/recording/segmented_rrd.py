"""An .rrd file that rerun verifies and loads at every moment of a run: a SIGKILL loses only the segment in flight.

rerun's file sink writes the footer (the chunk index `rerun rrd verify` requires) only when it closes. A file of
footer-terminated streams, one per flush, is no way out either: verify rejects a second footer of the same
recording, and a footer's chunk offsets count from the start of the file, so only a stream at byte 0 may keep its
footer. Hence the layout while a run goes on:

    stream 0         the static data (scenario, map, blueprint) with its footer: the file's only footer, at byte 0
    stream 1, 2, ... one encoded segment each: rerun's stream header and messages, the footer cut off

Each segment is appended with one write and fdatasync. rerun's decoder reads a stream header that follows a stream
without end marker as the next stream, and stops without error at a truncated tail, so a file cut anywhere after
stream 0 verifies and reads back every message written before the cut. Stream 0 is written beside the file and
renamed into place, so the file is never a torn stream 0.

At close, `rerun rrd filter` (no filter: a streaming decode and re-encode in rerun's own process, linear in the
chunks, bounded memory) rewrites the file as one ordinary stream whose footer indexes every chunk; the result is
written beside and renamed over the file, so a kill during close leaves the segmented file. `rerun rrd route` is no
substitute: it needs every segment's footer and merges their schemas in time quadratic in the segments.
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import warnings
from pathlib import Path

STREAM_HEADER_BYTES = 12      # RRF2, version, options
STREAM_FOOTER_BYTES = 32      # rerun's StreamFooter: u64 start, u64 len, u32 crc of the footer, RRF2FOOT, u32 count
MESSAGE_HEADER_BYTES = 16     # u64 kind, u64 payload length
END_KIND = 0
FOOTER_MAGIC = b"RRF2FOOT"


def footer_start(stream: bytes) -> int:
    """Offset of the end-of-stream message (the footer follows it) of one encoded RRD stream, read from its
    StreamFooter; len(stream) for a stream without footer."""
    if len(stream) < STREAM_HEADER_BYTES + STREAM_FOOTER_BYTES or stream[-12:-4] != FOOTER_MAGIC:
        return len(stream)
    payload_start, = struct.unpack_from("<Q", stream, len(stream) - STREAM_FOOTER_BYTES)
    end = payload_start - MESSAGE_HEADER_BYTES
    kind, = struct.unpack_from("<Q", stream, end)
    if kind != END_KIND:
        raise ValueError(f"no end-of-stream message at byte {end} of an RRD stream")
    return end


def rerun_cli() -> str | None:
    """The rerun binary shipped with rerun-sdk (or one on PATH)."""
    try:
        import rerun_cli as package

        binary = Path(package.__file__).with_name("rerun")
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    return shutil.which("rerun")


def _write(fd: int, data: memoryview) -> None:
    while data:
        data = data[os.write(fd, data):]


class SegmentedRrd:
    """Appends encoded RRD streams (rerun MemoryRecording drains) to `path`; `close` makes it one stream."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._tmp_path = self.path.with_name(f".{self.path.name}.tmp")
        self._fd: int | None = None
        self.size = 0            # bytes in the file
        self.n_segments = 0      # streams in the file

    def append(self, stream: bytes) -> None:
        """The first stream goes in whole (its footer is the file's); later ones without their footer."""
        if self._fd is None:
            self._create(stream)
            return
        cut = footer_start(stream)
        if cut <= STREAM_HEADER_BYTES:   # nothing was sent since the last segment
            return
        _write(self._fd, memoryview(stream)[:cut])
        os.fdatasync(self._fd)
        self.size += cut
        self.n_segments += 1

    def _create(self, stream: bytes) -> None:
        fd = os.open(self._tmp_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        _write(fd, memoryview(stream))
        os.fdatasync(fd)
        os.replace(self._tmp_path, self.path)   # fd stays the file's: the segments go on after stream 0
        self._fd, self.size, self.n_segments = fd, len(stream), 1

    def close(self) -> bool:
        """Close the file and rewrite it as one stream; True when it is one stream."""
        if self._fd is None:   # never written, or closed already
            return False
        os.close(self._fd)
        self._fd = None
        return self.n_segments == 1 or join_segments(self.path, self._tmp_path)


def join_segments(path: Path, tmp_path: Path | None = None) -> bool:
    """Rewrite a segmented .rrd as one RRD stream with one footer, in place (also the file of a killed run, less
    its cut-off tail). False, with a warning, when the rerun binary is missing or fails: the file stays segmented,
    which rerun verifies and loads all the same."""
    path = Path(path)
    tmp_path = tmp_path or path.with_name(f".{path.name}.tmp")
    binary = rerun_cli()
    if binary is None:
        warnings.warn("rerun binary not found: the .rrd stays segmented", RuntimeWarning, stacklevel=2)
        return False
    env = {**os.environ, "RERUN_ANALYTICS": "false"}
    try:
        done = subprocess.run([binary, "rrd", "filter", str(path), "-o", str(tmp_path)], env=env,
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        failure = done.stderr.decode(errors="replace")[-2000:] if done.returncode else None
    except OSError as exc:
        failure = str(exc)
    if failure is not None:
        tmp_path.unlink(missing_ok=True)
        warnings.warn(f"rerun rrd filter failed, the .rrd stays segmented: {failure}", RuntimeWarning,
                      stacklevel=2)
        return False
    with open(tmp_path, "rb+") as joined:
        os.fsync(joined.fileno())
    os.replace(tmp_path, path)
    return True
