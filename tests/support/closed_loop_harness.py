"""The closed loop on either backend, for the closed-loop suite: ``run_backend("direct", ...)``
runs ppcdm_ctrl/tools/offline.py (the software rig through the direct HAL backend) and
``run_backend("can", ...)`` runs ppcdm_ctrl/tools/hil.py (the CAN backend and the CANopen master
against the emulated rig on python-can's virtual bus), both returning a ``BackendRun``; and the
checks every run must pass whatever carried it (the supervisor's record explains every tick)."""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from hal.types import DriveMode
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.tools.hil import run_hil
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, ClosedLoopRun, run_closed_loop
from sim_plant.metrics import compute_metrics
from sim_plant.scenario import Scenario

BACKEND_NAMES = ("direct", "can")
STATE_COL = TICK_COLUMNS.index("state")
TARGET_COLS = [TICK_COLUMNS.index(f"T{i}_target_n") for i in (1, 2, 3)]
#: a real-time CAN run judges the drives' heartbeats on the wall clock; on a loaded 2-CPU
#: machine one 527 ms stall lost a heartbeat (0.35 s limit) 2.5 s into a hoist-and-slew run
#: (measured at load average 8, when lockstep runs were judged on the wall clock too). The
#: closed-loop suite tests control through the bus, tests/hil/test_hil_faults.py tests
#: heartbeat loss, so its real-time CAN runs take the largest limit the config allows; lockstep
#: runs judge heartbeats on simulated time and keep the rig's limit.
CAN_HEARTBEAT_TIMEOUT_S = 2.0


def can_rig(rig: Rig) -> Rig:
    """*rig* with ``hal.heartbeat_timeout_s`` = CAN_HEARTBEAT_TIMEOUT_S (else unchanged)."""
    data = rig.model_dump()
    data["hal"]["heartbeat_timeout_s"] = CAN_HEARTBEAT_TIMEOUT_S
    return Rig.model_validate(data)


@dataclass
class BackendRun:
    """One closed-loop run and what its backend let the test see.

    ``torques`` and ``modes`` are what the loop handed the CAN backend, tick by tick (None and
    [] for the direct backend, whose writes offline.py does not expose); ``stats`` are the CAN
    transport's error counters ({} for direct)."""

    backend: str
    run: ClosedLoopRun
    torques: np.ndarray | None = None  # (ticks, 3) commanded drum torque, N m (+ hauls in)
    modes: list[DriveMode] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    wall_s: float = 0.0
    node_ids: tuple[int, ...] = ()  # the emulated rig's nodes (() for direct)


def run_backend(
    backend: str, rig: Rig, scenario: Scenario, law: str, clocking: str = "sync"
) -> BackendRun:
    """Run *scenario* with *law* on *backend* ("direct" or "can"; *clocking* for "can":
    "sync" lockstep or "realtime")."""
    if backend == "direct":
        t0 = time.perf_counter()
        run = run_closed_loop(rig, scenario, law)
        return BackendRun(backend, run, wall_s=time.perf_counter() - t0)
    if backend != "can":
        raise ValueError(f"backend {backend!r}: expected one of {BACKEND_NAMES}")
    keep: dict = {}
    torques: list[list[float]] = []
    modes: list[DriveMode] = []

    def on_tick(i: int, now: float) -> None:
        if i == 0:  # record every command the loop writes to the CAN backend
            can = keep["backend"]
            write = can.write

            def recording_write(now_s, command):
                torques.append(list(command.torque_n_m))
                modes.append(command.mode)
                return write(now_s, command)

            can.write = recording_write

    t0 = time.perf_counter()
    rig = rig if clocking == "sync" else can_rig(rig)
    run = run_hil(rig, scenario, law, clocking=clocking, on_tick=on_tick, keep=keep)
    wall = time.perf_counter() - t0
    can = keep["backend"]
    assert len(torques) == len(run.ticks)
    stats = {
        "read_errors": can.read_errors,
        "write_errors": can.write_errors,
        "malformed": can.cache.malformed,
        "implausible": can.cache.implausible,
        "unknown": can.cache.unknown,
        "emulated": keep["emulated"].stats(),
    }
    nodes = tuple(sorted(keep["emulated"].nodes))
    return BackendRun(backend, run, np.array(torques), modes, stats, wall, nodes)


def metrics(rig: Rig, run: ClosedLoopRun) -> dict:
    """The swing metrics of a closed-loop run's truth record."""
    return compute_metrics(run.record, rig.weight_n, True)


def states(run: ClosedLoopRun) -> np.ndarray:
    """The supervisor's state at every tick."""
    return run.ticks[:, STATE_COL].astype(int)


def truth_at_ticks(run: ClosedLoopRun) -> np.ndarray:
    """Plant record rows at the tick times (the record has one row per physics step; the plant
    time is the controller time in both the offline and the lockstep run)."""
    dt = run.record[1, 0] - run.record[0, 0]
    idx = np.round(run.ticks[:, 0] / dt).astype(int)
    assert np.allclose(run.record[idx, 0], run.ticks[:, 0], atol=1e-9)
    return run.record[idx]


def first_tick(run: ClosedLoopRun, t_s: float) -> int:
    """Index of the first tick at or after t_s."""
    return int(np.searchsorted(run.ticks[:, 0], t_s - 1e-9))


def describe(run: ClosedLoopRun) -> str:
    """The transitions, one ``t source->target: cause`` each (t from the first tick)."""
    t0 = run.ticks[0, 0]
    return "; ".join(
        f"{t.t_s - t0:.3f} {t.source.name}->{t.target.name}: {t.cause}" for t in run.transitions
    )


def first_fault_cause(run: ClosedLoopRun, until_s: float = math.inf) -> str:
    """The cause of the first transition into HOLD, FAULT or SAFE up to *until_s* after the
    first tick; '' if there was none."""
    bad = (State.HOLD, State.FAULT, State.SAFE)
    t0 = run.ticks[0, 0]
    hits = (t.cause for t in run.transitions if t.target in bad and t.t_s - t0 <= until_s)
    return next(hits, "")


def check_record(run: ClosedLoopRun) -> None:
    """Every change of state is in the record, with a cause, and the record explains every
    tick's state (the state a tick reports is the target of the last transition up to it)."""
    trs = run.transitions
    assert trs[0].source == State.IDLE and trs[0].target == State.PRETENSION
    for a, b in itertools.pairwise(trs):
        assert a.target == b.source
        assert a.t_s <= b.t_s
    for tr in trs:
        assert tr.cause.strip(), tr
    times = np.array([tr.t_s for tr in trs])
    targets = np.array([int(tr.target) for tr in trs])
    k = np.searchsorted(times, run.ticks[:, 0] + 1e-9, side="right") - 1
    expected = np.where(k >= 0, targets[np.maximum(k, 0)], int(State.IDLE))
    np.testing.assert_array_equal(states(run), expected)
