"""Lockstep runs (ppcdm_ctrl/tools/hil.py, ``clocking="sync"``) produce and judge heartbeats on
simulated time (hal/canopen/heartbeat_clock.py), in both directions: the drives' consumer of the
master's heartbeat and the master's check of the nodes'.

* A wall-clock stall longer than every heartbeat timeout, inside a plant step, changes nothing:
  the run stays ACTIVE and its truth is the unstalled run's, value for value. Two stalls: the
  rig's thread sleeps (the other threads run on), and the whole process stops (a C call that
  keeps the GIL: what a process without CPU looks like to its threads). Before, the second one
  ended in FAULT, "heartbeat lost (1044 ms old)".
* A master whose heartbeat stops while its SYNCs go on is still caught by the drives, at the
  SYNC the consumer time of simulated time says (the master's own check of the nodes is in
  tests/hil/test_hil_faults.py, the silent drive).

Real-time runs keep the wall clock (test_hil_faults.py's realtime case, the fail-safe tests in
test_failsafe_processes.py).

Run alone: ``.venv/bin/python -m pytest -m hil tests/hil/test_lockstep_heartbeats.py``.
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hal.canopen import profile as p
from hal.canopen.heartbeat_clock import WALL_CLOCK, SteppedClock
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.hil import run_hil
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, ClosedLoopRun
from sim_plant import plant as plant_module
from sim_plant.scenario import Scenario, load_scenario

pytestmark = pytest.mark.hil

RIG = load_rig(Path(__file__).resolve().parents[2] / "config" / "rig.yaml")
TICK_S = 1.0 / RIG.controller.rate_hz
HB_PERIOD_S = p.MASTER_HEARTBEAT_PERIOD_MS / 1000.0
CONSUMER_S = p.MASTER_HEARTBEAT_CONSUMER_MS / 1000.0
RUN_S = 3.0
STALL_AT_S = 1.5  # plant time; ACTIVE from 0.12 s on
# three times the longest heartbeat timeout on the bus (the master's check of the nodes, the
# drives' consumer of the master): no margin question on either side
STALL_S = 3 * max(RIG.hal.heartbeat_timeout_s, CONSUMER_S)
WALL_COLUMNS = {TICK_COLUMNS.index("compute_s")}  # the only wall-clock figure of a tick


def _scenario() -> Scenario:
    data = load_scenario("table4-5deg").model_dump()
    data.update(duration_s=RUN_S, faults=[])
    return Scenario.model_validate(data)


def _sleep_in_thread(seconds: float) -> None:
    time.sleep(seconds)  # the rig's receive thread stalls; the GIL is free for the others


def _stop_the_process(seconds: float) -> None:
    # a C call made with the GIL held (ctypes.PyDLL does not release it): no thread of the
    # process runs Python until it returns, the heartbeat threads of a wall clock included
    ctypes.PyDLL(None).poll(None, 0, round(1000 * seconds))


def _run(keep: dict, on_tick: Callable[[int, float], None] | None = None) -> ClosedLoopRun:
    return run_hil(RIG, _scenario(), "hold", clocking="sync", keep=keep, on_tick=on_tick)


@pytest.fixture(scope="module")
def reference() -> ClosedLoopRun:
    return _run({})


def _same_ticks(a: np.ndarray, b: np.ndarray) -> bool:
    cols = [c for c in range(a.shape[1]) if c not in WALL_COLUMNS]
    return np.array_equal(a[:, cols], b[:, cols], equal_nan=True)


@pytest.mark.parametrize("stall", [_sleep_in_thread, _stop_the_process], ids=["thread", "process"])
def test_a_wall_clock_stall_longer_than_the_heartbeat_timeouts_changes_nothing(
    reference: ClosedLoopRun, stall: Callable[[float], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    step = plant_module.Plant.step
    stalled: list[float] = []

    def stalling_step(self, *args, **kwargs):
        if not stalled and self.t >= STALL_AT_S:
            t0 = time.monotonic()
            stall(STALL_S)
            stalled.append(time.monotonic() - t0)
        return step(self, *args, **kwargs)

    monkeypatch.setattr(plant_module.Plant, "step", stalling_step)
    keep: dict = {}
    run = _run(keep)
    assert stalled and stalled[0] >= STALL_S  # the premise: the stall happened, that long
    emu, backend, clock = keep["emulated"], keep["backend"], keep["clock"]
    print(
        f"{stall.__name__}: {1e3 * stalled[0]:.0f} ms stall at plant {STALL_AT_S} s; lockstep "
        f"polls late {clock.stalls}, timeouts {clock.timeouts}; transitions "
        + "; ".join(f"{t.t_s:.3f} {t.target.name}: {t.cause}" for t in run.transitions)
    )
    assert isinstance(backend.heartbeat_clock, SteppedClock)
    assert emu.heartbeat_clock is backend.heartbeat_clock
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE]
    assert run.controller.supervisor.state == State.ACTIVE
    assert [d.heartbeat_losses for d in emu.drives] == [0, 0, 0]
    assert [d.rpdo_timeouts for d in emu.drives] == [0, 0, 0]
    assert clock.timeouts == 0  # the wait for the rig's answer outlasted the stall
    # lockstep is deterministic: the stall is invisible in the figures
    np.testing.assert_array_equal(run.record, reference.record)
    assert _same_ticks(run.ticks, reference.ticks)


def test_a_master_heartbeat_that_hangs_is_caught_by_the_drives_on_simulated_time() -> None:
    """The master's heartbeat hangs at tick k0, its SYNCs and RPDOs go on: every drive's
    consumer trips (EMCY 0x8130, heartbeat_losses 1) at the first SYNC more than the consumer
    time of simulated time after the last heartbeat it saw (at most a period before k0), and
    the master reads the emergency at the next tick: FAULT."""
    keep: dict = {}
    beat: list[float] = []
    k0: list[int] = []

    def on_tick(i: int, now: float) -> None:
        beat.append(keep["backend"].heartbeat_clock.now())
        if not k0 and beat[-1] >= STALL_AT_S:
            k0.append(i)
            # the producer hangs, still "alive" (a stopped one the master notices itself):
            # taken off the clock, it never falls due again
            backend = keep["backend"]
            backend.heartbeat_clock._remove(backend._heartbeat)

    run = _run(keep, on_tick)
    emu, backend = keep["emulated"], keep["backend"]
    faults = [t for t in run.transitions if t.target == State.FAULT]
    assert faults, run.transitions
    cause = faults[0].cause
    k_fault = int(np.searchsorted(run.ticks[:, 0], faults[0].t_s - 1e-9))
    latency = beat[k_fault] - beat[k0[0]]
    print(f"master heartbeat stopped -> FAULT after {1e3 * latency:.0f} ms simulated: {cause}")
    assert cause == f"drive fault: drive {p.DRIVE_IDS[0]} emergency 0x{p.EMCY_HEARTBEAT_ERROR:04X}"
    assert [d.heartbeat_losses for d in emu.drives] == [1, 1, 1]
    events = backend.cache.emcy_events
    assert all((nid, p.EMCY_HEARTBEAT_ERROR) in events for nid in p.DRIVE_IDS), events
    assert CONSUMER_S - HB_PERIOD_S < latency <= CONSUMER_S + 2 * TICK_S


def test_real_time_runs_keep_the_wall_clock() -> None:
    """The realtime HIL run (as on the rig) gives both ends the wall clock."""
    keep: dict = {}
    data = _scenario().model_dump()
    data.update(duration_s=0.5)
    run_hil(RIG, Scenario.model_validate(data), "hold", clocking="realtime", keep=keep)
    assert keep["backend"].heartbeat_clock is WALL_CLOCK
    assert keep["emulated"].heartbeat_clock is WALL_CLOCK
    assert all(n.heartbeat_clock is WALL_CLOCK for n in keep["emulated"].nodes.values())
