"""The real loop and controller against the software rig on every backend: the direct backend
(ppcdm_ctrl/tools/offline.py) and the CAN backend with the CANopen master against the emulated
rig on python-can's virtual bus (ppcdm_ctrl/tools/hil.py, lockstep; the ``hil`` tier).

One suite for both: swing reduction bounded at each law's own measured level, true tensions
and commands while ACTIVE, crane operations, and, through the bus, the same figures as the
direct backend and one wall-clock-paced run. The supervisor's response to the plant's sensor
faults runs on the direct backend (the same faults through the bus, and the bus's own faults,
are tests/hil/test_hil_faults.py), with bounds in ticks derived from the rig's limits.

Default tier: the direct cases. ``-m hil``: the CAN cases.
"""

from __future__ import annotations

import json
import math
from typing import NamedTuple

import numpy as np
import pytest
from closed_loop_harness import (
    TARGET_COLS,
    BackendRun,
    check_record,
    describe,
    first_fault_cause,
    first_tick,
    metrics,
    run_backend,
    states,
    truth_at_ticks,
)
from loop_timing import LoopFigures, skip_if_starved
from shipped_config import make_scenario

from hal.registry import backend_class
from hal.types import DriveMode
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.supervisor import RECOVER_S, State
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.runtime.clock import SimulatedClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, ClosedLoopRun
from sim_plant.observe import TRUTH_INDEX
from sim_plant.run import run_scenario

BACKENDS = ["direct", pytest.param("can", marks=pytest.mark.hil)]
LAWS = ("acat", "hold")
IX = TRUTH_INDEX
T_COLS = [IX["T1_N"], IX["T2_N"], IX["T3_N"]]
EST_X_COL = TICK_COLUMNS.index("theta_x_est_rad")
TABLE4 = ("table4-5deg", 20.0)
HOIST = ("hoist-and-slew", 60.0)  # the whole scenario: hoist, slew, luff and back
SCENARIOS = {"table4-5deg": TABLE4, "hoist-and-slew": HOIST}
FAULT_AT_S = 3.0
FAULT_RUN_S = 6.0
REALTIME_S = 5.0


# --- each law's level, per scenario ----------------------------------------------------------
class Level(NamedTuple):
    """A swing metric's closed-loop figure as measured on each backend, and its bound."""

    direct: float
    can: float
    bound: float


# Measured with the shipped config/rig.yaml (with the slack guard on since it became the
# default the figures moved by up to 16 %: hold's table4-5deg swing space 0.059 -> 0.069 cm^2,
# its floor headroom; ACAT's hoist-and-slew theta_y 4.63 -> 5.11 deg, where the guarded lift
# limit binds; docs/control.md "Slack margins"; the bounds are the earlier ones) by running
# each case of this suite and printing its
# metrics (``.venv/bin/python -m pytest -s -m 'hil or not hil' tests/ppcdm_ctrl/tools/
# test_closed_loop.py -k reduced``: the test prints measured/bound per metric). The bound is the
# larger of the two figures times a stated margin: 1.5x for acat (its swing is degrees, set by
# its gain; the backends differ by < 0.5 %), 2.5x for hold (its swing is a few hundredths of a
# degree - 0.1 deg is 100 counts of the inclinometer - set by the start-up transient, and the
# backends differ by up to 1.7 %). So a law that loses its own level fails, not only one that
# falls to the other's: with hold's feed-forward off (controller.hold.feedforward: false) the
# table4-5deg swing space is 18.7 cm^2 against 0.059, theta p-p 2.8 deg against 0.10 / 0.26.
# Open loop, the same scenarios: table4-5deg 20 s theta p-p 17.48 / 17.62 deg, swing space
# 722.7 cm^2; hoist-and-slew 60 s 14.27 / 13.65 deg, 2629.9 cm^2.
LEVELS: dict[tuple[str, str], dict[str, Level]] = {
    ("table4-5deg", "acat"): {
        "theta_x_pp_deg": Level(4.937, 4.931, 7.4),
        "theta_y_pp_deg": Level(4.960, 4.957, 7.6),
        "swing_space_cm2": Level(58.49, 58.38, 89.0),
    },
    ("table4-5deg", "hold"): {
        "theta_x_pp_deg": Level(0.1066, 0.1061, 0.25),
        "theta_y_pp_deg": Level(0.2684, 0.2695, 0.65),
        "swing_space_cm2": Level(0.0685, 0.0684, 0.16),
    },
    ("hoist-and-slew", "acat"): {
        "theta_x_pp_deg": Level(4.848, 4.858, 6.9),
        "theta_y_pp_deg": Level(5.114, 5.110, 7.0),
        "swing_space_cm2": Level(1099.9, 1100.9, 1630.0),
    },
    ("hoist-and-slew", "hold"): {
        "theta_x_pp_deg": Level(1.910, 1.912, 4.8),
        "theta_y_pp_deg": Level(1.185, 1.207, 3.0),
        "swing_space_cm2": Level(744.6, 743.0, 1840.0),
    },
}

# Through the bus against direct (same scenario and seed), every swing metric: largest relative
# difference measured 1.7 % (hold, table4-5deg 20 s, theta_y p-p 0.2595 vs 0.2553 deg; hoist-
# and-slew hold 1.0 %, acat < 0.2 % everywhere). The transports differ only in what the bus
# adds: the profile's quantisation (angles 0.001 deg, load cells 0.05 N, torque 9 mN m) and the
# one-SYNC age of every sample. REL_TOL = 3 % (1.8x the measured 1.7 %) would still catch a lost
# or late sample (tens of percent); for the tiny hold angles the inclinometer's resolution is
# an absolute floor. The README states the same 3 %. With the slack guard on (the default
# since): largest difference 1.9 % (hold, hoist-and-slew, theta_y p-p 1.207 vs 1.185 deg).
REL_TOL = 0.03
COMPARED = ("theta_x_pp_deg", "theta_y_pp_deg", "theta_x_rms_deg", "theta_y_rms_deg")


# --- runs, shared by the tests of this module -------------------------------------------------
class Runs:
    """Every run of this module, each computed once (the runs are deterministic)."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self._closed: dict[tuple, BackendRun] = {}
        self._open: dict[tuple, dict] = {}

    def closed(
        self, backend: str, law: str, name: str, duration_s: float, faults: str = "[]"
    ) -> BackendRun:
        key = (backend, law, name, duration_s, faults)
        if key not in self._closed:
            sc = make_scenario(name, duration_s, json.loads(faults))
            self._closed[key] = run_backend(backend, self.rig, sc, law)
        return self._closed[key]

    def open(self, name: str, duration_s: float) -> dict:
        key = (name, duration_s)
        if key not in self._open:
            self._open[key] = run_scenario(self.rig, make_scenario(name, duration_s)).metrics
        return self._open[key]


@pytest.fixture(scope="module")
def runs(rig: Rig) -> Runs:
    """The module's runs of the shipped rig."""
    return Runs(rig)


def _check_levels(m: dict, base: dict, name: str, law: str, backend: str) -> None:
    for key, level in LEVELS[(name, law)].items():
        measured = getattr(level, backend)
        print(
            f"{backend} {law} {name}: {key} {m[key]:.4g} (measured {measured:g}, bound "
            f"{level.bound:g}, open loop {base[key]:.4g})"
        )
        assert m[key] < level.bound, (key, m[key], level)
        assert level.bound < base[key]  # the bound itself is a reduction


def _check_commands(rig, h: BackendRun, upto: int | None = None) -> None:
    """Ticks [0, upto): tension targets > 0 and <= t_max, within [t_min, t_max] while ACTIVE;
    through the bus also what the loop wrote: torque mode, drum torques in [0, r t_max]."""
    lim = rig.controller.limits
    sl = slice(0, upto)
    targets = h.run.ticks[sl][:, TARGET_COLS]
    active = states(h.run)[sl] == int(State.ACTIVE)
    print(
        f"  targets {targets.min():.2f}..{targets.max():.2f} N (ACTIVE "
        f"{targets[active].min():.2f}..{targets[active].max():.2f}, bounds "
        f"{lim.t_min_n:g}..{lim.t_max_n:g})"
    )
    assert targets.min() > 0.0
    assert targets.max() <= lim.t_max_n
    assert targets[active].min() >= lim.t_min_n - 1e-9
    if h.torques is not None:
        tau_max = rig.winch.drum_radius_m * lim.t_max_n  # pulls t_max on a cable
        tau = h.torques[sl]
        print(f"  commanded torque {tau.min():.3f}..{tau.max():.3f} N m (0..{tau_max:.2f})")
        assert set(h.modes[sl]) == {DriveMode.TORQUE}
        assert tau.min() >= 0.0
        assert tau.max() <= tau_max


def _check_true_tensions(rig, run: ClosedLoopRun, from_tick: int = 0) -> None:
    """True cable tensions taut and within t_max on every ACTIVE tick from *from_tick*."""
    active = states(run) == int(State.ACTIVE)
    active[:from_tick] = False
    tensions = truth_at_ticks(run)[:, T_COLS][active]
    print(f"  true tensions while ACTIVE {tensions.min():.2f}..{tensions.max():.2f} N")
    assert tensions.min() > 0.0
    assert tensions.max() <= rig.controller.limits.t_max_n


def _check_transport(h: BackendRun) -> None:
    """Through the bus: no read/write error, no bad frame either way."""
    if h.backend == "can":
        assert h.stats["read_errors"] == h.stats["write_errors"] == 0, h.stats
        assert h.stats["malformed"] == h.stats["implausible"] == h.stats["unknown"] == 0
        assert h.stats["emulated"]["rpdos_bad"] == 0


# --- swing reduction, tensions and commands (table4-5deg, 20 s) --------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("law", LAWS)
def test_swing_is_reduced_to_the_laws_own_level(runs: Runs, law: str, backend: str) -> None:
    name, duration = TABLE4
    h = runs.closed(backend, law, name, duration)
    run = h.run
    print(f"{backend} {law}: {name} {duration:g} s, {h.wall_s:.1f} s wall; {h.stats}")
    _check_levels(metrics(runs.rig, run), runs.open(name, duration), name, law, backend)
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE], describe(run)
    assert set(states(run)[first_tick(run, 1.0) :]) == {int(State.ACTIVE)}
    _check_transport(h)
    check_record(run)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("law", LAWS)
def test_true_tensions_and_commands_while_active_are_within_limits(
    runs: Runs, law: str, backend: str
) -> None:
    h = runs.closed(backend, law, *TABLE4)
    active = states(h.run) == int(State.ACTIVE)
    assert active.sum() > 0.95 * len(active)
    print(f"{backend} {law}:")
    _check_true_tensions(runs.rig, h.run)
    _check_commands(runs.rig, h)
    assert h.run.controller.counts["nonfinite"] == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_hold_beats_acat_on_swing_space(runs: Runs, backend: str) -> None:
    hold = metrics(runs.rig, runs.closed(backend, "hold", *TABLE4).run)
    acat = metrics(runs.rig, runs.closed(backend, "acat", *TABLE4).run)
    assert hold["swing_space_cm2"] < acat["swing_space_cm2"]


# --- crane operations (hoist-and-slew, the whole scenario) --------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("law", LAWS)
def test_hoist_and_slew_stays_active_at_the_laws_own_level(
    runs: Runs, law: str, backend: str
) -> None:
    name, duration = HOIST
    h = runs.closed(backend, law, name, duration)
    run = h.run
    print(f"{backend} {law}: {name} {duration:g} s, {h.wall_s:.1f} s wall; {describe(run)}")
    st = states(run)
    assert run.ticks[-1, 0] == pytest.approx(duration)
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE], describe(run)
    k_active = int(np.argmax(st == int(State.ACTIVE)))
    assert k_active > 0 and set(st[k_active:]) == {int(State.ACTIVE)}
    assert run.controller.supervisor.counts["fault"] == 0
    _check_levels(metrics(runs.rig, run), runs.open(name, duration), name, law, backend)
    _check_true_tensions(runs.rig, run, k_active)
    _check_commands(runs.rig, h)
    # the crane really moved (through the bus: the encoder node) while the law ran
    rec = run.record
    assert np.ptp(rec[:, IX["H_m"]]) == pytest.approx(0.3, abs=1e-6)
    assert np.degrees(np.ptp(rec[:, IX["slew_rad"]])) == pytest.approx(30.0, abs=1e-6)
    assert np.degrees(np.ptp(rec[:, IX["luff_rad"]])) == pytest.approx(10.0, abs=1e-6)
    _check_transport(h)
    check_record(run)


# --- through the bus, against the direct backend ------------------------------------------------


@pytest.mark.hil
@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("law", LAWS)
def test_through_the_bus_matches_the_direct_backend(runs: Runs, law: str, name: str) -> None:
    duration = SCENARIOS[name][1]
    can = runs.closed("can", law, name, duration)
    direct = runs.closed("direct", law, name, duration)
    a, b = metrics(runs.rig, can.run), metrics(runs.rig, direct.run)
    floors = dict.fromkeys(COMPARED, runs.rig.sensors.swing_angle.resolution)
    floors["swing_space_cm2"] = 0.0
    for key, floor in floors.items():
        tol = max(REL_TOL * abs(b[key]), floor)
        print(
            f"{law} {name}: {key} CAN {a[key]:.4f}, direct {b[key]:.4f}, "
            f"{100 * (a[key] / b[key] - 1):+.2f} % (tol {tol:.4f})"
        )
        assert abs(a[key] - b[key]) <= tol, (key, a[key], b[key])
    # the same start-up: PRETENSION, then ACTIVE on the same tick, and nothing else
    assert [t.target for t in can.run.transitions] == [t.target for t in direct.run.transitions]
    tick_s = 1.0 / runs.rig.controller.rate_hz
    assert can.run.transitions[1].t_s == pytest.approx(direct.run.transitions[1].t_s, abs=tick_s)


# --- wall-clock pacing through the bus ----------------------------------------------------------

# Hold on table4-5deg, 5 s, physics in its own thread on the wall clock. Measured (this test's
# print, ``-m hil -s -k realtime``) at load average 16-17 on 2 CPUs, two runs with 11 and 12 %
# of the cycles skipped: theta p-p 0.153-0.176 / 0.255-0.327 deg, swing space 0.093-0.137 cm^2
# (lockstep: 0.097 / 0.25 deg, 0.058 cm^2). The bound is 3x the worse loaded figure: skipped
# cycles degrade the hold without failing it. A run that failed on a timing cause with >= 5 %
# of its cycles skipped is skipped by the vcan tier's rule (loop_timing.skip_if_starved),
# never on one late cycle.
REALTIME_BOUNDS = {"theta_x_pp_deg": 0.55, "theta_y_pp_deg": 1.0, "swing_space_cm2": 0.42}


@pytest.mark.hil
def test_realtime_run_reaches_active_and_holds_the_swing(runs: Runs) -> None:
    """The physics in its own thread on the wall clock, the loop on the monotonic clock (as on
    the rig): ACTIVE after the pretension ramp, and the swing at hold's level.

    The physics stops after REALTIME_S of wall time, the loop after its fixed number of ticks:
    a loop that skipped cycles runs past the physics' end on frozen data (and rightly goes to
    HOLD on a frozen angle), so the run is judged up to REALTIME_S from its first tick."""
    rig, law = runs.rig, "hold"
    h = run_backend("can", rig, make_scenario("table4-5deg", REALTIME_S), law, "realtime")
    run = h.run
    figures = LoopFigures.of_loop(run.loop)
    print(
        f"realtime {law} {REALTIME_S:g} s: {h.wall_s:.2f} s wall, {figures.describe()}; "
        f"{h.stats['emulated']}; {describe(run)}"
    )
    assert h.wall_s >= REALTIME_S  # paced by the wall clock, not faster
    t0 = run.ticks[0, 0]
    skip_if_starved(figures, first_fault_cause(run, REALTIME_S), describe(run))
    in_time = [t for t in run.transitions if t.t_s - t0 <= REALTIME_S]
    assert [t.target for t in in_time] == [State.PRETENSION, State.ACTIVE], describe(run)
    t_active = in_time[1].t_s - t0
    tick_s = 1.0 / rig.controller.rate_hz
    # the pretension ramp, a few ticks for the first samples to arrive, and what the loop skipped
    bound = rig.controller.pretension_ramp_s + 5 * tick_s + figures.skipped_cycles * tick_s
    assert t_active <= bound, (t_active, bound)
    n_in = int(np.searchsorted(run.ticks[:, 0] - t0, REALTIME_S, side="right"))
    st = states(run)[:n_in]
    k_active = int(np.argmax(st == int(State.ACTIVE)))
    assert set(st[k_active:]) == {int(State.ACTIVE)}
    m = metrics(rig, run)
    for key, limit in REALTIME_BOUNDS.items():
        print(f"  {key} {m[key]:.4f} (bound {limit:g})")
        assert m[key] < limit, (key, m[key])
    # true tensions: plant time runs from the rig's start, a few ms before the loop's first
    # tick, so take the record from the ACTIVE transition (plus one tick) on
    rec = run.record
    tensions = rec[rec[:, 0] >= t_active + tick_s][:, T_COLS]
    print(f"  true tensions after ACTIVE {tensions.min():.2f}..{tensions.max():.2f} N")
    assert rec[-1, 0] == pytest.approx(REALTIME_S)
    assert tensions.min() > 0.0
    assert tensions.max() <= rig.controller.limits.t_max_n
    _check_commands(rig, h, upto=n_in)
    assert h.stats["read_errors"] == h.stats["write_errors"] == 0
    check_record(run)


# --- fault injection (direct backend) ----------------------------------------------------------


def _fault(sensor: str, kind: str, duration_s: float = 0.0, magnitude: float = 0.0) -> str:
    f = {"sensor": sensor, "kind": kind, "start_s": FAULT_AT_S, "duration_s": duration_s}
    if magnitude:
        f["magnitude"] = magnitude
    return json.dumps([f], sort_keys=True)


def _ticks_until(run: ClosedLoopRun, state: State, after_s: float) -> int:
    """Ticks from the first tick at/after *after_s* to the first tick in *state* (from then)."""
    k0 = first_tick(run, after_s)
    hits = np.nonzero(states(run)[k0:] == int(state))[0]
    assert hits.size, f"never {state.name} after {after_s} s: {describe(run)}"
    return int(hits[0])


def _stale_ticks(rig) -> tuple[int, int]:
    """Bounds in ticks after the first tick at/after the fault start: the last good sample was
    taken within one sample period before the start; it is stale once older than
    stale_after_s."""
    lim, swing, rate = rig.controller.limits, rig.sensors.swing_angle, rig.controller.rate_hz
    low = math.floor((lim.stale_after_s - 1.0 / swing.rate_hz) * rate)
    return low, math.ceil(lim.stale_after_s * rate - 1e-9) + 1


def _freeze_ticks(rig) -> tuple[int, int]:
    """A frozen value is detected at the first sample more than freeze_after_s after the last
    change (<= one sample period before the start), once it arrives (delay) at the next tick."""
    lim, swing, rate = rig.controller.limits, rig.sensors.swing_angle, rig.controller.rate_hz
    low = math.floor((lim.freeze_after_s - 1.0 / swing.rate_hz) * rate)
    high = math.ceil((lim.freeze_after_s + 1.0 / swing.rate_hz + swing.delay_s) * rate) + 1
    return low, high


@pytest.mark.parametrize("law", LAWS)
def test_swing_dropout_holds_within_the_stale_bound(runs: Runs, law: str) -> None:
    run = runs.closed(
        "direct", law, "table4-5deg", FAULT_RUN_S, _fault("swing_angle", "dropout", 0.5)
    ).run
    low, high = _stale_ticks(runs.rig)
    n = _ticks_until(run, State.HOLD, FAULT_AT_S)
    print(f"{law}: swing dropout -> HOLD after {n} ticks, bounds {low}..{high}")
    assert low <= n <= high
    k0 = first_tick(run, FAULT_AT_S)
    assert set(states(run)[first_tick(run, 1.0) : k0 + n]) == {int(State.ACTIVE)}
    hold = next(t for t in run.transitions if t.target == State.HOLD)
    assert hold.source == State.ACTIVE
    assert hold.cause.startswith("swing-angle sensor stale")
    check_record(run)


@pytest.mark.parametrize("kind", ["dropout", "freeze"])
@pytest.mark.parametrize("law", LAWS)
def test_swing_fault_recovers_to_active_after_it_ends(runs: Runs, law: str, kind: str) -> None:
    """Still ship (free-swing): HOLD during the fault, ACTIVE again RECOVER_S after clean samples
    are back, and nothing else happens."""
    rig = runs.rig
    swing, rate = rig.sensors.swing_angle, rig.controller.rate_hz
    length = 0.5 if kind == "dropout" else 1.0
    run = runs.closed("direct", law, "free-swing", FAULT_RUN_S, _fault("swing_angle", kind, length))
    run = run.run
    targets = [t.target for t in run.transitions]
    assert targets == [State.PRETENSION, State.ACTIVE, State.HOLD, State.ACTIVE], describe(run)
    n = _ticks_until(run, State.ACTIVE, FAULT_AT_S + length)
    # first clean sample taken within one sample period of the end, readable after the delay,
    # judged at the next tick; then RECOVER_S of clean data
    bound = math.ceil((1.0 / swing.rate_hz + swing.delay_s + RECOVER_S) * rate) + 2
    low = round(RECOVER_S * rate) - 1
    print(f"{law}: swing {kind} end -> ACTIVE after {n} ticks, bounds {low}..{bound}")
    assert low <= n <= bound
    assert run.transitions[-1].cause == "swing data trustworthy again"
    check_record(run)


@pytest.mark.parametrize("law", LAWS)
def test_swing_dropout_in_a_rolling_sea_recovers_to_active(runs: Runs, law: str) -> None:
    run = runs.closed(
        "direct", law, "table4-5deg", FAULT_RUN_S, _fault("swing_angle", "dropout", 0.5)
    ).run
    assert run.controller.supervisor.counts["fault"] == 0, describe(run)
    assert run.transitions[-1].target == State.ACTIVE, describe(run)


@pytest.mark.parametrize("law", LAWS)
def test_swing_freeze_holds_within_freeze_after_s(runs: Runs, law: str) -> None:
    run = runs.closed(
        "direct", law, "table4-5deg", FAULT_RUN_S, _fault("swing_angle", "freeze", 1.0)
    ).run
    low, high = _freeze_ticks(runs.rig)
    n = _ticks_until(run, State.HOLD, FAULT_AT_S)
    print(f"{law}: freeze -> HOLD after {n} ticks, bounds {low}..{high}")
    assert low <= n <= high
    hold = next(t for t in run.transitions if t.target == State.HOLD)
    assert hold.source == State.ACTIVE
    assert hold.cause.startswith("swing-angle sensor frozen")
    check_record(run)


@pytest.mark.parametrize("law", LAWS)
def test_swing_spike_is_rejected_and_the_law_stays_active(runs: Runs, law: str) -> None:
    spike_deg = 20.0
    fault = _fault("swing_angle", "spike", magnitude=spike_deg)
    run = runs.closed("direct", law, "table4-5deg", FAULT_RUN_S, fault).run
    est = run.controller.estimator
    print(f"{law}: spike {spike_deg} deg -> rejected {est.rejected}, relocks {est.relocks}")
    assert est.rejected >= 1
    assert est.relocks == 0
    assert [t.target for t in run.transitions] == [State.PRETENSION, State.ACTIVE], describe(run)
    # the estimate near the spike stays with the true angle
    k0 = first_tick(run, FAULT_AT_S)
    window = slice(k0, k0 + round(0.2 * runs.rig.controller.rate_hz))
    err = np.abs(run.ticks[window, EST_X_COL] - truth_at_ticks(run)[window, IX["theta_x_rad"]])
    assert np.degrees(err.max()) < 0.5


# after SAFE the record must show the cables taut for this long
SAFE_TAUT_S = 2.0


@pytest.mark.parametrize("law", LAWS)
def test_load_cell_dropout_faults_then_safe_and_the_cables_stay_taut(runs: Runs, law: str) -> None:
    rig = runs.rig
    lim = rig.controller.limits
    run = runs.closed(
        "direct", law, "table4-5deg", FAULT_RUN_S, _fault("load_cell", "dropout", 0.5)
    ).run
    n_fault = _ticks_until(run, State.FAULT, FAULT_AT_S)
    n_safe = _ticks_until(run, State.SAFE, FAULT_AT_S)
    bound = math.ceil(lim.stale_after_s * rig.controller.rate_hz - 1e-9) + 1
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
    assert list(cmd.torque_n_m) == [rig.winch.drum_radius_m * lim.t_pre_n] * 3
    t = run.record[:, 0]
    after = (t >= safe.t_s) & (t <= safe.t_s + SAFE_TAUT_S)
    assert t[after][-1] == pytest.approx(safe.t_s + SAFE_TAUT_S, abs=1e-3)
    tensions = run.record[after][:, T_COLS]
    t_lo, t_hi = tensions.min(), tensions.max()
    print(f"{law}: true tensions {SAFE_TAUT_S} s after SAFE: {t_lo:.1f}..{t_hi:.1f} N")
    assert tensions.min() > 0.0
    check_record(run)


@pytest.mark.parametrize("law", LAWS)
def test_drive_fault_goes_safe_with_the_cause(rig, scenario, snapshot, law: str) -> None:
    """My own loop, as run_closed_loop's tick, with the drives reporting a fault mid-run."""
    rate = rig.controller.rate_hz
    sc = scenario("table4-5deg", FAULT_RUN_S)
    backend = backend_class("sim-direct")(rig, sc)
    backend.configure()
    backend.activate()
    controller = Controller(rig, law, base_z_m=sc.base_height_m)
    n_ticks = int(sc.duration_s * rate + 1e-9) + 1
    log: list[tuple[float, int, list[float]]] = []

    def tick(now: float, dt: float) -> bool:
        if now >= FAULT_AT_S - 1e-9:
            backend.drives_ok = False
            backend.drive_fault = "winch 2: following error"
        backend.read(now, snapshot)
        if not log:
            controller.start(now)
        cmd = controller.tick(now, dt, snapshot)
        backend.write(now, cmd)
        log.append((now, int(controller.supervisor.state), list(cmd.torque_n_m)))
        return len(log) < n_ticks

    FixedRateLoop(1.0 / rate, SimulatedClock(), tick).run()
    assert backend.read_errors == backend.write_errors == 0
    times = np.array([row[0] for row in log])
    st = np.array([row[1] for row in log])
    k0 = int(np.searchsorted(times, FAULT_AT_S - 1e-9))
    assert set(st[round(1.0 * rate) : k0]) == {int(State.ACTIVE)}
    n_fault = int(np.argmax(st[k0:] == int(State.FAULT)))
    n_safe = int(np.argmax(st[k0:] == int(State.SAFE)))
    print(f"{law}: drive fault -> FAULT after {n_fault} ticks (0), SAFE after {n_safe} (bound 1)")
    assert st[k0 + n_fault] == int(State.FAULT) and n_fault == 0
    assert n_safe == 1
    assert set(st[k0 + n_safe :]) == {int(State.SAFE)}
    trs = list(controller.supervisor.transitions)
    assert [(t.source, t.target) for t in trs[-2:]] == [
        (State.ACTIVE, State.FAULT),
        (State.FAULT, State.SAFE),
    ]
    assert trs[-2].cause == "drive fault: winch 2: following error"
    assert trs[-1].cause == "safe state after: drive fault: winch 2: following error"
    tau = rig.winch.drum_radius_m * rig.controller.limits.t_pre_n
    for _, _, torques in log[k0:]:
        assert torques == [tau, tau, tau]
