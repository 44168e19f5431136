"""Recording every tick off the hot path: a bounded queue and a writer thread.

The tick hands a tuple of floats to :meth:`Recorder.put`, which never blocks: when the queue is
full the row is dropped and counted. The writer thread batches rows and appends them to an
Apache Arrow IPC *stream* file (``.arrows``), flushing after every batch. Why Arrow IPC:

* standard and efficient: columnar binary, typed, opened by pandas, polars, DuckDB, R and
  MATLAB (via Parquet conversion, ``ppcdm_ctrl.recording.writer.to_parquet``) without a custom
  parser;
* append-only stream with one self-contained batch per flush, so a ``kill -9`` or a power cut
  leaves every batch written before the last flush readable (:func:`read_recording` stops at a
  torn last batch), unlike Parquet or HDF5, whose files need a footer or consistent metadata.

Files rotate by size or age (``ticks-YYYYmmdd-HHMMSS-N.arrows``), or at a row the caller
marks (:meth:`Recorder.put_new_file`, e.g. the first tick under a reloaded config): that row is
the first of a new file whose schema metadata the marker updates. Every file's schema carries
the caller's metadata plus ``ppcdm.file_seq`` (0, 1, ... in the run), ``ppcdm.first_row``
(rows written before this file) and ``ppcdm.file_reason`` (``start``, ``size``, ``age`` or the
marker's reason), so a reader can put a run's files in order and see what is missing.
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import pyarrow as pa

from ppcdm_ctrl.recording.format import META_FILE_REASON, META_FILE_SEQ, META_FIRST_ROW

FLUSH_EVERY_S = 0.5


class _NewFile:
    """A queue item: *row* starts a new file, whose metadata *metadata* updates."""

    __slots__ = ("metadata", "reason", "row")

    def __init__(self, row: tuple, metadata: Mapping[str, str] | None, reason: str) -> None:
        self.row = row
        self.metadata = metadata
        self.reason = reason


class Recorder:
    """Writes rows of *columns* to rotating Arrow IPC stream files in *directory*.

    Every column is float64 except those named in *string_columns* (UTF-8 strings). *metadata*
    (str -> str) goes into the schema of every file, with the file's sequence keys.
    """

    def __init__(
        self,
        directory: str | Path,
        columns: Sequence[str],
        queue_size: int = 4096,
        rotate_bytes: int = 64 * 1024 * 1024,
        rotate_s: float = 3600.0,
        prefix: str = "ticks",
        metadata: Mapping[str, str] | None = None,
        string_columns: Sequence[str] = (),
    ) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        unknown = set(string_columns) - set(self.columns)
        if unknown:
            raise ValueError(f"string_columns not in columns: {sorted(unknown)}")
        self._types = [pa.string() if c in string_columns else pa.float64() for c in self.columns]
        self.schema = pa.schema(list(zip(self.columns, self._types, strict=True)))
        self.metadata: dict[str, str] = dict(metadata or {})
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
        self._sink: pa.OSFile | None = None
        self._writer: pa.ipc.RecordBatchStreamWriter | None = None
        self._opened_s = 0.0
        self._next_reason = "start"
        self._carry: _NewFile | None = None  # a marker whose row was dropped

    def start(self) -> Recorder:
        self._thread.start()
        return self

    def put(self, row: tuple) -> None:
        """Hand one row to the writer; never blocks (a full queue drops and counts)."""
        if self._carry is not None:
            carry, self._carry = self._carry, None
            self.put_new_file(row, carry.metadata, carry.reason)
            return
        try:
            self._queue.put_nowait(row)
            self.accepted += 1
        except queue.Full:
            self.dropped += 1

    def put_new_file(
        self, row: tuple, metadata: Mapping[str, str] | None = None, reason: str = "marker"
    ) -> None:
        """Hand a row that must be the first of a new file, with *metadata* updating the
        metadata of that file and the ones after it. Never blocks: when the queue is full the
        row is dropped and counted, and the next row that gets in starts the new file."""
        try:
            self._queue.put_nowait(_NewFile(row, metadata, reason))
            self.accepted += 1
        except queue.Full:
            self.dropped += 1
            self._carry = _NewFile((), metadata, reason)  # only its metadata and reason

    def alive(self) -> bool:
        return self._thread.is_alive()

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued, close the file, stop the thread."""
        self._stop.set()
        self._thread.join(timeout_s)

    # --- writer thread ----------------------------------------------------------------------
    def _open(self) -> None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        seq = len(self.files)
        path = _reserve(self.directory, f"{self.prefix}-{stamp}-{seq}")
        meta = dict(self.metadata)
        meta[META_FILE_SEQ] = str(seq)
        meta[META_FIRST_ROW] = str(self.written)
        meta[META_FILE_REASON] = self._next_reason
        self._sink = pa.OSFile(str(path), "wb")
        self._writer = pa.ipc.new_stream(self._sink, self.schema.with_metadata(meta))
        self._opened_s = time.monotonic()
        self.files.append(path)

    def _close_file(self) -> None:
        if self._writer is not None:
            assert self._sink is not None  # _open sets both
            self._writer.close()
            self._sink.close()
            self._writer = self._sink = None

    def _write(self, rows: list[tuple]) -> None:
        if self._writer is None:
            self._open()
        assert self._writer is not None and self._sink is not None  # _open sets both
        cols = list(zip(*rows, strict=True))
        arrays = [pa.array(c, t) for c, t in zip(cols, self._types, strict=True)]
        self._writer.write_batch(pa.record_batch(arrays, schema=self.schema))
        self._sink.flush()
        self.written += len(rows)
        too_big = self._sink.tell() >= self.rotate_bytes
        too_old = time.monotonic() - self._opened_s >= self.rotate_s
        if too_big or too_old:
            self._close_file()
            self._next_reason = "size" if too_big else "age"

    def _take(self, item, rows: list[tuple]) -> None:
        """Add a queue item to the rows to write; a marker first closes the file."""
        if type(item) is not _NewFile:
            rows.append(item)
            return
        if rows:
            self._write(rows)
            rows.clear()
        self._close_file()
        self._next_reason = item.reason
        if item.metadata:
            self.metadata.update(item.metadata)
        rows.append(item.row)

    def _run(self) -> None:
        """Drain the queue into batches; write a batch every FLUSH_EVERY_S (or at stop).

        The interval is measured from the end of the previous write, and each turn takes every
        row waiting, so a slow disk gives bigger batches, not a backlog of one-row writes.
        """
        rows: list[tuple] = []
        last = time.monotonic()
        q = self._queue
        try:
            while not (self._stop.is_set() and q.empty()):
                with contextlib.suppress(queue.Empty):
                    self._take(q.get(timeout=0.05), rows)
                    while True:
                        self._take(q.get_nowait(), rows)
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
    return read_recording_checked(path)[0]


def read_recording_checked(path: str | Path) -> tuple[pa.Table, bool]:
    """Every complete batch, and whether the file ends in a torn batch (a crash mid-write:
    the ticks of that batch are lost, and whoever shows the recording must say so)."""
    batches = []
    torn = False
    with pa.OSFile(str(path), "rb") as f:
        try:
            reader = pa.ipc.open_stream(f)
        except pa.ArrowInvalid:
            return pa.table({}), False
        schema = reader.schema
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError):
                torn = True  # everything before the torn batch is intact
                break
    return pa.Table.from_batches(batches, schema=schema), torn


def read_schema(path: str | Path) -> pa.Schema | None:
    """The schema (with its metadata) a recording starts with; None when it has none (a file
    cut off before its first write)."""
    with pa.OSFile(str(path), "rb") as f:
        try:
            return pa.ipc.open_stream(f).schema
        except (pa.ArrowInvalid, OSError):
            return None


def schema_metadata(schema: pa.Schema | None) -> dict[str, str]:
    """A schema's metadata as text (Arrow keeps bytes)."""
    if schema is None or not schema.metadata:
        return {}
    return {k.decode(): v.decode() for k, v in schema.metadata.items()}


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


def _reserve(directory: Path, stem: str) -> Path:
    """A new file ``stem.arrows`` in *directory*, created exclusively, never over an existing
    one (another run's file of the same second: a restart, a second daemon elsewhere): then
    ``stem-1.arrows``, ``stem-2.arrows``, ... The files' order is in their metadata
    (``ppcdm.file_seq``), not in their names."""
    for k in range(1000):
        path = directory / (f"{stem}.arrows" if k == 0 else f"{stem}-{k}.arrows")
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"{directory}: no free name for {stem}.arrows")
