"""What must outlive the daemon's process: the fault latch, the run marker and the instance lock.

All three live in the state directory (``daemon.state_dir``; on the rig the unit's
``StateDirectory=``, ``/var/lib/ppcdm``):

* ``ppcdm-latch.json`` — written (atomically, fsynced) when the supervisor enters FAULT or SAFE,
  removed only by an operator's ``ppcdm reset``. A daemon that starts with it present comes up
  disarmed and refuses ``arm`` until the reset: a latched fault survives a restart, a crash
  and a reboot.
* ``ppcdm-running.json`` — written at start, removed at a clean exit. Found at start, it means
  the previous daemon died without its safe stop (``kill -9``, a watchdog abort, a power cut):
  the start latches that as its cause.
* ``ppcdm.lock`` — an exclusive ``flock`` held for the daemon's life: one daemon per rig. The
  second one is refused with the pid of the holder.

Nothing here runs in the tick: the latch is written by the transition reporter thread.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import errno
import fcntl
import json
import os
from dataclasses import dataclass
from pathlib import Path

LATCH_FILE = "ppcdm-latch.json"
RUN_MARKER_FILE = "ppcdm-running.json"
LOCK_FILE = "ppcdm.lock"
MAX_STATE_FILE_BYTES = 64 * 1024  # a latch is a few hundred bytes; anything bigger is not ours


class StateDirError(RuntimeError):
    """The state directory cannot be used (missing rights, another daemon holds the lock)."""


@dataclass(frozen=True)
class LatchRecord:
    """Why the rig is latched, and since when."""

    cause: str
    state: str  # the supervisor state latched (FAULT, SAFE) or UNCLEAN-EXIT
    utc: str
    run_id: str = ""
    pid: int = 0

    def describe(self) -> str:
        return f"{self.cause} ({self.state}, {self.utc}, pid {self.pid or '?'})"


def utc_now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def write_atomic(path: Path, text: str) -> None:
    """Write *text* to *path* so that a crash leaves the old or the new file, never a torn one:
    a temporary file in the same directory, fsynced, renamed over, and the directory fsynced."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o640)
    try:
        os.write(fd, text.encode())
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _read_json(path: Path) -> dict | None:
    """The JSON object in *path*, None if there is no file; a file that is not ours is a latch
    too (a damaged latch must not un-latch the rig)."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_STATE_FILE_BYTES + 1)
    except FileNotFoundError:
        return None
    try:
        doc = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError):
        doc = None
    if not isinstance(doc, dict):
        return {"cause": f"unreadable state file {path.name}", "state": "UNKNOWN"}
    return doc


class StateDir:
    """The daemon's state directory: latch, run marker and instance lock."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock_fd: int | None = None

    # --- the instance lock -----------------------------------------------------------------
    def acquire(self) -> None:
        """Take the instance lock (for the process's life) and check the directory is writable.

        :raises StateDirError: the directory cannot be made or written, or another daemon holds
            the lock (the message names its pid).
        """
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o640)
        except OSError as exc:
            raise StateDirError(f"state directory {self.path}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise StateDirError(
                    f"another ppcdm daemon (pid {holder}) holds {self.path / LOCK_FILE}: "
                    "one daemon per rig"
                ) from None
            raise StateDirError(f"cannot lock {self.path / LOCK_FILE}: {exc}") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_fd = fd

    def release(self) -> None:
        if self._lock_fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._lock_fd, 0)
            os.close(self._lock_fd)
            self._lock_fd = None

    @staticmethod
    def holder_pid(path: str | Path) -> int | None:
        """The pid holding the lock in state directory *path*, or None if it is free."""
        lock = Path(path) / LOCK_FILE
        try:
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            return None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except OSError:
                text = os.pread(fd, 64, 0).decode(errors="replace").strip()
                return int(text) if text.isdigit() else -1
            fcntl.flock(fd, fcntl.LOCK_UN)
            return None
        finally:
            os.close(fd)

    # --- the latch ---------------------------------------------------------------------------
    def latch(self) -> LatchRecord | None:
        """The latch in force, or None."""
        doc = _read_json(self.path / LATCH_FILE)
        if doc is None:
            return None
        return LatchRecord(
            cause=str(doc.get("cause", "latched"))[:500],
            state=str(doc.get("state", "UNKNOWN"))[:40],
            utc=str(doc.get("utc", "?"))[:40],
            run_id=str(doc.get("run_id", ""))[:64],
            pid=int(doc["pid"]) if isinstance(doc.get("pid"), int) else 0,
        )

    def write_latch(self, record: LatchRecord) -> None:
        write_atomic(self.path / LATCH_FILE, json.dumps(record.__dict__, indent=1) + "\n")

    def clear_latch(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            (self.path / LATCH_FILE).unlink()
        _fsync_dir(self.path)

    # --- the run marker ----------------------------------------------------------------------
    def previous_unclean_exit(self) -> dict | None:
        """The marker a previous daemon left when it died without its clean exit, or None."""
        return _read_json(self.path / RUN_MARKER_FILE)

    def mark_running(self, run_id: str) -> None:
        doc = {"pid": os.getpid(), "utc": utc_now(), "run_id": run_id}
        write_atomic(self.path / RUN_MARKER_FILE, json.dumps(doc) + "\n")

    def mark_clean_exit(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            (self.path / RUN_MARKER_FILE).unlink()
        _fsync_dir(self.path)
