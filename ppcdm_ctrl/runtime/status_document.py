"""The daemon's status document: what ``ppcdm status``, the live view and monitoring read.

Built on the socket's client thread from what the loop leaves in the daemon (the state, the
newest snapshot, the loop's statistics, the latch); it reads, never changes, and takes no lock
the tick waits for.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from ppcdm_ctrl.control.supervisor import State, Transition

if TYPE_CHECKING:
    from ppcdm_ctrl.runtime.daemon import Daemon

LATCHING_STATES = (State.FAULT, State.SAFE, State.DEGRADED)
FAULT_STATES = (State.HOLD, *LATCHING_STATES)


def latch_cause(d: Daemon) -> str | None:
    """Why the rig is latched, or None: the latch on disk, or a FAULT/SAFE the reporter
    thread has not written yet (it looks every 0.2 s)."""
    if d.latch is not None:
        return d.latch.cause
    sup = d.controller.supervisor if d.controller is not None else None
    if sup is not None and sup.state in LATCHING_STATES:
        return sup.cause
    return None


def status_document(d: Daemon, last_ticks: int | None = None) -> dict:
    """The status document; with *last_ticks*, the loop's percentiles over those newest
    ticks only (``loop_window_ticks`` says over how many)."""
    ctl, loop, latch = d.controller, d.loop, d.latch
    cause = latch_cause(d)
    base = {
        "armed": d.armed,
        "latched": cause is not None,
        "latch_cause": cause,
        "latch": latch.__dict__ if latch is not None else None,
    }
    if ctl is None or loop is None:
        return {"state": "STARTING", **base}
    st = loop.stats(last_ticks)
    sup = ctl.supervisor
    s = d.snap
    us = 1e6
    backend, recorder, stream = d.backend, d.recorder, d.stream
    return {
        "state": sup.state.name,
        "cause": sup.cause,
        **base,
        "law": ctl.law,
        "law_counts": ctl.law_counts,  # the law's own, e.g. mpc: solved, fallback
        "run_id": d.run_id,
        "uptime_s": time.monotonic() - d.started_wall,
        "rate_hz": 1.0 / loop.period_s,
        "ticks": st.ticks,
        "overruns": st.overruns,
        "skipped_cycles": st.skipped_cycles,
        "loop_window_ticks": st.window,
        "latency_us": {
            "p50": st.latency_p50_s * us,
            "p99": st.latency_p99_s * us,
            "p999": st.latency_p999_s * us,
            "max": st.latency_max_s * us,
        },
        "compute_us": {
            "p50": st.compute_p50_s * us,
            "p99": st.compute_p99_s * us,
            "max": st.compute_max_s * us,
        },
        "health": {
            "loop": "running",
            "bus_healthy": backend.healthy() if backend is not None else False,
            "hal_read_errors": ctl.hal_errors["read"],
            "hal_write_errors": ctl.hal_errors["write"],
            "recording": "on" if recorder is not None else "off",
            "recorder_dropped": recorder.dropped if recorder else 0,
            "bus": backend.health() if backend is not None else {},
        },
        "tension_n": list(s.tension_n),
        "lift_tension_n": s.lift_tension_n,
        "swing_deg": [math.degrees(s.theta_x_rad), math.degrees(s.theta_y_rad)],
        "active_faults": [sup.cause] if sup.state in FAULT_STATES else [],
        "transitions": [describe_transition(t, d._t0) for t in list(sup.transitions)[-10:]],
        "recorded": recorder.accepted if recorder else 0,
        "written": recorder.written if recorder else 0,
        "dropped": recorder.dropped if recorder else 0,
        "reloads": {"applied": d.reloader.applied, "refused": d.reloader.refused},
        "stream": {
            "subscribers": stream.subscribers if stream else 0,
            "dropped_subscribers": stream.dropped_subscribers if stream else 0,
        },
    }


def describe_transition(t: Transition, t0: float) -> str:
    """One line per transition, timed from the run's first tick."""
    return f"{t.t_s - t0:.3f} s {t.source.name}->{t.target.name}: {t.cause}"
