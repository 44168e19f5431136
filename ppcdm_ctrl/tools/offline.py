"""The offline closed loop: the real loop shell and controller on a simulated clock, against the
software rig through the direct HAL backend, as fast as the machine allows.

This module is a composition root of the simulation commands (``ppcdm sim``, benchmarks, tests):
it asks the HAL registry for the ``sim-direct`` backend by name, so nothing here imports the
simulator at module level and the rig daemon never loads it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hal.base import RigInterface
from hal.registry import create_backend
from hal.types import SensorSnapshot, Status
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.recording.schema import TICK_SCHEMA
from ppcdm_ctrl.runtime.clock import SimulatedClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop

ProgressHook = Callable[[int, int], None]

# Per-tick telemetry columns kept by the offline loop: the tick schema's ``offline`` columns,
# in its order (address them by name: TICK_COLUMNS.index("state")); compute_s is the tick's own
# time here (backend read, which steps the physics, + tick + write).
TICK_COLUMNS = list(TICK_SCHEMA.offline_names)
_telemetry_row = TICK_SCHEMA.row_builder(TICK_COLUMNS)


def first_tick_s(ticks: np.ndarray, state: int) -> float:
    """The time (s) of the first row of *ticks* (TICK_COLUMNS) in supervisor *state*; inf if
    none is (the benchmarks count true tensions from a law's engagement on)."""
    hit = np.nonzero(ticks[:, TICK_COLUMNS.index("state")].astype(int) == int(state))[0]
    return float(ticks[hit[0], 0]) if hit.size else math.inf


@dataclass
class ClosedLoopRun:
    """What one offline closed-loop run produced."""

    record: np.ndarray  # plant truth, every physics step
    ticks: np.ndarray  # controller telemetry, every tick (TICK_COLUMNS)
    controller: Controller
    loop: FixedRateLoop
    wall_s: float
    transitions: list = field(default_factory=list)


def run_closed_loop(
    rig: Rig,
    scenario,
    law: str,
    progress: ProgressHook | None = None,
    start_delay_s: float = 0.0,
    plant_rig: Rig | None = None,
    base_z_m: float | None = None,
    before_read: Callable[[Any, float], None] | None = None,
) -> ClosedLoopRun:
    """Run *scenario* with the controller's *law* (``acat`` or ``hold``) on the direct backend.

    The controller starts (IDLE -> PRETENSION) at ``start_delay_s`` and runs to the end.
    *plant_rig* (default *rig*) is the rig the plant simulates while the controller reads *rig*
    (a wrong mass, friction or sensor delay in the config: robustness runs). *base_z_m* is the
    crane base's height above the sway axis in the controller's rig file (default: the
    scenario's, i.e. the rig file set up for the ship it is on).
    *before_read(backend, now)* runs before each read (benchmarks, tests: e.g. to make the
    backend lose a drive with ``DirectPlantBackend.lose_drive``).
    """
    from sim_plant.backend import DirectPlantBackend

    backend = create_backend("sim-direct", plant_rig or rig, scenario=scenario)
    assert isinstance(backend, DirectPlantBackend)  # what the registry names "sim-direct"
    backend.configure()
    backend.activate()

    def finish() -> np.ndarray:
        backend.advance_to(scenario.duration_s)
        return backend.record()

    on_tick = None
    if before_read is not None:
        hook = before_read

        def on_tick(i: int, now: float) -> None:
            hook(backend, now)

    return run_loop(
        rig,
        scenario,
        law,
        backend,
        SimulatedClock(),
        finish,
        progress,
        start_delay_s,
        on_tick,
        base_z_m=base_z_m,
    )


def run_loop(
    rig: Rig,
    scenario,
    law: str,
    backend: RigInterface,
    clock,
    finish: Callable[[], np.ndarray],
    progress: ProgressHook | None = None,
    start_delay_s: float = 0.0,
    on_tick: Callable[[int, float], None] | None = None,
    base_z_m: float | None = None,
) -> ClosedLoopRun:
    """The loop shell: read, tick, write on *clock* until the scenario's end.

    *finish* returns the plant's truth record afterwards; *on_tick(i, now)* (tests) runs
    before each read, e.g. to inject a fault. The controller reads *rig* with its
    ``ship.base_above_sway_axis_m`` set to *base_z_m* (default: the scenario's
    ``base_height_m``: the rig installed where the scenario puts the crane).
    """
    lever = scenario.base_height_m if base_z_m is None else base_z_m
    controller = Controller(rig.on_ship(lever), law)
    period = 1.0 / rig.controller.rate_hz
    n_ticks = int(scenario.duration_s * rig.controller.rate_hz + 1e-9) + 1
    ticks = np.zeros((n_ticks, len(TICK_COLUMNS)))
    snap = SensorSnapshot()
    n_run = 0  # ticks run so far
    started = False
    write_status = Status.OK  # the last write's outcome, for the next tick to judge
    report_every = max(1, n_ticks // 200)
    perf = time.perf_counter
    nan = math.nan

    def tick(now: float, dt: float) -> bool:
        nonlocal n_run, started, write_status
        t0 = perf()
        i = n_run
        if on_tick is not None:
            on_tick(i, now)
        read_status = backend.read(now, snap)
        if not started and now >= start_delay_s - 1e-12:
            controller.start(now)
            started = True
        cmd = controller.tick(now, dt, snap, read_status, write_status)
        write_status = backend.write(now, cmd)
        ticks[i] = _telemetry_row(now, dt, snap, cmd, controller.last, i, nan, perf() - t0, 0)
        n_run = i + 1
        if progress is not None and i % report_every == 0:
            progress(i, n_ticks)
        return i + 1 < n_ticks

    loop = FixedRateLoop(period, clock, tick)
    wall0 = perf()
    loop.run()
    wall = perf() - wall0
    record = finish()
    if progress is not None:
        progress(n_ticks, n_ticks)
    return ClosedLoopRun(
        record=record,
        ticks=ticks[:n_run],
        controller=controller,
        loop=loop,
        wall_s=wall,
        transitions=list(controller.supervisor.transitions),
    )
