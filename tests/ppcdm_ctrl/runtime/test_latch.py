"""The state directory: the latch survives, a damaged latch still latches, one daemon per rig."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from ppcdm_ctrl.runtime.latch import (
    LATCH_FILE,
    RUN_MARKER_FILE,
    LatchRecord,
    StateDir,
    StateDirError,
    utc_now,
)


def test_a_written_latch_is_read_back_and_cleared(tmp_path):
    sd = StateDir(tmp_path / "state")
    sd.acquire()
    assert sd.latch() is None
    rec = LatchRecord("load cells stale (180 ms old)", "SAFE", utc_now(), "run1", 42)
    sd.write_latch(rec)
    assert StateDir(tmp_path / "state").latch() == rec  # as a new daemon would read it
    assert not list((tmp_path / "state").glob(".*.tmp"))  # the temporary file was renamed
    sd.clear_latch()
    assert sd.latch() is None
    sd.release()


@pytest.mark.parametrize("content", [b"", b"{not json", b"[1, 2]", b"\xff\xfe"])
def test_a_damaged_latch_file_is_still_a_latch(tmp_path, content):
    """A latch that cannot be read must never un-latch the rig."""
    (tmp_path / LATCH_FILE).write_bytes(content)
    latch = StateDir(tmp_path).latch()
    assert latch is not None and "unreadable" in latch.cause


def test_the_run_marker_tells_an_unclean_exit(tmp_path):
    sd = StateDir(tmp_path)
    sd.acquire()
    assert sd.previous_unclean_exit() is None
    sd.mark_running("abc")
    doc = StateDir(tmp_path).previous_unclean_exit()
    assert doc is not None and doc["run_id"] == "abc"
    sd.mark_clean_exit()
    assert not (tmp_path / RUN_MARKER_FILE).exists()
    sd.release()


def test_a_second_holder_of_the_lock_is_refused_with_the_first_ones_pid(tmp_path):
    """The lock is held by another process (flock is per open file, so a child holds it)."""
    code = textwrap.dedent(
        f"""
        import sys, time
        from ppcdm_ctrl.runtime.latch import StateDir
        sd = StateDir({str(tmp_path)!r}); sd.acquire()
        print("locked", flush=True); sys.stdin.read()
        """
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == "locked"
        with pytest.raises(StateDirError, match=f"pid {child.pid}"):
            StateDir(tmp_path).acquire()
        assert StateDir.holder_pid(tmp_path) == child.pid
    finally:
        child.communicate("", timeout=10)
    assert StateDir.holder_pid(tmp_path) is None
    sd = StateDir(tmp_path)
    sd.acquire()  # free again once the holder is gone
    sd.release()


def test_an_unusable_state_directory_is_refused_by_name(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(StateDirError, match="file"):
        StateDir(tmp_path / "file" / "state").acquire()


def test_the_latch_is_json_an_operator_can_read(tmp_path):
    StateDir(tmp_path).write_latch(LatchRecord("drive 2 emergency 0x2310", "SAFE", "t", "r", 7))
    doc = json.loads((tmp_path / LATCH_FILE).read_text())
    assert doc["cause"] == "drive 2 emergency 0x2310" and doc["state"] == "SAFE"
