"""Recording every tick off the hot path: a bounded queue and a writer thread.

The tick hands a tuple of floats to :meth:`Recorder.put`, which never blocks: when the queue is
full the row is dropped and counted. The writer thread batches rows and appends them to an
Apache Arrow IPC *stream* file (``.arrows``), flushing after every batch. Why Arrow IPC:

* standard and efficient: columnar binary, typed, opened by pandas, polars, DuckDB, R and
  MATLAB (via Parquet conversion, ``ppcdm_ctrl.telemetry.to_parquet``) without a custom parser;
* append-only stream with one self-contained batch per flush, so a ``kill -9`` or a power cut
  leaves every batch written before the last flush readable (:func:`read_recording` stops at a
  torn last batch), unlike Parquet or HDF5, whose files need a footer or consistent metadata.

Files rotate by size or age (``ticks-YYYYmmdd-HHMMSS-N.arrows``).
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import pyarrow as pa

FLUSH_EVERY_S = 0.5


class Recorder:
    """Writes rows of *columns* (floats) to rotating Arrow IPC stream files in *directory*."""

    def __init__(
        self,
        directory: str | Path,
        columns: Sequence[str],
        queue_size: int = 4096,
        rotate_bytes: int = 64 * 1024 * 1024,
        rotate_s: float = 3600.0,
        prefix: str = "ticks",
    ) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        self.schema = pa.schema([(c, pa.float64()) for c in self.columns])
        self.rotate_bytes = rotate_bytes
        self.rotate_s = rotate_s
        self.prefix = prefix
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self.dropped = 0
        self.accepted = 0  # rows handed to the writer
        self.written = 0  # rows on disk (flushed)
        self.files: list[Path] = []
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ppcdm-recorder", daemon=True)
        self._sink = None
        self._writer = None
        self._opened_s = 0.0

    def start(self) -> Recorder:
        self._thread.start()
        return self

    def put(self, row: tuple[float, ...]) -> None:
        """Hand one row to the writer; never blocks (a full queue drops and counts)."""
        try:
            self._queue.put_nowait(row)
            self.accepted += 1
        except queue.Full:
            self.dropped += 1

    def alive(self) -> bool:
        return self._thread.is_alive()

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued, close the file, stop the thread."""
        self._stop.set()
        self._thread.join(timeout_s)

    # --- writer thread ----------------------------------------------------------------------
    def _open(self) -> None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.directory / f"{self.prefix}-{stamp}-{len(self.files)}.arrows"
        self._sink = pa.OSFile(str(path), "wb")
        self._writer = pa.ipc.new_stream(self._sink, self.schema)
        self._opened_s = time.monotonic()
        self.files.append(path)

    def _close_file(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._sink.close()
            self._writer = self._sink = None

    def _write(self, rows: list[tuple[float, ...]]) -> None:
        if self._writer is None:
            self._open()
        cols = list(zip(*rows, strict=True))
        batch = pa.record_batch([pa.array(c, pa.float64()) for c in cols], schema=self.schema)
        self._writer.write_batch(batch)
        self._sink.flush()
        self.written += len(rows)
        too_big = self._sink.tell() >= self.rotate_bytes
        too_old = time.monotonic() - self._opened_s >= self.rotate_s
        if too_big or too_old:
            self._close_file()

    def _run(self) -> None:
        """Drain the queue into batches; write a batch every FLUSH_EVERY_S (or at stop).

        The interval is measured from the end of the previous write, and each turn takes every
        row waiting, so a slow disk gives bigger batches, not a backlog of one-row writes.
        """
        rows: list[tuple[float, ...]] = []
        last = time.monotonic()
        q = self._queue
        try:
            while not (self._stop.is_set() and q.empty()):
                with contextlib.suppress(queue.Empty):
                    rows.append(q.get(timeout=0.05))
                    while True:
                        rows.append(q.get_nowait())
                if rows and (time.monotonic() - last >= FLUSH_EVERY_S or self._stop.is_set()):
                    self._write(rows)
                    rows = []
                    last = time.monotonic()
            if rows:
                self._write(rows)
        except BaseException as exc:  # recorded, reported by the daemon's status
            self.error = exc
        finally:
            self._close_file()


def read_recording(path: str | Path) -> pa.Table:
    """Every complete batch of a recording, even one cut short by a crash."""
    batches = []
    with pa.OSFile(str(path), "rb") as f:
        try:
            reader = pa.ipc.open_stream(f)
        except pa.ArrowInvalid:
            return pa.table({})
        schema = reader.schema
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError):
                break  # a torn last batch: everything before it is intact
    return pa.Table.from_batches(batches, schema=schema)


def to_parquet(path: str | Path, out: str | Path) -> None:
    """Convert a recording to Parquet (for tools that read Parquet but not Arrow IPC)."""
    import pyarrow.parquet as pq

    pq.write_table(read_recording(path), str(out))


def can_log_writer(base: str | Path, max_bytes: int, max_age_s: float):
    """python-can's size-rotating candump/ASC/BLF logger, rotating by age as well."""
    import can

    class _SizeAndAgeRotatingLogger(can.SizedRotatingLogger):
        def __init__(self) -> None:
            self._opened_s = time.monotonic()
            super().__init__(str(base), max_bytes=max_bytes)

        def should_rollover(self, msg: can.Message) -> bool:
            if time.monotonic() - self._opened_s >= max_age_s:
                return True
            return super().should_rollover(msg)

        def do_rollover(self) -> None:
            super().do_rollover()
            self._opened_s = time.monotonic()

    return _SizeAndAgeRotatingLogger()
