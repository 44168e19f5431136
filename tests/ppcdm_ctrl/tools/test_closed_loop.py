"""The real loop and controller against the software rig (ppcdm_ctrl/tools/offline.py): swing
reduction against the open-loop crane, true tensions while ACTIVE, crane operations, and the
supervisor's response to the plant's fault injection, with bounds in ticks derived from the
rig's limits."""

from __future__ import annotations

import functools
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hal.registry import backend_class
from hal.types import DriveMode, SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.supervisor import RECOVER_S, State
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.runtime.clock import SimulatedClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, ClosedLoopRun, run_closed_loop
from sim_plant.metrics import compute_metrics
from sim_plant.observe import TRUTH_INDEX
from sim_plant.run import run_scenario
from sim_plant.scenario import Scenario, load_scenario

RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")
C = RIG.controller
LIM = C.limits
RATE_HZ = C.rate_hz
TICK_S = 1.0 / RATE_HZ
SWING = RIG.sensors.swing_angle
LOAD = RIG.sensors.load_cell
LAWS = ("acat", "hold")
IX = TRUTH_INDEX
T_COLS = [IX["T1_N"], IX["T2_N"], IX["T3_N"]]
STATE_COL = TICK_COLUMNS.index("state")
EST_X_COL = TICK_COLUMNS.index("theta_x_est_rad")
FAULT_AT_S = 3.0
FAULT_RUN_S = 6.0


def _scenario(name: str, duration_s: float, faults: tuple = ()) -> Scenario:
    data = load_scenario(name).model_dump()
    data.update(duration_s=duration_s, faults=[dict(f) for f in faults])
    return Scenario.model_validate(data)


def _key(faults: list[dict]) -> str:
    return json.dumps(faults, sort_keys=True)


@functools.cache
def _closed(law: str, name: str, duration_s: float, faults_json: str = "[]") -> ClosedLoopRun:
    return run_closed_loop(RIG, _scenario(name, duration_s, tuple(json.loads(faults_json))), law)


@functools.cache
def _open(name: str, duration_s: float) -> dict:
    return run_scenario(RIG, _scenario(name, duration_s)).metrics


def _metrics(run: ClosedLoopRun) -> dict:
    return compute_metrics(run.record, RIG.weight_n, True)


def _states(run: ClosedLoopRun) -> np.ndarray:
    return run.ticks[:, STATE_COL].astype(int)


def _truth_at_ticks(run: ClosedLoopRun) -> np.ndarray:
    """Plant record rows at the tick times (the record has one row per physics step)."""
    dt = run.record[1, 0] - run.record[0, 0]
    idx = np.round(run.ticks[:, 0] / dt).astype(int)
    assert np.allclose(run.record[idx, 0], run.ticks[:, 0], atol=1e-9)
    return run.record[idx]


def _first_tick(run: ClosedLoopRun, t_s: float) -> int:
    """Index of the first tick at or after t_s."""
    return int(np.searchsorted(run.ticks[:, 0], t_s - 1e-9))


def _ticks_until(run: ClosedLoopRun, state: State, after_s: float) -> int:
    """Ticks from the first tick at/after *after_s* to the first tick in *state* (from then)."""
    k0 = _first_tick(run, after_s)
    hits = np.nonzero(_states(run)[k0:] == int(state))[0]
    assert hits.size, f"never {state.name} after {after_s} s: {_describe(run)}"
    return int(hits[0])


def _describe(run: ClosedLoopRun) -> str:
    return "; ".join(
        f"{t.t_s:.3f} {t.source.name}->{t.target.name}: {t.cause}" for t in run.transitions
    )


def _check_record(run: ClosedLoopRun) -> None:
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
    np.testing.assert_array_equal(_states(run), expected)


# --- swing reduction and tensions (table4-5deg, 20 s) --------------------------------------------

TABLE4_S = 20.0


@pytest.mark.parametrize("law", LAWS)
def test_swing_is_reduced_against_the_open_loop_crane(law: str) -> None:
    base = _open("table4-5deg", TABLE4_S)
    run = _closed(law, "table4-5deg", TABLE4_S)
    m = _metrics(run)
    for axis in ("x", "y"):
        assert m[f"theta_{axis}_pp_deg"] < 0.5 * base[f"theta_{axis}_pp_deg"], (m, base)
    assert m["swing_space_cm2"] < 0.2 * base["swing_space_cm2"]
    assert set(_states(run)[_first_tick(run, 1.0) :]) == {int(State.ACTIVE)}
    _check_record(run)


@pytest.mark.parametrize("law", LAWS)
def test_true_tensions_while_active_are_taut_and_within_t_max(law: str) -> None:
    run = _closed(law, "table4-5deg", TABLE4_S)
    active = _states(run) == int(State.ACTIVE)
    assert active.sum() > 0.9 * len(active)
    tensions = _truth_at_ticks(run)[:, T_COLS][active]
    assert tensions.min() > 0.0
    assert tensions.max() <= LIM.t_max_n
    assert run.controller.counts["nonfinite"] == 0


def test_hold_beats_acat_on_swing_space() -> None:
    hold = _metrics(_closed("hold", "table4-5deg", TABLE4_S))
    acat = _metrics(_closed("acat", "table4-5deg", TABLE4_S))
    assert hold["swing_space_cm2"] < acat["swing_space_cm2"]


# --- crane operations (hoist-and-slew, the whole scenario) --------------------------------------


@pytest.mark.parametrize("law", LAWS)
def test_hoist_and_slew_stays_active_and_reduces_the_swing(law: str) -> None:
    duration = load_scenario("hoist-and-slew").duration_s
    base = _open("hoist-and-slew", duration)
    run = _closed(law, "hoist-and-slew", duration)
    states = _states(run)
    assert run.ticks[-1, 0] == pytest.approx(duration)
    k_active = int(np.argmax(states == int(State.ACTIVE)))
    assert k_active > 0 and set(states[k_active:]) == {int(State.ACTIVE)}, _describe(run)
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE]
    assert run.controller.supervisor.counts["fault"] == 0
    m = _metrics(run)
    for axis in ("x", "y"):
        assert m[f"theta_{axis}_pp_deg"] < 0.5 * base[f"theta_{axis}_pp_deg"], (m, base)
    assert m["swing_space_cm2"] < 0.5 * base["swing_space_cm2"]
    tensions = _truth_at_ticks(run)[k_active:, T_COLS]
    assert tensions.min() > 0.0
    assert tensions.max() <= LIM.t_max_n
    # the crane really moved: H, slew and luff in the truth record
    rec = run.record
    assert np.ptp(rec[:, IX["H_m"]]) == pytest.approx(0.3, abs=1e-6)
    assert np.degrees(np.ptp(rec[:, IX["slew_rad"]])) == pytest.approx(30.0, abs=1e-6)
    assert np.degrees(np.ptp(rec[:, IX["luff_rad"]])) == pytest.approx(10.0, abs=1e-6)
    _check_record(run)


# --- fault injection ---------------------------------------------------------------------------


def _fault(sensor: str, kind: str, duration_s: float = 0.0, magnitude: float = 0.0) -> str:
    f = {"sensor": sensor, "kind": kind, "start_s": FAULT_AT_S, "duration_s": duration_s}
    if magnitude:
        f["magnitude"] = magnitude
    return _key([f])


# Bounds in ticks after the first tick at/after the fault start. The last good sample was taken
# within one sample period before the start; it is stale once older than stale_after_s.
STALE_TICKS_MAX = math.ceil(LIM.stale_after_s * RATE_HZ - 1e-9) + 1
STALE_TICKS_MIN = math.floor((LIM.stale_after_s - 1.0 / SWING.rate_hz) * RATE_HZ)
# A frozen value is detected at the first sample more than freeze_after_s after the last
# change (<= one sample period before the start), once it arrives (delay) at the next tick.
FREEZE_TICKS_MAX = (
    math.ceil((LIM.freeze_after_s + 1.0 / SWING.rate_hz + SWING.delay_s) * RATE_HZ) + 1
)
FREEZE_TICKS_MIN = math.floor((LIM.freeze_after_s - 1.0 / SWING.rate_hz) * RATE_HZ)


@pytest.mark.parametrize("law", LAWS)
def test_swing_dropout_holds_within_the_stale_bound(law: str) -> None:
    run = _closed(law, "table4-5deg", FAULT_RUN_S, _fault("swing_angle", "dropout", 0.5))
    n = _ticks_until(run, State.HOLD, FAULT_AT_S)
    print(
        f"{law}: swing dropout -> HOLD after {n} ticks, bounds {STALE_TICKS_MIN}..{STALE_TICKS_MAX}"
    )
    assert STALE_TICKS_MIN <= n <= STALE_TICKS_MAX
    k0 = _first_tick(run, FAULT_AT_S)
    assert set(_states(run)[_first_tick(run, 1.0) : k0 + n]) == {int(State.ACTIVE)}
    hold = next(t for t in run.transitions if t.target == State.HOLD)
    assert hold.source == State.ACTIVE
    assert hold.cause.startswith("swing-angle sensor stale")
    _check_record(run)


@pytest.mark.parametrize(
    ("law", "kind"),
    [
        ("acat", "dropout"),
        ("hold", "dropout"),
        ("acat", "freeze"),
        ("hold", "freeze"),
    ],
)
def test_swing_fault_recovers_to_active_after_it_ends(law: str, kind: str) -> None:
    """Still ship (free-swing): HOLD during the fault, ACTIVE again RECOVER_S after clean samples
    are back, and nothing else happens."""
    length = 0.5 if kind == "dropout" else 1.0
    run = _closed(law, "free-swing", FAULT_RUN_S, _fault("swing_angle", kind, length))
    targets = [t.target for t in run.transitions]
    assert targets == [State.PRETENSION, State.ACTIVE, State.HOLD, State.ACTIVE], _describe(run)
    t_end = FAULT_AT_S + length
    n = _ticks_until(run, State.ACTIVE, t_end)
    # first clean sample taken within one sample period of the end, readable after the delay,
    # judged at the next tick; then RECOVER_S of clean data
    bound = math.ceil((1.0 / SWING.rate_hz + SWING.delay_s + RECOVER_S) * RATE_HZ) + 2
    low = round(RECOVER_S * RATE_HZ) - 1
    print(f"{law}: swing {kind} end -> ACTIVE after {n} ticks, bounds {low}..{bound}")
    assert low <= n <= bound
    assert run.transitions[-1].cause == "swing data trustworthy again"
    _check_record(run)


@pytest.mark.parametrize("law", LAWS)
def test_swing_dropout_in_a_rolling_sea_recovers_to_active(law: str) -> None:
    run = _closed(law, "table4-5deg", FAULT_RUN_S, _fault("swing_angle", "dropout", 0.5))
    assert run.controller.supervisor.counts["fault"] == 0, _describe(run)
    assert run.transitions[-1].target == State.ACTIVE, _describe(run)


@pytest.mark.parametrize("law", LAWS)
def test_swing_freeze_holds_within_freeze_after_s(law: str) -> None:
    run = _closed(law, "table4-5deg", FAULT_RUN_S, _fault("swing_angle", "freeze", 1.0))
    n = _ticks_until(run, State.HOLD, FAULT_AT_S)
    print(f"{law}: freeze -> HOLD after {n} ticks, bounds {FREEZE_TICKS_MIN}..{FREEZE_TICKS_MAX}")
    assert FREEZE_TICKS_MIN <= n <= FREEZE_TICKS_MAX
    hold = next(t for t in run.transitions if t.target == State.HOLD)
    assert hold.source == State.ACTIVE
    assert hold.cause.startswith("swing-angle sensor frozen")
    _check_record(run)


@pytest.mark.parametrize("law", LAWS)
def test_swing_spike_is_rejected_and_the_law_stays_active(law: str) -> None:
    spike_deg = 20.0
    run = _closed(
        law, "table4-5deg", FAULT_RUN_S, _fault("swing_angle", "spike", magnitude=spike_deg)
    )
    est = run.controller.estimator
    print(f"{law}: spike {spike_deg} deg -> rejected {est.rejected}, relocks {est.relocks}")
    assert est.rejected >= 1
    assert est.relocks == 0
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE], _describe(run)
    # the estimate near the spike stays with the true angle
    k0 = _first_tick(run, FAULT_AT_S)
    window = slice(k0, k0 + round(0.2 * RATE_HZ))
    err = np.abs(run.ticks[window, EST_X_COL] - _truth_at_ticks(run)[window, IX["theta_x_rad"]])
    assert np.degrees(err.max()) < 0.5


# after SAFE the record must show the cables taut for this long
SAFE_TAUT_S = 2.0


@pytest.mark.parametrize("law", LAWS)
def test_load_cell_dropout_faults_then_safe_and_the_cables_stay_taut(law: str) -> None:
    run = _closed(law, "table4-5deg", FAULT_RUN_S, _fault("load_cell", "dropout", 0.5))
    n_fault = _ticks_until(run, State.FAULT, FAULT_AT_S)
    n_safe = _ticks_until(run, State.SAFE, FAULT_AT_S)
    bound = math.ceil(LIM.stale_after_s * RATE_HZ - 1e-9) + 1
    print(
        f"{law}: load-cell dropout -> FAULT after {n_fault} ticks (bound {bound}), "
        f"SAFE after {n_safe} ticks (bound {bound + 1})"
    )
    assert n_fault <= bound
    assert n_safe == n_fault + 1
    fault, safe = (t for t in run.transitions if t.target in (State.FAULT, State.SAFE))
    assert fault.source == State.ACTIVE
    assert fault.cause.startswith("load cells stale")
    assert safe.cause == f"safe state after: {fault.cause}"
    assert run.transitions[-1] is safe  # latched, even after the load cells return
    # SAFE: constant torque r T_pre, no load cell in the loop, and the cables stay taut
    cmd = run.controller.command
    assert cmd.mode == DriveMode.TORQUE
    assert list(cmd.torque_n_m) == [RIG.winch.drum_radius_m * LIM.t_pre_n] * 3
    t = run.record[:, 0]
    after = (t >= safe.t_s) & (t <= safe.t_s + SAFE_TAUT_S)
    assert t[after][-1] == pytest.approx(safe.t_s + SAFE_TAUT_S, abs=1e-3)
    tensions = run.record[after][:, T_COLS]
    t_lo, t_hi = tensions.min(), tensions.max()
    print(f"{law}: true tensions {SAFE_TAUT_S} s after SAFE: {t_lo:.1f}..{t_hi:.1f} N")
    assert tensions.min() > 0.0
    _check_record(run)


@pytest.mark.parametrize("law", LAWS)
def test_drive_fault_goes_safe_with_the_cause(law: str) -> None:
    """My own loop, as run_closed_loop's tick, with the drives reporting a fault mid-run."""
    scenario = _scenario("table4-5deg", FAULT_RUN_S)
    backend = backend_class("sim-direct")(RIG, scenario)
    backend.configure()
    backend.activate()
    controller = Controller(RIG, law, base_z_m=scenario.base_height_m)
    snap = SensorSnapshot()
    n_ticks = int(scenario.duration_s * RATE_HZ + 1e-9) + 1
    log: list[tuple[float, int, list[float]]] = []

    def tick(now: float, dt: float) -> bool:
        if now >= FAULT_AT_S - 1e-9:
            backend.drives_ok = False
            backend.drive_fault = "winch 2: following error"
        backend.read(now, snap)
        if not log:
            controller.start(now)
        cmd = controller.tick(now, dt, snap)
        backend.write(now, cmd)
        log.append((now, int(controller.supervisor.state), list(cmd.torque_n_m)))
        return len(log) < n_ticks

    FixedRateLoop(TICK_S, SimulatedClock(), tick).run()
    assert backend.read_errors == backend.write_errors == 0
    times = np.array([row[0] for row in log])
    states = np.array([row[1] for row in log])
    k0 = int(np.searchsorted(times, FAULT_AT_S - 1e-9))
    assert set(states[round(1.0 * RATE_HZ) : k0]) == {int(State.ACTIVE)}
    n_fault = int(np.argmax(states[k0:] == int(State.FAULT)))
    n_safe = int(np.argmax(states[k0:] == int(State.SAFE)))
    print(f"{law}: drive fault -> FAULT after {n_fault} ticks (0), SAFE after {n_safe} (bound 1)")
    assert states[k0 + n_fault] == int(State.FAULT) and n_fault == 0
    assert n_safe == 1
    assert set(states[k0 + n_safe :]) == {int(State.SAFE)}
    trs = list(controller.supervisor.transitions)
    assert [(t.source, t.target) for t in trs[-2:]] == [
        (State.ACTIVE, State.FAULT),
        (State.FAULT, State.SAFE),
    ]
    assert trs[-2].cause == "drive fault: winch 2: following error"
    assert trs[-1].cause == "safe state after: drive fault: winch 2: following error"
    tau = RIG.winch.drum_radius_m * LIM.t_pre_n
    for _, _, torques in log[k0:]:
        assert torques == [tau, tau, tau]
