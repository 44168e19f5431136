"""The rig daemon as a real process, for the tests that run it: ``python -m ppcdm_ctrl.cli.main run
--config FILE`` with its log collected line by line, a NOTIFY_SOCKET datagram listener, and a
copy of config/demo.yaml with its recordings and status socket in the test's directory.

test_daemon, test_sdnotify, test_telemetry, test_replay and test_status all start the daemon;
this is their one copy of how (pytest's "prepend" import mode puts this directory on sys.path,
so they ``from daemon_harness import ...``)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from loop_timing import LoopFigures
from shipped_config import DEMO_FILE as DEMO
from shipped_config import REPO

__all__ = ["DEMO", "REPO", "DaemonProcess", "Listener", "demo_config", "write_config"]
#: systemd's variables, removed from the daemon's environment: a test run under systemd (or
#: with them exported) must not notify the real manager or inherit its watchdog
SCRUBBED_ENV = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "JOURNAL_STREAM")
# The demo's 50 ms sensor-staleness limit trips on a loaded shared machine (measured: 3 of 4
# demo runs ended in SAFE at load average 2.5 on 2 CPUs); the tests that run the daemon are
# about its plumbing (signals, reloads, notify, recording, status, replay), not the
# supervisor, so the sensors get more slack.
STALE_AFTER_S = 0.5


# --- config ----------------------------------------------------------------------------------
def demo_config(tmp_path: Path, **daemon: Any) -> dict:
    """config/demo.yaml with its recordings and status socket in *tmp_path*, the ``daemon``
    section updated with *daemon* and ``stale_after_s`` = STALE_AFTER_S."""
    cfg = yaml.safe_load(DEMO.read_text())
    cfg["daemon"].update(
        record_dir=str(tmp_path / "rec"), status_socket=str(tmp_path / "status.sock")
    )
    cfg["daemon"].update(daemon)
    cfg["controller"]["limits"]["stale_after_s"] = STALE_AFTER_S
    return cfg


def write_config(path: Path, cfg: dict | str) -> Path:
    """Write *cfg* (a dict as YAML, or text as is) to *path* atomically, as an editor or a
    deployment tool would; returns *path*."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(cfg if isinstance(cfg, str) else yaml.safe_dump(cfg, sort_keys=False))
    os.replace(tmp, path)
    return path


def write_demo_config(tmp_path: Path, **daemon: Any) -> Path:
    """``demo_config(tmp_path, **daemon)`` written to *tmp_path*/rig.yaml; returns the path."""
    return write_config(tmp_path / "rig.yaml", demo_config(tmp_path, **daemon))


# --- NOTIFY_SOCKET ---------------------------------------------------------------------------
class Datagram(NamedTuple):
    """One datagram as received: arrival wall time (s), arrival monotonic time (s), and its
    ``KEY=value`` lines."""

    wall_s: float
    mono_s: float
    fields: list[str]


def find_datagram(messages: list[Datagram], field: str, start: int = 0) -> int | None:
    """Index of the first of *messages* at or after *start* with a line starting with
    *field*; None if there is none."""
    for i, m in enumerate(messages[start:], start):
        if any(f.startswith(field) for f in m.fields):
            return i
    return None


class Listener:
    """An AF_UNIX SOCK_DGRAM socket (a path, or an abstract name with a leading NUL) whose
    thread collects every datagram into ``messages`` as a Datagram."""

    def __init__(self, address: str | Path) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(address))
        self.sock.settimeout(0.05)
        self.messages: list[Datagram] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.messages.append(Datagram(time.time(), time.monotonic(), data.decode().split("\n")))

    def fields(self) -> list[list[str]]:
        """The ``KEY=value`` lines of each datagram received so far."""
        return [m.fields for m in list(self.messages)]

    def find(self, field: str, start: int = 0) -> int | None:
        """Index of the first datagram at or after *start* with a line starting with *field*."""
        return find_datagram(list(self.messages), field, start)

    def wait_for(
        self,
        field: str,
        start: int = 0,
        timeout_s: float = 30.0,
        proc: subprocess.Popen | None = None,
    ) -> int:
        """Wait for a datagram as ``find`` finds it and return its index; AssertionError on
        timeout or, given *proc*, as soon as that process has exited."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            i = self.find(field, start)
            if i is not None:
                return i
            if proc is not None and proc.poll() is not None:
                break
            time.sleep(0.01)
        raise AssertionError(
            f"no {field} datagram (from #{start}) within {timeout_s} s: {self.fields()}"
        )

    def close(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()


# --- the daemon process ----------------------------------------------------------------------
class DaemonProcess:
    """``python -m ppcdm_ctrl.cli run --config FILE`` (cwd: the config's directory, stderr into
    stdout) with its log collected line by line into ``lines``.

    The environment is ours without SCRUBBED_ENV, then *env* on top. Given *notify_socket*, a
    Listener is bound there (``listener``) before the start and the daemon gets it as
    NOTIFY_SOCKET; else ``listener`` is None. The daemon leads a process group of its own (a
    session), so that a test may signal it and its children as a terminal's Ctrl-C would,
    without signalling the test."""

    def __init__(
        self,
        config: Path,
        env: dict[str, str] | None = None,
        notify_socket: Path | None = None,
    ) -> None:
        self.config = config
        full = {k: v for k, v in os.environ.items() if k not in SCRUBBED_ENV}
        full.update(env or {})
        self.listener: Listener | None = None
        if notify_socket is not None:
            self.listener = Listener(notify_socket)
            full["NOTIFY_SOCKET"] = str(notify_socket)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ppcdm_ctrl.cli", "run", "--config", str(config)],
            cwd=config.parent,
            env=full,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_ready(self, timeout_s: float = 60.0) -> int:
        """Wait for READY=1 on the notify socket; its datagram's index. AssertionError on
        timeout or when the daemon exits first."""
        assert self.listener is not None, "started without a notify_socket"
        return self.listener.wait_for("READY=1", timeout_s=timeout_s, proc=self.proc)

    def count(self, text: str) -> int:
        """The number of log lines so far containing *text*."""
        return sum(text in line for line in list(self.lines))

    def wait_log(self, text: str, n: int = 1, timeout_s: float = 10.0) -> bool:
        """Wait until *text* is in *n* log lines; False on timeout or when the daemon exits."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.count(text) >= n:
                return True
            if self.proc.poll() is not None:
                self._reader.join(5.0)
                return self.count(text) >= n
            time.sleep(0.01)
        return False

    def expect_log(self, text: str, timeout_s: float = 60.0) -> float:
        """Wait for *text* in the log; the monotonic time it was seen. AssertionError (with the
        log) on timeout or when the daemon exits first."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.count(text) > 0:
                return time.monotonic()
            assert self.proc.poll() is None, self.log()
            time.sleep(0.005)
        raise AssertionError(f"{text!r} not logged within {timeout_s} s:\n{self.log()}")

    def wait(self, timeout_s: float = 30.0) -> int:
        """Wait for the exit (TimeoutExpired after *timeout_s*) and the last log lines; the
        return code."""
        rc = self.proc.wait(timeout_s)
        self._reader.join(5.0)
        return rc

    def log(self) -> str:
        """The log so far, one string."""
        return "\n".join(self.lines)

    def loop_figures(self) -> LoopFigures:
        """The loop's figures from the daemon's closing log line (after it exited), at the
        rate of its config file as it is now."""
        rate_hz = yaml.safe_load(self.config.read_text())["controller"]["rate_hz"]
        return LoopFigures.from_log(self.log(), rate_hz)

    def kill(self) -> None:
        """SIGKILL if still running, and wait for it; the listener stays open."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.wait(10.0)

    def close(self) -> None:
        """``kill`` and close the listener, if any."""
        self.kill()
        if self.listener is not None:
            self.listener.close()
