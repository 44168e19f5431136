"""The safety supervisor (ppcdm_ctrl/control/supervisor.py) on hand-built snapshots.

Hard faults end tension control (FAULT, then SAFE at the next judgement, latched until reset);
soft faults stop the law (ACTIVE -> HOLD, back to ACTIVE after RECOVER_S of clean data);
PRETENSION waits for every sensor for at most STARTUP_TIMEOUT_S; the controller's outcome of a
tick (a finished ramp, a refused command) and the HAL statuses are judged with the snapshot, in
one call per tick. Every change of state is recorded with its time, source, target and cause.
"""

from __future__ import annotations

import itertools
import math
import re

import pytest

from hal.types import SensorSnapshot, Status
from ppcdm_ctrl.control.supervisor import (
    IMPLAUSIBLE_ANGLE_RAD,
    NO_OUTCOME,
    RECOVER_S,
    STARTUP_TIMEOUT_S,
    Outcome,
    SensorRanges,
    State,
    Supervisor,
    Transition,
)
from ppcdm_ctrl.model.params import Limits, Rig

LIM = Limits()
RANGES = SensorRanges.from_rig(Rig())
PRETENSIONED = Outcome(finished=State.PRETENSION)  # the controller's pretension ramp is done
STOPPED = Outcome(finished=State.STOPPING)  # its stop ramp is done
DT = 0.005  # one tick at 200 Hz
WEIGHT_N = 20.0 * 9.81
EPS = 1e-9  # float slack on accumulated tick times
JITTER_RAD = 1e-4  # clean angle samples differ from tick to tick (a live sensor is noisy)


class Feed:
    """Builds a fresh, clean snapshot per tick (every channel sampled now, all values sane)."""

    def __init__(self) -> None:
        self.k = 0

    def snap(self, t: float, **overrides) -> SensorSnapshot:
        self.k += 1
        j = JITTER_RAD if self.k % 2 else -JITTER_RAD
        s = SensorSnapshot(
            swing_t_s=t,
            theta_x_rad=0.01 + j,
            theta_y_rad=-0.02 - j,
            load_t_s=t,
            tension_n=[20.0, 21.0, 22.0],
            lift_tension_n=0.8 * WEIGHT_N,
            ship_t_s=t,
            roll_rad=0.01,
            pitch_rad=-0.01,
            roll_rate_rad_s=0.0,
            pitch_rate_rad_s=0.0,
            crane_t_s=t,
            hoist_m=1.0,
            slew_rad=0.0,
            luff_rad=math.radians(60.0),
            winch_t_s=t,
            drum_angle_rad=[0.0, 0.0, 0.0],
            drives_ok=True,
        )
        for name, value in overrides.items():
            setattr(s, name, value)
        return s


def _supervisor(limits: Limits = LIM) -> Supervisor:
    return Supervisor(limits, RANGES)


def _active(t0: float = 1.0) -> tuple[Supervisor, Feed, float]:
    """A supervisor brought IDLE -> PRETENSION -> ACTIVE on clean data; returns (sup, feed, t)."""
    sup, feed = _supervisor(), Feed()
    sup.start(t0)
    t = t0
    for _ in range(3):
        t += DT
        assert sup.judge(t, feed.snap(t)) == State.PRETENSION
    assert sup.waiting == ""
    t += DT
    assert sup.judge(t, feed.snap(t), outcome=PRETENSIONED) == State.ACTIVE
    for _ in range(3):
        t += DT
        assert sup.judge(t, feed.snap(t)) == State.ACTIVE
    return sup, feed, t


def _run_clean(sup: Supervisor, feed: Feed, t: float, seconds: float) -> tuple[float, list]:
    """Clean ticks for *seconds*; returns the last time and the state of every tick."""
    states = []
    for _ in range(round(seconds / DT)):
        t += DT
        states.append(sup.judge(t, feed.snap(t)))
    return t, states


# --- hard faults -----------------------------------------------------------------------------

HARD_FAULTS = {
    "a sensor node's hard fault (load cell EMCY)": (
        lambda t: {"sensor_fault": "node 11 (load_cell) EMCY 0x5000", "sensor_fault_hard": True},
        ("sensor fault", "node 11 (load_cell) EMCY 0x5000"),
    ),
    "drives not ok": (
        lambda t: {"drives_ok": False, "drive_fault": "drive 2: overcurrent"},
        ("drive fault", "drive 2: overcurrent"),
    ),
    "drives not ok, no reason": (lambda t: {"drives_ok": False}, ("drive fault",)),
    "load cells stale": (
        lambda t: {"load_t_s": t - LIM.stale_after_s - 0.02},
        ("load cells stale", "70 ms old"),
    ),
    "load cells never received": (
        lambda t: {"load_t_s": math.nan},
        ("load cells stale", "never received"),
    ),
    "tension NaN": (
        lambda t: {"tension_n": [20.0, math.nan, 20.0]},
        ("load cell 2 implausible",),
    ),
    "tension inf": (
        lambda t: {"tension_n": [20.0, 20.0, math.inf]},
        ("load cell 3 implausible",),
    ),
    "overload": (
        lambda t: {"tension_n": [20.0, 20.0, LIM.t_max_n + LIM.overload_margin_n + 1.0]},
        ("cable 3 overloaded", "331.0 N > 330.0 N"),
    ),
    "slack": (
        lambda t: {"tension_n": [LIM.slack_margin_n - 0.5, 20.0, 20.0]},
        ("cable 1 slack", "1.5 N < 2.0 N"),
    ),
    "negative tension": (lambda t: {"tension_n": [20.0, -3.0, 20.0]}, ("cable 2 slack",)),
    "lifting cable NaN": (
        lambda t: {"lift_tension_n": math.nan},
        ("lifting-cable load cell implausible",),
    ),
    "load cell beyond its range": (
        lambda t: {"tension_n": [20.0, RANGES.load_cell_n + 0.5, 20.0]},
        ("load cell 2 implausible", f"{RANGES.load_cell_n + 0.5:.1f} N", "+-500 N"),
    ),
    "load cell far below its range": (
        lambda t: {"tension_n": [20.0, 20.0, -RANGES.load_cell_n - 1.0]},
        ("load cell 3 implausible", "-501.0 N"),
    ),
    "lifting cable beyond its range": (
        lambda t: {"lift_tension_n": RANGES.lift_cell_n + 1.0},
        ("lifting-cable load cell implausible", "1001.0 N beyond +-1000 N"),
    ),
    "lifting cable negative beyond its range": (
        lambda t: {"lift_tension_n": -RANGES.lift_cell_n - 1.0},
        ("lifting-cable load cell implausible", "-1001.0 N"),
    ),
}


@pytest.mark.parametrize("from_hold", [False, True], ids=["from ACTIVE", "from HOLD"])
@pytest.mark.parametrize("name", list(HARD_FAULTS))
def test_hard_fault_goes_fault_then_safe_with_the_cause(name: str, from_hold: bool) -> None:
    make, words = HARD_FAULTS[name]
    sup, feed, t = _active()
    if from_hold:
        t += DT
        assert sup.judge(t, feed.snap(t, swing_t_s=math.nan)) == State.HOLD
    t += DT
    assert sup.judge(t, feed.snap(t, **make(t))) == State.FAULT
    for w in words:
        assert w in sup.cause, (w, sup.cause)
    t_fault = t
    # the very next check is SAFE, whatever the data, and the cause still names the fault
    t += DT
    assert sup.judge(t, feed.snap(t)) == State.SAFE
    assert sup.cause.startswith("safe state after: ")
    assert words[0] in sup.cause
    last_two = list(sup.transitions)[-2:]
    assert [(tr.source, tr.target) for tr in last_two] == [
        (State.HOLD if from_hold else State.ACTIVE, State.FAULT),
        (State.FAULT, State.SAFE),
    ]
    assert last_two[0].t_s == t_fault and last_two[1].t_s == t
    assert sup.counts["fault"] == 1


@pytest.mark.parametrize(
    ("read", "write", "words"),
    [
        (Status.ERROR, Status.OK, "HAL read failed (ERROR)"),
        (Status.OK, Status.ERROR, "HAL write failed (ERROR, the last command)"),
    ],
)
@pytest.mark.parametrize("where", [State.PRETENSION, State.ACTIVE, State.STOPPING])
def test_a_failed_hal_read_or_write_faults_at_once(
    read: Status, write: Status, words: str, where: State
) -> None:
    """Not a sensor that has yet to speak: a failed read or write is a FAULT even at start-up."""
    sup, feed, t = _active()
    if where == State.PRETENSION:
        sup, feed = _supervisor(), Feed()
        sup.start(t)
    elif where == State.STOPPING:
        sup.request_stop(t)
    t += DT
    assert sup.judge(t, feed.snap(t), read, write) == State.FAULT
    assert sup.cause == words
    t += DT
    assert sup.judge(t, feed.snap(t)) == State.SAFE


def test_a_drive_fault_names_the_drive_before_the_failed_read() -> None:
    """The CAN backend's read fails exactly when the bus does, and says why in drive_fault."""
    sup, feed, t = _active()
    t += DT
    s = feed.snap(t, drives_ok=False, drive_fault="bus error: Network down")
    assert sup.judge(t, s, Status.ERROR) == State.FAULT
    assert sup.cause == "drive fault: bus error: Network down"


def test_ok_statuses_change_nothing() -> None:
    sup, feed, t = _active()
    t, states = _run_clean(sup, feed, t, 0.1)
    t += DT
    assert sup.judge(t, feed.snap(t), Status.OK, Status.OK) == State.ACTIVE
    assert set(states) == {State.ACTIVE}


def test_ranges_come_from_the_config() -> None:
    rig = Rig().model_copy(deep=True)
    r = SensorRanges.from_rig(rig)
    assert (r.load_cell_n, r.lift_cell_n) == (
        rig.sensors.load_cell.range_n,
        rig.sensors.load_cell.lift_range_n,
    )
    assert r.luff_rad == pytest.approx((0.0, math.radians(85.0)))
    assert r.slew_rad == pytest.approx((-math.pi, math.pi))
    assert r.hoist_m == (0.05, 200.0)


def test_safe_is_latched_until_reset() -> None:
    sup, feed, t = _active()
    t += DT
    sup.judge(t, feed.snap(t, drives_ok=False))
    t += DT
    assert sup.judge(t, feed.snap(t)) == State.SAFE
    t, states = _run_clean(sup, feed, t, 2 * RECOVER_S)
    assert set(states) == {State.SAFE}
    for request in (sup.start, sup.request_stop):
        request(t)
        assert sup.state == State.SAFE
    for outcome in (PRETENSIONED, STOPPED, Outcome(refused="another fault")):
        t += DT
        assert sup.judge(t, feed.snap(t), outcome=outcome) == State.SAFE
    sup.reset(t)
    assert sup.state == State.IDLE
    assert sup.transitions[-1] == Transition(t, State.SAFE, State.IDLE, "reset by operator")
    # a new start is needed; IDLE itself judges nothing
    assert sup.judge(t + DT, feed.snap(t + DT, drives_ok=False)) == State.IDLE


def test_limits_at_the_boundary_are_not_faults() -> None:
    sup, feed, t = _active()
    at_limit = [LIM.slack_margin_n, LIM.t_max_n + LIM.overload_margin_n, 20.0]
    t += DT
    assert sup.judge(t, feed.snap(t, tension_n=at_limit)) == State.ACTIVE
    t += DT
    old = feed.snap(t, load_t_s=t - LIM.stale_after_s + 1e-6)  # just inside stale_after_s
    assert sup.judge(t, old) == State.ACTIVE


def test_slack_is_not_judged_before_active() -> None:
    """The cables are slack before the pretension ramp: PRETENSION must not fault on it."""
    sup, feed = _supervisor(), Feed()
    sup.start(0.0)
    for k in range(1, 50):
        t = k * DT
        assert sup.judge(t, feed.snap(t, tension_n=[0.0, 0.5, 1.0])) == State.PRETENSION
    assert sup.waiting == ""


def test_hard_fault_while_stopping() -> None:
    sup, feed, t = _active()
    sup.request_stop(t)
    assert sup.state == State.STOPPING
    t += DT
    assert sup.judge(t, feed.snap(t, load_t_s=math.nan)) == State.FAULT
    assert "load cells stale" in sup.cause


def test_overload_during_pretension_faults_at_once() -> None:
    sup, feed = _supervisor(), Feed()
    sup.start(0.0)
    t = DT
    sup.judge(t, feed.snap(t, tension_n=[20.0, 400.0, 20.0]))
    assert sup.state == State.FAULT


# --- soft faults -----------------------------------------------------------------------------

SOFT_FAULTS = {
    "a sensor node's warning (inclinometer communication EMCY)": (
        lambda t: {"sensor_fault": "node 10 (inclinometer) EMCY 0x8110"},
        "sensor warning: node 10 (inclinometer) EMCY 0x8110",
    ),
    "swing sensor stale": (
        lambda t: {"swing_t_s": t - LIM.stale_after_s - 0.01},
        "swing-angle sensor stale (60 ms old)",
    ),
    "swing sensor never received": (
        lambda t: {"swing_t_s": math.nan},
        "swing-angle sensor stale (never received)",
    ),
    "angle NaN": (lambda t: {"theta_x_rad": math.nan}, "swing-angle sensor implausible"),
    "angle -inf": (lambda t: {"theta_y_rad": -math.inf}, "swing-angle sensor implausible"),
    "angle implausible": (
        lambda t: {"theta_y_rad": IMPLAUSIBLE_ANGLE_RAD + 0.01},
        "swing-angle sensor implausible",
    ),
    "swing beyond max_swing": (
        lambda t: {"theta_x_rad": -math.radians(LIM.max_swing_deg + 1.0)},
        f"swing beyond {LIM.max_swing_deg:g} deg",
    ),
    "crane encoders stale": (
        lambda t: {"crane_t_s": t - LIM.stale_after_s - 0.03},
        "crane encoders stale (80 ms old)",
    ),
    "crane encoders never received": (
        lambda t: {"crane_t_s": math.nan},
        "crane encoders stale (never received)",
    ),
    "ship stale": (
        lambda t: {"ship_t_s": t - LIM.stale_after_s - 0.01},
        "ship motion sensor stale (60 ms old)",
    ),
    # the INTEGER16 full scale of the ship sensor's rate (0.01 deg/s): a saturated reading
    "ship roll rate implausible": (
        lambda t: {"roll_rate_rad_s": math.radians(327.67)},
        "ship motion sensor implausible: roll rate 327.7, pitch rate 0.0 deg/s beyond +-30",
    ),
    "ship pitch rate implausible": (
        lambda t: {"pitch_rate_rad_s": -math.radians(LIM.max_ship_rate_deg_s + 1.0)},
        "ship motion sensor implausible: roll rate 0.0, pitch rate -31.0 deg/s",
    ),
    "ship roll implausible": (
        lambda t: {"roll_rad": math.radians(LIM.max_ship_angle_deg + 1.0)},
        "ship motion sensor implausible: roll 31.0, pitch -0.6 deg beyond +-30 deg",
    ),
    "ship rate NaN": (lambda t: {"pitch_rate_rad_s": math.nan}, "ship motion sensor implausible"),
    "luff beyond the crane's range": (
        lambda t: {"luff_rad": math.radians(86.0)},
        "crane encoders implausible: luff 86.0 deg outside [0, 85] deg",
    ),
    "slew beyond the crane's range": (
        lambda t: {"slew_rad": -math.radians(181.0)},
        "crane encoders implausible: slew -181.0 deg outside [-180, 180] deg",
    ),
    "hoist too short": (
        lambda t: {"hoist_m": 0.01},
        "crane encoders implausible: hoist 0.010 m outside [0.05, 200] m",
    ),
    "hoist NaN": (lambda t: {"hoist_m": math.nan}, "crane encoders implausible"),
}


@pytest.mark.parametrize("name", list(SOFT_FAULTS))
def test_soft_fault_holds_and_recovers_after_recover_s(name: str) -> None:
    make, cause = SOFT_FAULTS[name]
    sup, feed, t = _active()
    n_before = len(sup.transitions)
    # the fault lasts a while: HOLD at its first tick, and stays
    for i in range(20):
        t += DT
        assert sup.judge(t, feed.snap(t, **make(t))) == State.HOLD
        assert cause in sup.cause, (cause, sup.cause)
        if i == 0:
            t_hold = t
    assert sup.transitions[-1].t_s == t_hold
    assert sup.transitions[-1].source == State.ACTIVE
    assert sup.transitions[-1].cause.startswith(cause.split(" (")[0])
    assert len(sup.transitions) == n_before + 1  # no transition while the fault persists
    assert sup.counts == {"hold": 1, "fault": 0}
    # clean data: HOLD for RECOVER_S, then ACTIVE
    t_clean = t + DT
    t, states = _run_clean(sup, feed, t, RECOVER_S + 0.1)
    n_hold = states.index(State.ACTIVE)
    assert set(states[:n_hold]) == {State.HOLD}
    assert set(states[n_hold:]) == {State.ACTIVE}
    t_active = sup.transitions[-1].t_s
    assert RECOVER_S - EPS <= t_active - t_clean <= RECOVER_S + DT + EPS
    assert sup.transitions[-1] == Transition(
        t_active, State.HOLD, State.ACTIVE, "swing data trustworthy again"
    )


def test_ship_stale_holds_for_every_law() -> None:
    """Every law uses roll and pitch (cable directions, lift limit): stale ship data is HOLD
    whether or not the law itself needs the ship's rates."""
    make, _ = SOFT_FAULTS["ship stale"]
    sup, feed, t = _active()
    state = State.ACTIVE
    for _ in range(50):
        t += DT
        state = sup.judge(t, feed.snap(t, **make(t)))
        if state != State.ACTIVE:
            break
    assert state == State.HOLD
    assert "ship motion sensor stale" in sup.cause


def test_frozen_angle_holds_after_freeze_after_s() -> None:
    """Bit-identical angles with fresh timestamps (a stuck sensor): HOLD once they have been the
    same for more than freeze_after_s, not before."""
    sup, feed, t = _active()
    frozen = {"theta_x_rad": 0.0123, "theta_y_rad": -0.0456}
    t += DT
    assert sup.judge(t, feed.snap(t, **frozen)) == State.ACTIVE
    t_first = t
    while True:
        t += DT
        state = sup.judge(t, feed.snap(t, **frozen))
        if state != State.ACTIVE:
            break
        assert t - t_first <= LIM.freeze_after_s + EPS
    assert state == State.HOLD
    assert LIM.freeze_after_s < t - t_first <= LIM.freeze_after_s + DT + EPS
    assert "frozen" in sup.cause and f"{LIM.freeze_after_s:g} s" in sup.cause
    # the sensor comes back to life: ACTIVE RECOVER_S later
    t, states = _run_clean(sup, feed, t, RECOVER_S + 0.1)
    assert states[-1] == State.ACTIVE
    assert sup.transitions[-1].cause == "swing data trustworthy again"


def test_same_angles_without_new_samples_are_stale_not_frozen() -> None:
    """A repeated value whose timestamp does not move is a stale sensor (the freeze clock runs
    on sample time)."""
    sup, feed, t = _active()
    t_sample = t
    states = []
    for _ in range(round(LIM.stale_after_s / DT) + 2):
        t += DT
        s = feed.snap(t, swing_t_s=t_sample, theta_x_rad=0.05, theta_y_rad=0.01)
        states.append(sup.judge(t, s))
        if t - t_sample < LIM.stale_after_s - EPS:
            assert states[-1] == State.ACTIVE
    assert states[-1] == State.HOLD
    assert "swing-angle sensor stale" in sup.cause


def test_soft_fault_during_recovery_restarts_the_clock() -> None:
    sup, feed, t = _active()
    t += DT
    sup.judge(t, feed.snap(t, swing_t_s=math.nan))
    t, states = _run_clean(sup, feed, t, 0.8 * RECOVER_S)
    assert set(states) == {State.HOLD}
    t += DT
    assert sup.judge(t, feed.snap(t, crane_t_s=math.nan)) == State.HOLD
    assert "crane encoders stale" in sup.cause  # the cause follows the newest soft fault
    t_clean = t + DT
    t, states = _run_clean(sup, feed, t, RECOVER_S + 0.1)
    assert states[-1] == State.ACTIVE
    assert RECOVER_S - EPS <= sup.transitions[-1].t_s - t_clean <= RECOVER_S + DT + EPS
    assert [tr.target for tr in sup.transitions][-2:] == [State.HOLD, State.ACTIVE]


def test_hard_fault_wins_over_soft_fault() -> None:
    sup, feed, t = _active()
    t += DT
    s = feed.snap(t, swing_t_s=math.nan, drives_ok=False)
    assert sup.judge(t, s) == State.FAULT
    assert "drive fault" in sup.cause


# --- start-up --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("missing", "words"),
    [
        ({"load_t_s": math.nan}, "load cells stale (never received)"),
        ({"swing_t_s": math.nan}, "swing-angle sensor stale (never received)"),
        ({"crane_t_s": math.nan}, "crane encoders stale (never received)"),
        ({"ship_t_s": math.nan}, "ship motion sensor stale (never received)"),
    ],
)
def test_pretension_waits_for_sensors_then_times_out(missing: dict, words: str) -> None:
    sup, feed = _supervisor(), Feed()
    t0 = 10.0
    sup.start(t0)
    assert sup.transitions[-1] == Transition(t0, State.IDLE, State.PRETENSION, "start requested")
    t = t0
    while True:
        t += DT
        state = sup.judge(t, feed.snap(t, **missing))
        if state != State.PRETENSION:
            break
        assert words in sup.waiting
        assert t - t0 <= STARTUP_TIMEOUT_S + EPS
    assert state == State.FAULT
    assert STARTUP_TIMEOUT_S < t - t0 <= STARTUP_TIMEOUT_S + DT + EPS
    assert sup.cause == f"start-up timed out: {sup.waiting}"
    assert words in sup.cause
    t += DT
    assert sup.judge(t, feed.snap(t)) == State.SAFE


def test_drive_fault_during_pretension_faults_at_once() -> None:
    """Waiting is only for sensors that have not spoken yet; a drive fault is a fault."""
    sup, feed = _supervisor(), Feed()
    sup.start(10.0)
    t = 10.0 + DT
    assert sup.judge(t, feed.snap(t, drives_ok=False)) == State.FAULT
    assert "drive fault" in sup.cause


def test_pretension_waits_then_proceeds_when_the_sensors_arrive() -> None:
    sup, feed = _supervisor(), Feed()
    sup.start(0.0)
    t = 0.0
    for _ in range(100):  # 0.5 s without a swing sample
        t += DT
        assert sup.judge(t, feed.snap(t, swing_t_s=math.nan)) == State.PRETENSION
        assert "swing-angle" in sup.waiting
    t += DT
    assert sup.judge(t, feed.snap(t)) == State.PRETENSION
    assert sup.waiting == ""
    # no time-out once everything is there, however long the ramp takes
    t, states = _run_clean(sup, feed, t, 2 * STARTUP_TIMEOUT_S)
    assert set(states) == {State.PRETENSION}
    t += DT
    assert sup.judge(t, feed.snap(t), outcome=PRETENSIONED) == State.ACTIVE
    assert sup.transitions[-1] == Transition(
        t, State.PRETENSION, State.ACTIVE, "pretension reached"
    )


# --- operator requests -------------------------------------------------------------------------


def test_idle_judges_nothing_and_ignores_everything_but_start() -> None:
    sup = _supervisor()
    assert sup.state == State.IDLE
    assert sup.judge(0.0, SensorSnapshot()) == State.IDLE
    for request in (sup.reset, sup.request_stop):
        request(0.0)
    for outcome in (PRETENSIONED, STOPPED, Outcome(refused="fault while idle")):
        assert sup.judge(0.0, SensorSnapshot(), outcome=outcome) == State.IDLE
    assert len(sup.transitions) == 0


@pytest.mark.parametrize("where", [State.PRETENSION, State.ACTIVE, State.HOLD])
def test_stop_then_stopped_goes_idle(where: State) -> None:
    sup, feed, t = _active()
    if where == State.PRETENSION:
        sup, feed = _supervisor(), Feed()
        sup.start(t)
    elif where == State.HOLD:
        t += DT
        sup.judge(t, feed.snap(t, swing_t_s=math.nan))
    assert sup.state == where
    sup.request_stop(t, "operator pressed stop")
    assert sup.state == State.STOPPING
    assert sup.transitions[-1] == Transition(t, where, State.STOPPING, "operator pressed stop")
    # soft faults do not matter while stopping; the law is off anyway
    t += DT
    assert sup.judge(t, feed.snap(t, swing_t_s=math.nan)) == State.STOPPING
    sup.reset(t)  # not from STOPPING
    t += DT
    # a pretension ramp that ended before the stop request is not the stop ramp's end
    assert sup.judge(t, feed.snap(t), outcome=PRETENSIONED) == State.STOPPING
    t += DT
    assert sup.judge(t, feed.snap(t), outcome=STOPPED) == State.IDLE
    assert sup.transitions[-1] == Transition(t, State.STOPPING, State.IDLE, "stopped")
    sup.start(t + 1.0)
    assert sup.state == State.PRETENSION


def test_a_refused_command_faults_from_any_running_state() -> None:
    for prepare in ("pretension", "active", "hold", "stopping"):
        sup, feed, t = _active()
        if prepare == "pretension":
            sup, feed = _supervisor(), Feed()
            sup.start(t)
        elif prepare == "hold":
            t += DT
            sup.judge(t, feed.snap(t, crane_t_s=math.nan))
        elif prepare == "stopping":
            sup.request_stop(t)
        before = sup.state
        t += DT
        refused = Outcome(refused="non-finite force from the anti-swing law")
        assert sup.judge(t, feed.snap(t), outcome=refused) == State.FAULT
        assert sup.transitions[-1] == Transition(
            t, before, State.FAULT, "non-finite force from the anti-swing law"
        )
        t += DT
        assert sup.judge(t, feed.snap(t), outcome=Outcome(refused="second")) == State.SAFE
        assert sup.transitions[-1].cause.endswith("non-finite force from the anti-swing law")


# --- the record ------------------------------------------------------------------------------


def test_every_change_is_recorded_with_time_source_target_and_cause() -> None:
    sup, feed = _supervisor(), Feed()
    t = 0.0
    seen = [sup.state]

    def tick(outcome: Outcome = NO_OUTCOME, **overrides) -> None:
        nonlocal t
        t += DT
        sup.judge(t, feed.snap(t, **overrides), outcome=outcome)
        if sup.state != seen[-1]:
            seen.append(sup.state)

    sup.start(t)
    seen.append(sup.state)
    tick(load_t_s=math.nan)
    tick()
    tick(outcome=PRETENSIONED)
    tick()
    tick(theta_x_rad=math.nan)  # HOLD
    for _ in range(round(RECOVER_S / DT) + 2):
        tick()  # back to ACTIVE
    tick(swing_t_s=math.nan)  # HOLD again
    tick(tension_n=[20.0, 20.0, 1.0])  # slack: FAULT
    tick()  # SAFE
    sup.reset(t)
    seen.append(sup.state)
    sup.start(t)
    seen.append(sup.state)
    sup.request_stop(t)
    seen.append(sup.state)
    tick(outcome=STOPPED)

    trs = list(sup.transitions)
    expected = [
        State.IDLE,
        State.PRETENSION,
        State.ACTIVE,
        State.HOLD,
        State.ACTIVE,
        State.HOLD,
        State.FAULT,
        State.SAFE,
        State.IDLE,
        State.PRETENSION,
        State.STOPPING,
        State.IDLE,
    ]
    assert seen == expected
    assert [tr.source for tr in trs] == expected[:-1]
    assert [tr.target for tr in trs] == expected[1:]
    for a, b in itertools.pairwise(trs):
        assert a.target == b.source
        assert a.t_s <= b.t_s
    for tr in trs:
        assert isinstance(tr, Transition)
        assert tr.cause and tr.cause.strip() == tr.cause
    causes = [tr.cause for tr in trs]
    assert "swing-angle sensor implausible" in causes[2]
    assert "swing-angle sensor stale" in causes[4]
    assert causes[5].startswith("cable 3 slack")
    assert causes[6] == f"safe state after: {causes[5]}"
    assert sup.counts == {"hold": 2, "fault": 1}
    with pytest.raises(AttributeError):
        trs[0].cause = "changed"  # type: ignore[misc]


def test_the_record_is_bounded() -> None:
    sup = _supervisor()
    for k in range(400):
        sup.start(float(k))
        sup.request_stop(float(k))
        sup.judge(float(k), SensorSnapshot(), outcome=STOPPED)
    assert len(sup.transitions) == sup.transitions.maxlen == 256
    assert sup.transitions[-1].target == State.IDLE


# --- the ranges in the config ------------------------------------------------------------------


def test_the_shipped_rigs_hold_load_cell_ranges_above_the_limits() -> None:
    from pathlib import Path

    from ppcdm_ctrl.model.params import load_rig

    for name in ("rig.yaml", "demo.yaml"):
        rig = load_rig(Path(__file__).resolve().parents[3] / "config" / name)
        lim = rig.controller.limits
        assert rig.sensors.load_cell.range_n >= lim.t_max_n + lim.overload_margin_n
        assert rig.sensors.load_cell.lift_range_n >= rig.weight_n


@pytest.mark.parametrize(
    ("cell", "words"),
    [
        (
            {"range_n": 300.0},
            "sensors.load_cell.range_n 300.0 must be >= controller.limits.t_max_n",
        ),
        ({"lift_range_n": 150.0}, "sensors.load_cell.lift_range_n 150.0 must be >= the payload"),
    ],
)
def test_a_load_cell_range_below_the_limits_is_a_config_error(cell: dict, words: str) -> None:
    import pydantic

    with pytest.raises(pydantic.ValidationError, match=re.escape(words)):
        Rig.model_validate({"sensors": {"load_cell": cell}})


def test_readings_at_the_bounds_are_plausible() -> None:
    sup, feed, t = _active()
    at = {
        "lift_tension_n": RANGES.lift_cell_n,
        "roll_rad": math.radians(LIM.max_ship_angle_deg),
        "pitch_rate_rad_s": -math.radians(LIM.max_ship_rate_deg_s),
        "luff_rad": RANGES.luff_rad[1],
        "slew_rad": RANGES.slew_rad[0],
        "hoist_m": RANGES.hoist_m[0],
    }
    for key, value in at.items():
        t += DT
        assert sup.judge(t, feed.snap(t, **{key: value})) == State.ACTIVE, (key, sup.cause)
