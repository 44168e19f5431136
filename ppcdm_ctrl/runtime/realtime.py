"""Real-time set-up of the control process, each step tried, its outcome logged.

The best measured loop on this machine kind (docs/daemon.md): SCHED_FIFO, the process pinned to one
core, ``mlockall``, timer slack 1 ns, and the garbage collector frozen after start-up. Every step
is optional; a step that is not permitted logs a clear warning and the daemon goes on (a loop
without real-time priority still runs, with more jitter).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging
import os
from dataclasses import dataclass, field

log = logging.getLogger(__name__)

MCL_CURRENT = 1
MCL_FUTURE = 2
PR_SET_TIMERSLACK = 29


@dataclass
class RealtimeReport:
    """What each step achieved: step -> 'ok' or the reason it was not applied."""

    steps: dict[str, str] = field(default_factory=dict)

    def ok(self, step: str) -> bool:
        return self.steps.get(step) == "ok"


def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    return ctypes.CDLL(name, use_errno=True) if name else None


def setup_realtime(
    priority: int = 80, cpu: int | None = None, lock_memory: bool = True
) -> RealtimeReport:
    """Apply SCHED_FIFO *priority*, affinity to *cpu*, mlockall and timer slack; log each."""
    rep = RealtimeReport()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        rep.steps["sched_fifo"] = "ok"
        log.info("real-time: SCHED_FIFO priority %d", priority)
    except (PermissionError, OSError) as exc:
        rep.steps["sched_fifo"] = f"not permitted: {exc.strerror or exc}"
        log.warning(
            "real-time: SCHED_FIFO %d not permitted (%s); running with normal priority",
            priority,
            exc.strerror or exc,
        )
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            rep.steps["affinity"] = "ok"
            log.info("real-time: pinned to CPU %d", cpu)
        except OSError as exc:
            rep.steps["affinity"] = f"failed: {exc.strerror or exc}"
            log.warning("real-time: cannot pin to CPU %d (%s)", cpu, exc.strerror or exc)
    libc = _libc()
    if lock_memory:
        if libc is not None and libc.mlockall(MCL_CURRENT) == 0:
            rep.steps["mlockall"] = "ok"
            log.info("real-time: memory locked (mlockall)")
        else:
            err = os.strerror(ctypes.get_errno()) if libc is not None else "no libc"
            rep.steps["mlockall"] = f"failed: {err}"
            log.warning("real-time: mlockall failed (%s); pages may be swapped out", err)
    if libc is not None and libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0:
        rep.steps["timer_slack"] = "ok"
    else:
        rep.steps["timer_slack"] = "failed"
        log.warning("real-time: could not set timer slack to 1 ns")
    return rep


def freeze_gc() -> None:
    """Collect, freeze the survivors and disable the collector (after start-up, before the loop)."""
    gc.collect()
    gc.freeze()
    gc.disable()
    log.info("real-time: garbage collector frozen (%d objects) and disabled", gc.get_freeze_count())


def thaw_gc() -> None:
    """Undo :func:`freeze_gc` (at shutdown)."""
    gc.enable()
    gc.unfreeze()
