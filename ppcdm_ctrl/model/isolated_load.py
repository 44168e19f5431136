"""Parse and validate a rig file in a child process: what the daemon's reload should call.

A reload runs in a helper thread of the real-time daemon. Parsing in that thread would hold the
GIL for as long as the parse takes, and a failure beyond a ConfigError (a MemoryError, a bug, a
crash in the C parser) would end the thread or the process. In a child process the parse costs
the daemon nothing but a wait on two pipes, and any failure of the child becomes a ConfigError
with the reason: an exception, a signal, a timeout, output that is not a rig.

The child is started with ``posix_spawn`` and the scheduler reset to SCHED_OTHER, so it never
inherits the daemon's SCHED_FIFO priority (a forked child would compete with the control loop
at its priority until it dropped it); it widens its CPU affinity, caps its address space and
CPU time, then runs :func:`ppcdm_ctrl.model.params.load_rig` and prints the rig as JSON. The
parent validates that JSON again as a ``Rig`` (fast: no YAML) and checks it as ``load_rig``
does.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import selectors
import signal
import sys
import time
from pathlib import Path

import pydantic

from ppcdm_ctrl.model.config_loader import ConfigError, describe_errors
from ppcdm_ctrl.model.params import Rig, run_problems
from ppcdm_ctrl.model.safe_yaml import MAX_FILE_BYTES, clip

DEFAULT_TIMEOUT_S = 10.0  # the child's start-up (Python, pydantic) takes ~0.5 s on a busy rig PC
DEFAULT_MEMORY_MB = 512  # the child needs ~60 MB; a parse never should need more than this
_MAX_ERR_BYTES = 64 * 1024  # keep the tail of the child's stderr (a traceback)
_CHILD = (
    "import json, sys; sys.path[:0] = json.loads(sys.argv[1]); "
    "from ppcdm_ctrl.model.isolated_load import child_main; child_main(sys.argv[2:])"
)


def child_main(argv: list[str]) -> None:
    """The child's side: ``PATH MEMORY_MB CPU_S``; prints ``{"rig": ...}`` or ``{"error": ...}``."""
    import resource

    path, memory_mb, cpu_s = argv[0], int(argv[1]), int(argv[2])
    with contextlib.suppress(OSError):  # the daemon may be pinned to its loop's CPU
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    limit = memory_mb * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s))
    from ppcdm_ctrl.model.params import load_rig

    try:
        doc = {"rig": load_rig(path).model_dump(mode="json")}
    except ConfigError as exc:
        doc = {"error": {"path": exc.path, "problems": exc.problems}}
    sys.stdout.write(json.dumps(doc))
    sys.stdout.flush()


def _spawn(path: Path, memory_mb: int, cpu_s: int) -> tuple[int, int, int]:
    """Start the child; returns its pid and the read ends of its stdout and stderr."""
    out_r, out_w = os.pipe()
    err_r, err_w = os.pipe()
    null = os.open(os.devnull, os.O_RDONLY)
    try:
        pid = os.posix_spawn(
            sys.executable,
            [
                sys.executable,
                "-c",
                _CHILD,
                json.dumps(sys.path),
                str(path),
                str(memory_mb),
                str(cpu_s),
            ],
            os.environ,
            file_actions=[
                (os.POSIX_SPAWN_DUP2, null, 0),
                (os.POSIX_SPAWN_DUP2, out_w, 1),
                (os.POSIX_SPAWN_DUP2, err_w, 2),
            ],
            setsigdef=(signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGPIPE),
            scheduler=(os.SCHED_OTHER, os.sched_param(0)),
        )
    except BaseException:
        os.close(out_r)
        os.close(err_r)
        raise
    finally:
        for fd in (out_w, err_w, null):
            os.close(fd)
    return pid, out_r, err_r


def _collect(out_r: int, err_r: int, deadline: float) -> tuple[bytes, bytes, bool]:
    """Read the child's stdout (at most MAX_FILE_BYTES + 1) and the tail of its stderr until
    both close or *deadline* (monotonic) passes; True if both closed in time."""
    out, err = bytearray(), bytearray()
    with selectors.DefaultSelector() as sel:
        sel.register(out_r, selectors.EVENT_READ, out)
        sel.register(err_r, selectors.EVENT_READ, err)
        while sel.get_map():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            for key, _ in sel.select(left):
                chunk = os.read(key.fd, 65536)
                buf = key.data
                buf += chunk
                if not chunk or (buf is out and len(out) > MAX_FILE_BYTES):
                    sel.unregister(key.fd)  # closed, or more than any rig's JSON
                elif buf is err and len(err) > _MAX_ERR_BYTES:
                    del err[: len(err) - _MAX_ERR_BYTES]
        closed = not sel.get_map()
    os.close(out_r)
    os.close(err_r)
    return bytes(out), bytes(err), closed


def _reap(pid: int, deadline: float) -> int | None:
    """The child's wait status once it exits; None if it has not by *deadline*."""
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.005)


def _kill(pid: int) -> None:
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)


def _failure(status: int, err: bytes) -> str:
    tail = err.decode("utf-8", "replace").strip().splitlines()
    last = clip(tail[-1], 200) if tail else "no message"
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        try:  # not `sig in signal.Signals`: an int there is a TypeError before Python 3.12
            how = f"killed by {signal.Signals(sig).name}"
        except ValueError:  # a real-time signal has no name
            how = f"signal {sig}"
    else:
        how = f"exit status {os.WEXITSTATUS(status)}"
    return f"validating it in a child process failed ({how}): {last}"


def load_rig_isolated(
    path: str | Path, timeout_s: float = DEFAULT_TIMEOUT_S, memory_mb: int = DEFAULT_MEMORY_MB
) -> Rig:
    """``load_rig(path)`` run in a child process that may use at most *timeout_s* seconds and
    *memory_mb* MiB of address space.

    :raises ConfigError: what load_rig would raise, or why the child failed (an exception, a
        signal, the time or memory limit, output that is not a valid rig), naming *path*.
    """
    path = Path(path)
    cpu_s = max(1, math.ceil(timeout_s))
    try:
        pid, out_r, err_r = _spawn(path, memory_mb, cpu_s)
    except OSError as exc:
        raise ConfigError(path, [f"cannot start the validating child process: {exc}"]) from None
    deadline = time.monotonic() + timeout_s
    out, err, closed = _collect(out_r, err_r, deadline)
    status = _reap(pid, deadline) if closed else None
    if status is None:
        _kill(pid)
        raise ConfigError(
            path, [f"validation did not finish within {timeout_s:g} s: child process killed"]
        )
    if not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0):
        raise ConfigError(path, [_failure(status, err)])
    try:
        doc = json.loads(out)
        if "error" in doc:
            raise ConfigError(doc["error"]["path"], [str(p) for p in doc["error"]["problems"]])
        rig = Rig.model_validate(doc["rig"])
    except pydantic.ValidationError as exc:
        raise ConfigError(
            path, ["the child's rig is invalid:", *describe_errors(Rig, exc)]
        ) from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(path, [f"the child's answer is not a rig: {clip(str(exc))}"]) from None
    problems = run_problems(rig)
    if problems:
        raise ConfigError(path, problems)
    return rig
