"""The controller's closed-loop scenarios through the CAN backend (ppcdm_ctrl/tools/hil.py): the
real loop, controller and CANopen master against the emulated rig on python-can's virtual bus, in
one process. Control quality against the direct backend on the same scenario and seed, crane
operations, one wall-clock-paced run, and the true and commanded cable tensions.

Run alone: ``.venv/bin/python -m pytest -m hil tests/hil``.
"""

from __future__ import annotations

import functools
import itertools
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from hal.types import DriveMode
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.hil import run_hil
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, ClosedLoopRun, run_closed_loop
from sim_plant.metrics import compute_metrics
from sim_plant.observe import TRUTH_INDEX
from sim_plant.run import run_scenario
from sim_plant.scenario import Scenario, load_scenario

pytestmark = pytest.mark.hil

RIG = load_rig(Path(__file__).resolve().parents[2] / "config" / "rig.yaml")
C = RIG.controller
LIM = C.limits
RATE_HZ = C.rate_hz
TICK_S = 1.0 / RATE_HZ
SWING = RIG.sensors.swing_angle
R_DRUM = RIG.winch.drum_radius_m
TAU_MAX = R_DRUM * LIM.t_max_n  # the torque that would pull t_max on a cable
LAWS = ("hold", "acat")
IX = TRUTH_INDEX
T_COLS = [IX["T1_N"], IX["T2_N"], IX["T3_N"]]
STATE_COL = TICK_COLUMNS.index("state")
TARGET_COLS = [TICK_COLUMNS.index(f"T{i}_target_n") for i in (1, 2, 3)]

# HIL against direct. Measured on table4-5deg (8 s) and hoist-and-slew (35 s): the largest
# relative difference of any swing metric is 1.9 % (hold, theta_y p-p of 0.25 deg and 0.79 deg,
# set by the start-up transient); acat differs by < 0.3 %. The transports differ only in what
# the bus adds: the profile's quantisation (angles 0.001 deg, load cells 0.05 N, torque 9 mN m =
# 0.36 N of cable tension per count) and the one-SYNC age of every sample. 5 % leaves room for
# that without hiding a lost or late sample (which moves these numbers by tens of percent); for
# the tiny hold angles an absolute floor of the inclinometer's own resolution applies.
REL_TOL = 0.05
ANGLE_FLOOR_DEG = SWING.resolution
COMPARED = {
    "theta_x_pp_deg": ANGLE_FLOOR_DEG,
    "theta_y_pp_deg": ANGLE_FLOOR_DEG,
    "theta_x_rms_deg": ANGLE_FLOOR_DEG,
    "theta_y_rms_deg": ANGLE_FLOOR_DEG,
    "swing_space_cm2": 0.0,
}
TABLE4_S = 8.0
HOIST_S = 35.0  # hoist (8-14 s), slew (16-24 s) and luff (28-34 s) of hoist-and-slew
REALTIME_S = 5.0


def _scenario(name: str, duration_s: float) -> Scenario:
    data = load_scenario(name).model_dump()
    data.update(duration_s=duration_s)
    return Scenario.model_validate(data)


@dataclass
class HilRun:
    """A HIL run with what the loop handed the CAN backend, tick by tick."""

    run: ClosedLoopRun
    torques: np.ndarray  # (ticks, 3) commanded drum torque, N m (+ hauls in)
    modes: list[DriveMode] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    wall_s: float = 0.0


def _hil(law: str, scenario: Scenario, clocking: str = "sync") -> HilRun:
    keep: dict = {}
    torques: list[list[float]] = []
    modes: list[DriveMode] = []

    def on_tick(i: int, now: float) -> None:
        if i == 0:  # record every command the loop writes to the CAN backend
            backend = keep["backend"]
            write = backend.write

            def recording_write(now_s, command):
                torques.append(list(command.torque_n_m))
                modes.append(command.mode)
                return write(now_s, command)

            backend.write = recording_write

    t0 = time.perf_counter()
    run = run_hil(RIG, scenario, law, clocking=clocking, on_tick=on_tick, keep=keep)
    wall = time.perf_counter() - t0
    backend = keep["backend"]
    assert len(torques) == len(run.ticks)
    return HilRun(
        run,
        np.array(torques),
        modes,
        {
            "read_errors": backend.read_errors,
            "write_errors": backend.write_errors,
            "malformed": backend.cache.malformed,
            "implausible": backend.cache.implausible,
            "unknown": backend.cache.unknown,
            "emulated": keep["emulated"].stats(),
        },
        wall,
    )


@functools.cache
def _hil_sync(law: str, name: str, duration_s: float) -> HilRun:
    return _hil(law, _scenario(name, duration_s))


@functools.cache
def _direct(law: str, name: str, duration_s: float) -> ClosedLoopRun:
    return run_closed_loop(RIG, _scenario(name, duration_s), law)


@functools.cache
def _open(name: str, duration_s: float) -> dict:
    return run_scenario(RIG, _scenario(name, duration_s)).metrics


def _metrics(run: ClosedLoopRun) -> dict:
    return compute_metrics(run.record, RIG.weight_n, True)


def _states(run: ClosedLoopRun) -> np.ndarray:
    return run.ticks[:, STATE_COL].astype(int)


def _truth_at_ticks(run: ClosedLoopRun) -> np.ndarray:
    """Plant record rows at the tick times (lockstep: plant time is controller time)."""
    dt = run.record[1, 0] - run.record[0, 0]
    idx = np.round(run.ticks[:, 0] / dt).astype(int)
    assert np.allclose(run.record[idx, 0], run.ticks[:, 0], atol=1e-9)
    return run.record[idx]


def _describe(run: ClosedLoopRun) -> str:
    t0 = run.ticks[0, 0]
    return "; ".join(
        f"{t.t_s - t0:.3f} {t.source.name}->{t.target.name}: {t.cause}" for t in run.transitions
    )


def _check_record(run: ClosedLoopRun) -> None:
    """Every change of state is recorded with a cause, and explains every tick's state."""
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
    np.testing.assert_array_equal(_states(run), expected)


def _check_commands(h: HilRun, upto: int | None = None) -> None:
    """What the controller commanded (ticks [0, upto)): torque mode, drum torques in
    [0, r t_max], tension targets > 0 and <= t_max, within [t_min, t_max] while ACTIVE."""
    run = h.run
    sl = slice(0, upto)
    tau = h.torques[sl]
    targets = run.ticks[sl][:, TARGET_COLS]
    active = _states(run)[sl] == int(State.ACTIVE)
    print(
        f"  commanded torque {tau.min():.3f}..{tau.max():.3f} N m (bounds 0..{TAU_MAX:.2f}), "
        f"targets {targets.min():.2f}..{targets.max():.2f} N "
        f"(ACTIVE {targets[active].min():.2f}..{targets[active].max():.2f}, "
        f"bounds {LIM.t_min_n:g}..{LIM.t_max_n:g})"
    )
    assert set(h.modes[sl]) == {DriveMode.TORQUE}
    assert tau.min() >= 0.0
    assert tau.max() <= TAU_MAX
    assert targets.min() > 0.0
    assert targets.max() <= LIM.t_max_n
    assert targets[active].min() >= LIM.t_min_n - 1e-9


def _check_true_tensions_while_active(run: ClosedLoopRun) -> None:
    active = _states(run) == int(State.ACTIVE)
    tensions = _truth_at_ticks(run)[:, T_COLS][active]
    print(f"  true tensions while ACTIVE {tensions.min():.2f}..{tensions.max():.2f} N")
    assert tensions.min() > 0.0
    assert tensions.max() <= LIM.t_max_n


def _compare(hil: dict, direct: dict) -> None:
    for key, floor in COMPARED.items():
        a, b = hil[key], direct[key]
        tol = max(REL_TOL * abs(b), floor)
        print(f"  {key}: HIL {a:.4f}, direct {b:.4f}, {100 * (a / b - 1):+.2f} % (tol {tol:.4f})")
        assert abs(a - b) <= tol, (key, a, b)


# --- control quality through the bus against the direct backend --------------------------------


@pytest.mark.parametrize("law", LAWS)
def test_table4_through_the_bus_matches_the_direct_backend(law: str) -> None:
    h = _hil_sync(law, "table4-5deg", TABLE4_S)
    direct = _direct(law, "table4-5deg", TABLE4_S)
    print(f"{law}: table4-5deg {TABLE4_S:g} s, HIL {h.wall_s:.1f} s wall; {h.stats}")
    _compare(_metrics(h.run), _metrics(direct))
    # the same start-up: PRETENSION, then ACTIVE on the same tick, and nothing else
    assert [t.target for t in h.run.transitions] == [t.target for t in direct.transitions]
    assert [t.target for t in h.run.transitions] == [State.PRETENSION, State.ACTIVE]
    assert h.run.transitions[1].t_s == pytest.approx(direct.transitions[1].t_s, abs=TICK_S)
    assert h.stats["read_errors"] == h.stats["write_errors"] == 0
    assert h.stats["malformed"] == h.stats["implausible"] == h.stats["unknown"] == 0
    assert h.stats["emulated"]["rpdos_bad"] == 0
    _check_record(h.run)


@pytest.mark.parametrize("law", LAWS)
def test_table4_through_the_bus_reduces_the_swing(law: str) -> None:
    base = _open("table4-5deg", TABLE4_S)
    m = _metrics(_hil_sync(law, "table4-5deg", TABLE4_S).run)
    for axis in ("x", "y"):
        key = f"theta_{axis}_pp_deg"
        print(f"{law}: {key} {m[key]:.3f} vs open loop {base[key]:.3f}")
        assert m[key] < 0.5 * base[key]
    print(f"{law}: swing space {m['swing_space_cm2']:.3f} vs {base['swing_space_cm2']:.1f} cm2")
    assert m["swing_space_cm2"] < 0.2 * base["swing_space_cm2"]


@pytest.mark.parametrize("law", LAWS)
def test_table4_through_the_bus_keeps_tensions_and_commands_within_limits(law: str) -> None:
    h = _hil_sync(law, "table4-5deg", TABLE4_S)
    states = _states(h.run)
    assert (states == int(State.ACTIVE)).sum() > 0.95 * len(states)
    print(f"{law}:")
    _check_true_tensions_while_active(h.run)
    _check_commands(h)
    assert h.run.controller.counts["nonfinite"] == 0


# --- crane operations ----------------------------------------------------------------------------


@pytest.mark.parametrize("law", LAWS)
def test_hoist_and_slew_through_the_bus_stays_active(law: str) -> None:
    h = _hil_sync(law, "hoist-and-slew", HOIST_S)
    run = h.run
    print(f"{law}: hoist-and-slew {HOIST_S:g} s, HIL {h.wall_s:.1f} s wall; {_describe(run)}")
    states = _states(run)
    assert run.ticks[-1, 0] == pytest.approx(HOIST_S)
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE], _describe(run)
    k_active = int(np.argmax(states == int(State.ACTIVE)))
    assert k_active > 0 and set(states[k_active:]) == {int(State.ACTIVE)}
    assert run.controller.supervisor.counts["fault"] == 0
    # the crane really moved through the bus (encoder node) while the law ran
    rec = run.record
    assert np.ptp(rec[:, IX["H_m"]]) == pytest.approx(0.3, abs=1e-6)
    assert np.degrees(np.ptp(rec[:, IX["slew_rad"]])) == pytest.approx(30.0, abs=1e-6)
    assert np.degrees(np.ptp(rec[:, IX["luff_rad"]])) == pytest.approx(10.0, abs=1e-6)
    _check_true_tensions_while_active(run)
    _check_commands(h)
    _compare(_metrics(run), _metrics(_direct(law, "hoist-and-slew", HOIST_S)))
    _check_record(run)


# --- wall-clock pacing ---------------------------------------------------------------------------


def _skip_if_starved(h: HilRun) -> None:
    """A realtime run on a machine too busy to keep the 200 Hz grid ends, rightly, in FAULT on
    stale data; that says nothing about the transport, so the test is skipped, loudly."""
    run = h.run
    stale = [t for t in run.transitions if "stale" in t.cause]
    late = run.loop.skipped_cycles + h.stats["emulated"]["late_episodes"]
    if stale and late:
        pytest.skip(
            f"machine too loaded for a realtime run: {run.loop.skipped_cycles} cycles skipped, "
            f"{h.stats['emulated']['late_episodes']} late physics episodes; {_describe(run)}"
        )


def test_realtime_run_reaches_active_and_reduces_the_swing() -> None:
    """The physics in its own thread on the wall clock, the loop on the monotonic clock (as on
    the rig): ACTIVE after the pretension ramp, and the swing far below the open-loop crane."""
    law = "hold"
    h = _hil(law, _scenario("table4-5deg", REALTIME_S), clocking="realtime")
    run = h.run
    loop = run.loop
    print(
        f"realtime {law} {REALTIME_S:g} s: {h.wall_s:.2f} s wall, {len(run.ticks)} ticks, "
        f"overruns {loop.overruns}, skipped {loop.skipped_cycles}, "
        f"latency p99 {1e3 * loop.stats().latency_p99_s:.3f} ms; {h.stats['emulated']}; "
        f"{_describe(run)}"
    )
    assert h.wall_s >= REALTIME_S  # paced by the wall clock, not faster
    _skip_if_starved(h)
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE], _describe(run)
    t0 = run.ticks[0, 0]
    t_active = run.transitions[1].t_s - t0
    # pretension ramp plus a few ticks for the first samples to arrive
    assert t_active <= C.pretension_ramp_s + 5 * TICK_S
    states = _states(run)
    k_active = int(np.argmax(states == int(State.ACTIVE)))
    assert set(states[k_active:]) == {int(State.ACTIVE)}
    m = _metrics(run)
    base = _open("table4-5deg", REALTIME_S)
    for key in ("theta_x_pp_deg", "theta_y_pp_deg"):
        print(f"  {key} {m[key]:.3f} vs open loop {base[key]:.3f}")
        assert m[key] < 0.5 * base[key]
    print(f"  swing space {m['swing_space_cm2']:.3f} vs {base['swing_space_cm2']:.1f} cm2")
    assert m["swing_space_cm2"] < 0.2 * base["swing_space_cm2"]
    # true tensions: plant time runs from the rig's start, a few ms before the loop's first
    # tick, so take the record from the ACTIVE transition (plus one tick) on
    rec = run.record
    after = rec[:, 0] >= t_active + TICK_S
    tensions = rec[after][:, T_COLS]
    print(f"  true tensions after ACTIVE {tensions.min():.2f}..{tensions.max():.2f} N")
    assert rec[-1, 0] == pytest.approx(REALTIME_S)
    assert tensions.min() > 0.0
    assert tensions.max() <= LIM.t_max_n
    _check_commands(h)
    assert h.stats["read_errors"] == h.stats["write_errors"] == 0
    _check_record(run)
