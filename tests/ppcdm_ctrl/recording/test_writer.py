"""Recording off the hot path: ``Recorder`` unit tests (never blocks, drops counted, rotation by
size and by age, a torn last batch) and the daemon's recordings from real ``ppcdm run``
subprocesses on the demo config: the Arrow IPC stream with one row per tick, the raw CAN
traffic in candump format through python-can, and both readable after a ``kill -9``."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import can
import numpy as np
import pyarrow as pa
import pytest
from daemon_harness import DaemonProcess, demo_config, write_config
from loop_timing import LoopFigures

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.recording import writer as telemetry
from ppcdm_ctrl.recording.writer import (
    Recorder,
    read_recording,
    read_schema,
    schema_metadata,
    to_parquet,
)
from ppcdm_ctrl.runtime.daemon import RECORD_COLUMNS

RATE_HZ = 200.0
STOP_RAMP_S = 1.0
COLS = ["t_s", "a", "b"]
SYNC_COB_ID = 0x080


# --- Recorder unit tests ---------------------------------------------------------------------
def _rows(n: int, start: int = 0) -> list[tuple[float, ...]]:
    return [(float(i), 2.0 * i, -1.0 * i) for i in range(start, start + n)]


def _read_all(files: list[Path]) -> pa.Table:
    return pa.concat_tables([read_recording(f) for f in files])


def test_every_row_is_written_and_read_back(tmp_path):
    rec = Recorder(tmp_path, COLS).start()
    for row in _rows(1000):
        rec.put(row)
    rec.close()
    assert not rec.alive()
    assert (rec.written, rec.dropped, rec.error) == (1000, 0, None)
    assert len(rec.files) == 1 and rec.files[0].suffix == ".arrows"
    table = read_recording(rec.files[0])
    assert table.column_names == COLS
    assert table.schema.field("a").type == pa.float64()
    np.testing.assert_array_equal(table.column("t_s").to_numpy(), np.arange(1000.0))
    np.testing.assert_array_equal(table.column("a").to_numpy(), 2.0 * np.arange(1000.0))
    # a standard format: opened by pyarrow's own stream reader, and convertible to Parquet
    with pa.ipc.open_stream(rec.files[0]) as r:
        assert r.read_all().num_rows == 1000
    to_parquet(rec.files[0], tmp_path / "out.parquet")
    import pyarrow.parquet as pq

    assert pq.read_table(tmp_path / "out.parquet").num_rows == 1000


def test_put_never_blocks_and_counts_drops_on_a_full_queue(tmp_path):
    rec = Recorder(tmp_path, COLS, queue_size=8)  # no writer thread: nothing drains it
    worst = 0.0
    for row in _rows(1000):
        t = time.perf_counter()
        rec.put(row)
        worst = max(worst, time.perf_counter() - t)
    assert rec.dropped == 992
    # nothing drains the queue: a put that blocked would never return; the bound only allows a
    # busy machine's scheduling (put's own speed is benchmarks/bench_record_row.py's business)
    assert worst < 0.5, f"put took {worst * 1e3:.2f} ms"


def test_put_never_blocks_on_a_slow_writer(tmp_path, monkeypatch):
    """The writer takes 50 ms per batch (a slow disk): the queue fills, put() stays fast,
    and every row is either written or counted as dropped."""
    monkeypatch.setattr(telemetry, "FLUSH_EVERY_S", 0.01)
    real_write = Recorder._write

    def slow_write(self, rows):
        time.sleep(0.05)
        real_write(self, rows)

    monkeypatch.setattr(Recorder, "_write", slow_write)
    rec = Recorder(tmp_path, COLS, queue_size=16).start()
    worst = 0.0
    durations: list[float] = []
    n = 0
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:  # 1 kHz for 1 s, as a fast loop would
        t = time.perf_counter()
        rec.put((float(n), 0.0, 0.0))
        durations.append(time.perf_counter() - t)
        worst = max(worst, durations[-1])
        n += 1
        time.sleep(0.001)
    rec.close(timeout_s=10.0)
    # a put that waited for the writer would take a write's 50 ms, and most would once the queue
    # is full; a busy machine may preempt a few puts for as long
    slow = sum(d >= 0.045 for d in durations)
    assert slow <= max(5, n // 100), f"{slow} of {n} puts took >= 45 ms (worst {worst * 1e3:.1f})"
    # 50 rows arrive per 50 ms write and the queue holds 16: drops are certain, and counted
    assert rec.dropped > 0, (rec.dropped, n)
    assert rec.written + rec.dropped == n
    table = _read_all(rec.files)
    assert table.num_rows == rec.written
    t = table.column("t_s").to_numpy()
    assert np.all(np.diff(t) > 0)  # the kept rows in order


def test_a_slow_writer_still_writes_whole_batches(tmp_path, monkeypatch):
    monkeypatch.setattr(telemetry, "FLUSH_EVERY_S", 0.05)
    real_write = Recorder._write

    def slow_write(self, rows):
        time.sleep(0.06)  # a little slower than the flush interval
        real_write(self, rows)

    monkeypatch.setattr(Recorder, "_write", slow_write)
    rec = Recorder(tmp_path, COLS, queue_size=4096).start()
    n = 0
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        rec.put((float(n), 0.0, 0.0))
        n += 1
        time.sleep(0.001)
    time.sleep(0.2)
    written = rec.written
    monkeypatch.setattr(Recorder, "_write", real_write)  # let the thread drain and stop
    rec.close()
    # a writer that takes what is queued into each batch keeps up: ~10 writes of ~60 rows
    assert written >= 0.7 * n, (written, n)


def test_rotation_by_size_gives_several_files_each_readable(tmp_path, monkeypatch):
    monkeypatch.setattr(telemetry, "FLUSH_EVERY_S", 0.01)
    rec = Recorder(tmp_path, COLS, rotate_bytes=8 * 1024).start()
    for k in range(20):
        for row in _rows(100, 100 * k):
            rec.put(row)
        time.sleep(0.03)  # a batch (or a few) per 100 rows
    rec.close()
    assert rec.written == 2000 and rec.dropped == 0
    assert len(rec.files) >= 3, rec.files
    assert len({f.name for f in rec.files}) == len(rec.files)
    assert sorted(tmp_path.glob("ticks-*.arrows")) == sorted(rec.files)
    for f in rec.files:
        table = read_recording(f)
        assert table.num_rows > 0
        # each file is a complete stream: pyarrow's plain reader reads it to its end marker
        with pa.ipc.open_stream(f) as r:
            assert r.read_all().num_rows == table.num_rows
        # a file is closed once it reaches the size (one batch may cross it)
        assert f.stat().st_size < 8 * 1024 + 100 * 3 * 8 * 4
    t = _read_all(rec.files).column("t_s").to_numpy()
    np.testing.assert_array_equal(t, np.arange(2000.0))


def test_rotation_by_age(tmp_path, monkeypatch):
    monkeypatch.setattr(telemetry, "FLUSH_EVERY_S", 0.01)
    rec = Recorder(tmp_path, COLS, rotate_s=0.15).start()
    n = 0
    t_end = time.monotonic() + 0.8
    while time.monotonic() < t_end:
        rec.put((float(n), 0.0, 0.0))
        n += 1
        time.sleep(0.002)
    rec.close()
    assert len(rec.files) >= 4, rec.files
    t = _read_all(rec.files).column("t_s").to_numpy()
    np.testing.assert_array_equal(t, np.arange(float(n)))


def test_a_torn_last_batch_leaves_the_earlier_ones_readable(tmp_path, monkeypatch):
    """What a kill -9 during a write leaves: a stream without its end marker and a partial last
    batch. Every batch before it is read back."""
    monkeypatch.setattr(telemetry, "FLUSH_EVERY_S", 0.01)
    rec = Recorder(tmp_path, COLS).start()
    sizes = []
    for k in range(3):
        for row in _rows(50, 50 * k):
            rec.put(row)
        deadline = time.monotonic() + 2.0
        while rec.written < 50 * (k + 1) and time.monotonic() < deadline:
            time.sleep(0.005)
        sizes.append(rec.files[0].stat().st_size)
    rec.close()
    data = rec.files[0].read_bytes()
    # cut the file inside the third batch (and so also lose the end-of-stream marker)
    torn = tmp_path / "torn.arrows"
    torn.write_bytes(data[: sizes[1] + (sizes[2] - sizes[1]) // 2])
    assert read_recording(torn).num_rows == 100
    # no end marker but whole batches: all of them
    whole = tmp_path / "whole.arrows"
    whole.write_bytes(data[: sizes[2]])
    assert read_recording(whole).num_rows == 150
    # killed before the first flush: an empty (or schema-less) file is an empty table
    empty = tmp_path / "empty.arrows"
    empty.write_bytes(b"")
    assert read_recording(empty).num_rows == 0
    half_schema = tmp_path / "half.arrows"
    half_schema.write_bytes(data[:20])
    assert read_recording(half_schema).num_rows == 0


def _meta(path: Path) -> dict[str, str]:
    return schema_metadata(read_schema(path))


def test_metadata_and_a_text_column_round_trip_in_every_file(tmp_path, monkeypatch):
    monkeypatch.setattr(telemetry, "FLUSH_EVERY_S", 0.01)
    cols = ["t_s", "a", "why"]
    rec = Recorder(
        tmp_path,
        cols,
        rotate_bytes=4 * 1024,
        metadata={"k": "v", "x": "1"},
        string_columns=["why"],
    ).start()
    for k in range(10):
        for i in range(50 * k, 50 * k + 50):
            rec.put((float(i), -float(i), "" if i % 3 else f"fault {i}"))
        time.sleep(0.03)
    rec.close()
    assert rec.error is None and rec.written == 500
    assert len(rec.files) >= 3, rec.files
    n = 0
    for seq, f in enumerate(rec.files):
        table = read_recording(f)
        assert table.schema.field("why").type == pa.string()
        assert table.schema.field("a").type == pa.float64()
        meta = _meta(f)
        assert meta == {
            "k": "v",
            "x": "1",
            "ppcdm.file_seq": str(seq),
            "ppcdm.first_row": str(n),
            "ppcdm.file_reason": "start" if seq == 0 else "size",
        }
        assert table.column("t_s")[0].as_py() == n
        n += table.num_rows
    table = _read_all(rec.files)
    assert table.column("why").to_pylist() == ["" if i % 3 else f"fault {i}" for i in range(500)]
    with pytest.raises(ValueError, match="string_columns"):
        Recorder(tmp_path, cols, string_columns=["nope"])


def test_a_marked_row_starts_a_new_file_with_the_new_metadata(tmp_path):
    """The marker goes through the queue with its row: however the rows are batched, the file
    changes at exactly that row, and the new metadata holds for the files after it too."""
    rec = Recorder(tmp_path, COLS, metadata={"config": "old", "run": "r1"}).start()
    for row in _rows(37):
        rec.put(row)
    rec.put_new_file((37.0, 74.0, -37.0), {"config": "new"}, "tuning")
    for row in _rows(63, 38):
        rec.put(row)
    rec.close()
    assert rec.error is None and (rec.written, rec.dropped) == (101, 0)
    assert len(rec.files) == 2
    a, b = (read_recording(f) for f in rec.files)
    assert a.column("t_s").to_pylist() == [float(i) for i in range(37)]
    assert b.column("t_s").to_pylist() == [float(i) for i in range(37, 101)]
    assert _meta(rec.files[0])["config"] == "old"
    mb = _meta(rec.files[1])
    assert (mb["config"], mb["run"], mb["ppcdm.file_reason"]) == ("new", "r1", "tuning")
    assert (mb["ppcdm.file_seq"], mb["ppcdm.first_row"]) == ("1", "37")


def test_a_dropped_marker_makes_the_next_row_start_the_new_file(tmp_path, monkeypatch):
    monkeypatch.setattr(telemetry, "FLUSH_EVERY_S", 0.01)
    rec = Recorder(tmp_path, COLS, queue_size=2, metadata={"config": "old"})
    rec.put((0.0, 0.0, 0.0))
    rec.put((1.0, 0.0, 0.0))
    rec.put_new_file((2.0, 0.0, 0.0), {"config": "new"}, "tuning")  # the queue is full
    assert rec.dropped == 1
    rec.start()
    deadline = time.monotonic() + 5.0
    while rec.written < 2 and time.monotonic() < deadline:
        time.sleep(0.005)
    rec.put((3.0, 0.0, 0.0))
    rec.put((4.0, 0.0, 0.0))
    rec.close()
    assert [read_recording(f).column("t_s").to_pylist() for f in rec.files] == [
        [0.0, 1.0],
        [3.0, 4.0],
    ]
    assert _meta(rec.files[1])["config"] == "new"
    assert _meta(rec.files[1])["ppcdm.file_reason"] == "tuning"


def test_read_schema_of_a_file_without_one(tmp_path):
    empty = tmp_path / "empty.arrows"
    empty.write_bytes(b"")
    assert read_schema(empty) is None and schema_metadata(None) == {}


# --- the daemon's recordings -------------------------------------------------------------------
def run_config(tmp_path: Path, **daemon) -> Path:
    """The demo config (``demo_config``) as rig.yaml in *tmp_path*, checked to run at RATE_HZ
    and stop in STOP_RAMP_S."""
    cfg = demo_config(tmp_path, **daemon)
    assert cfg["controller"]["rate_hz"] == RATE_HZ
    assert cfg["controller"]["stop_ramp_s"] == STOP_RAMP_S
    return write_config(tmp_path / "rig.yaml", cfg)


def run_to_end(tmp_path: Path, **daemon) -> SimpleNamespace:
    d = DaemonProcess(run_config(tmp_path, **daemon))
    try:
        rc = d.wait(90.0)
    finally:
        d.close()
    rec = tmp_path / "rec"
    m = re.search(r"recorded (\d+) ticks \((\d+) dropped\)", d.log())
    return SimpleNamespace(
        rc=rc,
        log=d.log(),
        written=int(m.group(1)) if m else None,
        dropped=int(m.group(2)) if m else None,
        arrows=sorted(rec.glob("ticks-*.arrows"), key=lambda p: int(p.stem.rsplit("-", 1)[1])),
        can_logs=sorted(rec.glob("can-*.log*")),
    )


def read_can_log(path: Path) -> tuple[list[can.Message], int]:
    """Messages python-can's LogReader yields, and the number of complete lines."""
    msgs = []
    with can.LogReader(str(path)) as reader:
        msgs.extend(reader)
    return msgs, path.read_bytes().count(b"\n")


DURATION_S = 3.0


@pytest.fixture(scope="module")
def time_rotated(tmp_path_factory):
    """A 3 s demo run (+ the 1 s stop ramp) with recordings rotating every second."""
    run = run_to_end(tmp_path_factory.mktemp("rec-time"), duration_s=DURATION_S, rotate_s=1.0)
    assert run.rc == 0, run.log
    return run


def test_one_row_per_tick_across_time_rotated_files(time_rotated):
    run = time_rotated
    assert run.written is not None and run.dropped == 0, run.log
    assert len(run.arrows) >= 3, run.arrows  # ~4 s of recording, a new file every second
    tables = [read_recording(f) for f in run.arrows]
    assert all(t.num_rows > 0 for t in tables)
    metas = [schema_metadata(t.schema) for t in tables]
    assert len({m["ppcdm.run_id"] for m in metas}) == 1
    assert [m["ppcdm.file_seq"] for m in metas] == [str(k) for k in range(len(tables))]
    assert [m["ppcdm.file_reason"] for m in metas] == ["start"] + ["age"] * (len(tables) - 1)
    assert len({m["ppcdm.rig"] for m in metas}) == 1
    table = pa.concat_tables([t.replace_schema_metadata(None) for t in tables])
    assert table.column_names == RECORD_COLUMNS
    assert table.num_rows == run.written
    np.testing.assert_array_equal(table.column("tick").to_numpy(), np.arange(table.num_rows))
    expected = (DURATION_S + STOP_RAMP_S) * RATE_HZ
    # one row per tick the loop ran: with the cycles it skipped (a busy machine), its grid
    loop = LoopFigures.from_log(run.log, RATE_HZ)
    assert table.num_rows == loop.ticks, (table.num_rows, loop.describe())
    assert abs(loop.ticks + loop.skipped_cycles - expected) <= 0.02 * expected, loop.describe()
    t = table.column("t_s").to_numpy()
    dt = np.diff(t)
    assert np.all(dt > 0)
    assert np.median(dt) == pytest.approx(1.0 / RATE_HZ, rel=0.05)
    state = table.column("state").to_numpy().astype(int)
    assert state[0] == State.PRETENSION and state[-1] == State.IDLE
    seen = list(dict.fromkeys(state.tolist()))  # order of first appearance
    assert seen == [State.PRETENSION, State.ACTIVE, State.STOPPING, State.IDLE], seen
    active = state == State.ACTIVE
    tensions = np.column_stack([table.column(f"T{i}_meas_n").to_numpy() for i in (1, 2, 3)])
    assert np.all(np.isfinite(tensions[active]))
    # the timing columns carry the previous tick's figures (the current one is not finished
    # when its row is handed over): nan in the first row, then real values
    latency = table.column("latency_s").to_numpy()
    compute = table.column("compute_s").to_numpy()
    assert np.isnan(latency[0]) and np.isnan(compute[0])
    assert np.all(latency[1:] >= 0) and np.all(compute[1:] > 0)


def test_the_raw_can_traffic_is_a_candump_log_readable_by_python_can(time_rotated):
    run = time_rotated
    assert run.can_logs and all(f.suffix == ".log" for f in run.can_logs), run.can_logs
    msgs = []
    for f in run.can_logs:
        got, lines = read_can_log(f)
        assert len(got) == lines > 0
        msgs.extend(got)
    msgs.sort(key=lambda m: m.timestamp)
    assert len(msgs) > 1000
    ts = np.array([m.timestamp for m in msgs])
    assert np.all(np.diff(ts) >= 0)
    assert ts[-1] - ts[0] >= DURATION_S
    # the drives' TPDOs (0x181..0x183) answer each SYNC, one per tick the loop ran (a busy
    # machine's skipped cycles send none)
    drive1 = sum(m.arbitration_id == 0x181 for m in msgs)
    loop = LoopFigures.from_log(run.log, RATE_HZ)
    assert abs(drive1 - loop.ticks) < 0.05 * RATE_HZ * DURATION_S, (drive1, loop.describe())


def test_the_can_log_has_both_directions(time_rotated):
    msgs = [m for f in time_rotated.can_logs for m in read_can_log(f)[0]]
    ids = {m.arbitration_id for m in msgs}
    assert SYNC_COB_ID in ids
    assert any(not m.is_rx for m in msgs)


def test_the_can_log_rotates_by_time_too(time_rotated):
    assert len(time_rotated.can_logs) >= 3, time_rotated.can_logs


def test_both_recordings_rotate_by_size(tmp_path):
    run = run_to_end(tmp_path, duration_s=2.0, rotate_mb=0.05)  # 52 kB
    assert run.rc == 0, run.log
    limit = 0.05 * 2**20
    assert len(run.arrows) >= 2, run.arrows
    total = 0
    for f in run.arrows:
        table = read_recording(f)
        assert table.num_rows > 0
        total += table.num_rows
        assert f.stat().st_size < limit + 200 * len(RECORD_COLUMNS) * 8 + 4096
    assert total == run.written
    assert len(run.can_logs) >= 3, run.can_logs
    n = 0
    for f in run.can_logs:
        msgs, lines = read_can_log(f)
        assert len(msgs) == lines > 0
        assert f.stat().st_size < limit + 200
        n += len(msgs)
    assert n > 0.5 * (2.0 + STOP_RAMP_S) * RATE_HZ * 7  # seven TPDOs per tick at least


def test_kill_9_leaves_every_file_readable_up_to_its_last_flush(tmp_path):
    d = DaemonProcess(run_config(tmp_path, duration_s=120.0))
    try:
        # the recorder runs and the loop starts right after (the demo's plant process is up)
        t_rec = d.expect_log("drives enabled", timeout_s=180.0)
        time.sleep(3.0)
        os.kill(d.proc.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        assert d.wait(10.0) == -signal.SIGKILL
    finally:
        d.close()
    rec = tmp_path / "rec"
    arrows = sorted(rec.glob("ticks-*.arrows"))
    assert len(arrows) == 1
    table = read_recording(arrows[0])
    # the writer flushes every 0.5 s: everything up to then is there
    assert table.num_rows >= (t_kill - t_rec - 1.0 - telemetry.FLUSH_EVERY_S) * RATE_HZ * 0.8
    assert table.num_rows <= (t_kill - t_rec) * RATE_HZ + 10
    assert table.column_names == RECORD_COLUMNS
    t = table.column("t_s").to_numpy()
    assert np.all(np.diff(t) > 0)
    assert np.all(np.isfinite(table.column("T1_meas_n").to_numpy()[-10:]))
    # the candump log: every complete line reads back (a torn line after the last flush, if
    # any, is cut off first: python-can's reader would raise on it)
    (can_log,) = rec.glob("can-*.log")
    data = can_log.read_bytes()
    whole = tmp_path / "can-whole.log"
    whole.write_bytes(data[: data.rfind(b"\n") + 1])
    assert len(data) - whole.stat().st_size < 100
    msgs, lines = read_can_log(whole)
    assert len(msgs) == lines > 1000
    # ... up to (about) the moment of the kill
    assert msgs[-1].timestamp > time.time() - (time.monotonic() - t_kill) - 0.5
    # and the stale status socket is left behind: a client is told nobody answers
    sock = tmp_path / "status.sock"
    assert sock.is_socket()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ppcdm_ctrl.cli",
            "status",
            "--socket",
            str(tmp_path / "status.sock"),
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 1 and "no ppcdm daemon answers" in r.stderr, r


def test_a_recording_is_never_opened_over_an_existing_file(tmp_path):
    """Two runs starting in the same second (a quick restart, a second daemon on the same
    directory) each keep their own file: the second name gets a suffix, nothing is truncated."""
    a = Recorder(tmp_path, COLS).start()
    b = Recorder(tmp_path, COLS).start()
    for row in _rows(10):
        a.put(row)
        b.put(row)
    a.close()
    b.close()
    assert len(set(a.files + b.files)) == 2, (a.files, b.files)
    for f in a.files + b.files:
        assert read_recording(f).num_rows == 10
