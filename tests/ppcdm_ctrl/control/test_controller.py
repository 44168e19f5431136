"""One control tick (ppcdm_ctrl/control/controller.py) on hand-built snapshots, the laws
(ppcdm_ctrl/control/laws/) against independent computations, and the controller's cable model
(ppcdm_ctrl/control/cable_geometry.py) against the plant's truth."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from hal.types import DriveCommand, DriveMode, SensorSnapshot, Status
from ppcdm_ctrl.control.allocation import allocate_min_norm
from ppcdm_ctrl.control.cable_geometry import CableModel
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.estimator import EstimateView
from ppcdm_ctrl.control.laws.acat import acat_force
from ppcdm_ctrl.control.laws.base import Law, finite2
from ppcdm_ctrl.control.laws.hold import deck_feedforward, hold_force
from ppcdm_ctrl.control.laws.table import LAWS
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.geometry import ArmGeometry, crane_points
from ppcdm_ctrl.model.params import Rig, load_rig
from sim_plant.observe import TRUTH_INDEX
from sim_plant.run import run_scenario
from sim_plant.scenario import Scenario, load_scenario

RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")
C = RIG.controller
LIM = C.limits
DT = 1.0 / C.rate_hz
M = RIG.payload.mass_kg
G = RIG.gravity_m_s2
H0 = RIG.payload.hoist_length_m
R_DRUM = RIG.winch.drum_radius_m
ARM = ArmGeometry.from_params(RIG.crane)
JITTER_RAD = 1e-6  # clean snapshots differ a little from tick to tick (no frozen sensor)


def _rig_with(**controller_updates) -> Rig:
    return RIG.model_copy(update={"controller": C.model_copy(update=controller_updates)})


class Feed:
    """Clean snapshots: every channel sampled at the tick, the crane as in the rig file."""

    def __init__(self, theta=lambda t: (0.0, 0.0), roll=0.0, pitch=0.0) -> None:
        self.k = 0
        self.theta = theta
        self.roll, self.pitch = roll, pitch

    def snap(self, t: float, **overrides) -> SensorSnapshot:
        self.k += 1
        j = JITTER_RAD if self.k % 2 else -JITTER_RAD
        tx, ty = self.theta(t)
        s = SensorSnapshot(
            swing_t_s=t,
            theta_x_rad=tx + j,
            theta_y_rad=ty - j,
            load_t_s=t,
            tension_n=[LIM.t_pre_n] * 3,
            lift_tension_n=0.9 * RIG.weight_n,
            ship_t_s=t,
            roll_rad=self.roll,
            pitch_rad=self.pitch,
            roll_rate_rad_s=0.0,
            pitch_rate_rad_s=0.0,
            crane_t_s=t,
            hoist_m=H0,
            slew_rad=RIG.crane.slew_rad,
            luff_rad=RIG.crane.luff_rad,
            winch_t_s=t,
            drum_angle_rad=[0.0, 0.0, 0.0],
            drives_ok=True,
        )
        for name, value in overrides.items():
            setattr(s, name, value)
        return s


# The Feed's load cells do not balance the payload's weight (0.9 W on the lifting cable plus the
# cables' pretension), so the Driver's controller works with the config's mass: the online mass
# estimate (controller.estimator.mass) is off here; tests/.../test_mass_estimator.py covers it.
RIG_CONFIG_MASS = _rig_with(
    estimator=C.estimator.model_copy(
        update={"mass": C.estimator.mass.model_copy(update={"enabled": False})}
    )
)


class Driver:
    """A controller ticked on integer tick indices (t = k DT) with snapshots from a Feed."""

    def __init__(self, law: str, feed: Feed | None = None, rig: Rig = RIG_CONFIG_MASS) -> None:
        self.ctl = Controller(rig, law)
        self.feed = feed or Feed()
        self.k = 0

    @property
    def t(self) -> float:
        return self.k * DT

    def tick(self, **overrides) -> DriveCommand:
        self.k += 1
        t = self.t
        return self.ctl.tick(t, DT, self.feed.snap(t, **overrides))

    def to_active(self) -> None:
        self.ctl.start(self.t)
        for _ in range(round(2 * C.pretension_ramp_s / DT) + 5):
            self.tick()
            if self.ctl.supervisor.state == State.ACTIVE:
                return
        raise AssertionError(
            f"not ACTIVE: {self.ctl.supervisor.state!r} {self.ctl.supervisor.cause}"
        )

    @property
    def state(self) -> State:
        return self.ctl.supervisor.state


def _finite(cmd: DriveCommand) -> bool:
    return all(math.isfinite(v) for v in (*cmd.torque_n_m, *cmd.cable_speed_m_s))


def _assert_passive_torque(cmd: DriveCommand) -> None:
    assert cmd.enable
    assert cmd.mode == DriveMode.TORQUE
    assert list(cmd.torque_n_m) == [R_DRUM * LIM.t_pre_n] * 3
    assert list(cmd.cable_speed_m_s) == [0.0, 0.0, 0.0]


# --- states and commands ---------------------------------------------------------------------


@pytest.mark.parametrize("law", LAWS)
def test_idle_disables_the_drives(law: str) -> None:
    d = Driver(law)
    for _ in range(5):
        cmd = d.tick()
        assert d.state == State.IDLE
        assert cmd.enable is False
        assert cmd.mode == DriveMode.VELOCITY
        assert list(cmd.cable_speed_m_s) == [0.0, 0.0, 0.0]
    assert d.ctl.last.state == State.IDLE


def test_unknown_law_is_refused() -> None:
    with pytest.raises(
        ValueError,
        match=re.escape(
            "controller.law: value 'pid' is not allowed: use one of acat, hold, mpc, pretension"
        ),
    ):
        Controller(RIG, "pid")
    with pytest.raises(ValueError, match="value 'pid' is not allowed"):
        Controller(_rig_with(law="pid"))


@pytest.mark.parametrize("law", LAWS)
def test_pretension_ramp_then_active_with_finite_torques(law: str) -> None:
    swing = (math.radians(2.0), 2 * math.pi / 2.0)  # amplitude, angular frequency

    def theta(t: float) -> tuple[float, float]:
        return swing[0] * math.sin(swing[1] * t), 0.5 * swing[0] * math.cos(swing[1] * t)

    d = Driver(law, Feed(theta))
    d.ctl.start(0.0)
    n_ramp = 0
    while d.state == State.PRETENSION or n_ramp == 0:
        cmd = d.tick()
        n_ramp += 1
        assert cmd.enable and cmd.mode == DriveMode.TORQUE and _finite(cmd)
    # the ramp takes pretension_ramp_s, plus the tick that reaches its end (still PRETENSION: its
    # command is the ramp's last step) and the first ACTIVE tick, judged from that outcome
    assert n_ramp == pytest.approx(C.pretension_ramp_s / DT + 2, abs=1)
    assert d.state == State.ACTIVE
    assert d.ctl.supervisor.transitions[-1].cause == "pretension reached"
    for t in d.ctl.last.target_tension_n:
        assert LIM.t_min_n - 1e-9 <= t <= LIM.t_max_n + 1e-9
    for _ in range(round(2.0 / DT)):
        cmd = d.tick()
        assert d.state == State.ACTIVE, d.ctl.supervisor.cause
        assert cmd.enable and cmd.mode == DriveMode.TORQUE
        assert _finite(cmd)
        rec = d.ctl.last
        assert rec.state == State.ACTIVE
        for t in rec.target_tension_n:
            assert LIM.t_min_n - 1e-9 <= t <= LIM.t_max_n + 1e-9
        torque_max = R_DRUM * (LIM.t_max_n + C.tension_loop.integral_limit_n + 50.0)
        assert max(abs(v) for v in cmd.torque_n_m) < torque_max
    assert d.ctl.counts["nonfinite"] == 0


@pytest.mark.parametrize("law", LAWS)
def test_fault_then_safe_commands_constant_pretension_torque(law: str) -> None:
    d = Driver(law)
    d.to_active()
    d.tick()
    cmd = d.tick(drives_ok=False, drive_fault="drive 1 fault 0x2310")
    assert d.state == State.FAULT
    assert "drive 1 fault 0x2310" in d.ctl.supervisor.cause
    _assert_passive_torque(cmd)
    cmd = d.tick()
    assert d.state == State.SAFE
    _assert_passive_torque(cmd)
    # SAFE stays, with the same command, whatever the sensors say
    for bad in (
        {},
        {"theta_x_rad": math.nan},
        {"tension_n": [math.nan] * 3},
        {"hoist_m": math.nan},
    ):
        cmd = d.tick(**bad)
        assert d.state == State.SAFE
        _assert_passive_torque(cmd)
    assert d.ctl.last.state == State.SAFE


@pytest.mark.parametrize("law", LAWS)
def test_operator_stop_ramps_to_pretension_then_idle(law: str) -> None:
    d = Driver(law)
    d.to_active()
    for _ in range(20):
        d.tick()
    d.ctl.request_stop(d.t)
    assert d.state == State.STOPPING
    n = 0
    while d.state == State.STOPPING:
        cmd = d.tick()
        n += 1
        assert _finite(cmd)
        assert n <= C.stop_ramp_s / DT + 2
    assert n == pytest.approx(C.stop_ramp_s / DT, abs=2)
    assert d.state == State.IDLE
    assert d.ctl.supervisor.transitions[-1].cause == "stopped"
    cmd = d.tick()
    assert cmd.enable is False


@pytest.mark.parametrize("dt", [0.0, -0.01, 10.0, math.nan, math.inf])
def test_a_bad_dt_gives_a_finite_command(dt: float) -> None:
    d = Driver("hold")
    d.to_active()
    d.k += 1
    cmd = d.ctl.tick(d.t, dt, d.feed.snap(d.t))
    assert d.state == State.ACTIVE
    assert _finite(cmd)


# --- non-finite values never reach the drives ------------------------------------------------


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("bad", [{"theta_x_rad": math.nan}, {"theta_y_rad": math.inf}])
def test_non_finite_angle_holds_with_finite_torques(law: str, bad: dict) -> None:
    d = Driver(law)
    d.to_active()
    for i in range(100):
        cmd = d.tick(**bad)
        assert _finite(cmd)
        assert cmd.enable and cmd.mode == DriveMode.TORQUE
        assert d.state in (State.HOLD, State.FAULT, State.SAFE)
        if i == 0:
            assert d.state == State.HOLD
            assert "swing-angle sensor implausible" in d.ctl.supervisor.cause
    assert d.state == State.HOLD  # load cells fine: the cables hold the pretension


NAN_VIEW = EstimateView(math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)


# the laws that read the swing estimate (pretension puts no demand on the cables at all)
ESTIMATE_LAWS = [name for name in LAWS if name != "pretension"]


@pytest.mark.parametrize("law", ESTIMATE_LAWS)
def test_non_finite_estimate_in_active_faults_with_finite_torques(law: str, monkeypatch) -> None:
    d = Driver(law)
    d.to_active()
    d.tick()
    monkeypatch.setattr(d.ctl.estimator, "step", lambda dt, zx, zy: NAN_VIEW)
    cmd = d.tick()
    # the tick that finds the NaN sends the safe command at once and reports it; the supervisor
    # judges it at the next tick (FAULT, one tick), then SAFE - every command the safe one
    t_found = d.t
    assert d.state == State.ACTIVE
    assert d.ctl.outcome.refused == "non-finite force from the anti-swing law"
    assert d.ctl.counts["nonfinite"] == 1
    _assert_passive_torque(cmd)
    cmd = d.tick()
    assert d.state == State.FAULT
    _assert_passive_torque(cmd)
    cmd = d.tick()
    assert d.state == State.SAFE
    _assert_passive_torque(cmd)
    fault, safe = list(d.ctl.supervisor.transitions)[-2:]
    assert (fault.source, fault.target) == (State.ACTIVE, State.FAULT)
    assert fault.cause == "non-finite force from the anti-swing law"
    assert fault.t_s == pytest.approx(t_found + DT)
    assert (safe.source, safe.target) == (State.FAULT, State.SAFE)
    assert safe.t_s == pytest.approx(t_found + 2 * DT)


@pytest.mark.parametrize("law", LAWS)
def test_non_finite_estimate_in_hold_faults_with_finite_torques(law: str, monkeypatch) -> None:
    d = Driver(law)
    d.to_active()
    d.tick(crane_t_s=math.nan)
    assert d.state == State.HOLD
    monkeypatch.setattr(d.ctl.estimator, "step", lambda dt, zx, zy: NAN_VIEW)
    for _ in range(5):
        cmd = d.tick(crane_t_s=math.nan)
        assert _finite(cmd)
    assert d.state == State.SAFE
    assert "non-finite" in d.ctl.supervisor.transitions[-2].cause
    assert d.ctl.counts["nonfinite"] + d.ctl.counts["invalid_geometry"] >= 1


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize(
    "bad", [{"hoist_m": math.nan}, {"slew_rad": math.nan}, {"luff_rad": math.inf}]
)
def test_non_finite_crane_encoder_never_gives_a_non_finite_command(law: str, bad: dict) -> None:
    d = Driver(law)
    d.to_active()
    for _ in range(5):
        cmd = d.tick(**bad)
        assert _finite(cmd)
    assert d.state in (State.HOLD, State.FAULT, State.SAFE)


def test_non_finite_crane_encoder_stops_the_law_without_feedforward() -> None:
    tl = C.tension_loop.model_copy(update={"feedforward": False})
    d = Driver("acat", rig=_rig_with(tension_loop=tl))
    d.to_active()
    for _ in range(5):
        d.tick(hoist_m=math.nan)
    assert d.state in (State.HOLD, State.FAULT, State.SAFE)


# --- the order of a tick: one judgement, the command built for its state ---------------------


@pytest.mark.parametrize("law", LAWS)
def test_every_tick_records_the_state_its_command_was_built_for(law: str) -> None:
    """Through start, ramp, ACTIVE, HOLD, recovery and stop, the state after each tick is the
    one its command was built for (a finished ramp changes the state at the next tick)."""
    d = Driver(law)
    d.ctl.start(0.0)
    seen = []

    def tick(**bad) -> DriveCommand:
        cmd = d.tick(**bad)
        assert d.ctl.last.state == d.state
        seen.append(d.state)
        return cmd

    for _ in range(40):
        cmd = tick()
    assert d.state == State.ACTIVE
    for _ in range(5):
        tick(swing_t_s=math.nan)
    assert d.state == State.HOLD
    for _ in range(round(1.2 / DT)):
        tick()
    assert d.state == State.ACTIVE
    d.ctl.request_stop(d.t)
    while True:
        cmd = tick()
        if d.state != State.STOPPING:
            break
        assert cmd.enable and cmd.mode == DriveMode.TORQUE  # the ramp's commands, to its end
    assert d.state == State.IDLE
    assert cmd.enable is False  # the tick that is IDLE disables the drives
    ramp_end = seen.index(State.ACTIVE) - 1
    assert seen[ramp_end] == State.PRETENSION
    # the ramp's last PRETENSION tick commands the whole pretension set
    assert seen.count(State.PRETENSION) == round(C.pretension_ramp_s / DT) + 2


def test_the_supervisor_is_asked_once_per_tick(monkeypatch) -> None:
    d = Driver("hold")
    calls = []
    judge = d.ctl.supervisor.judge

    def counting(*args, **kwargs):
        calls.append(d.t)
        return judge(*args, **kwargs)

    monkeypatch.setattr(d.ctl.supervisor, "judge", counting)
    d.to_active()
    for _ in range(10):
        d.tick()
    d.tick(tension_n=[20.0, 500.0, 20.0])  # overload: FAULT
    d.tick()  # SAFE
    assert len(calls) == d.k
    assert d.state == State.SAFE


@pytest.mark.parametrize("law", LAWS)
def test_a_failed_hal_read_faults_with_the_safe_command(law: str) -> None:
    d = Driver(law)
    d.to_active()
    d.k += 1
    cmd = d.ctl.tick(d.t, DT, d.feed.snap(d.t), read_status=Status.ERROR)
    assert d.state == State.FAULT
    assert d.ctl.supervisor.cause == "HAL read failed (ERROR)"
    _assert_passive_torque(cmd)
    assert d.ctl.hal_errors == {"read": 1, "write": 0}


@pytest.mark.parametrize("law", LAWS)
def test_a_failed_hal_write_is_judged_at_the_next_tick(law: str) -> None:
    d = Driver(law)
    d.to_active()
    d.k += 1
    cmd = d.ctl.tick(d.t, DT, d.feed.snap(d.t), write_status=Status.ERROR)
    assert d.state == State.FAULT
    assert "HAL write failed" in d.ctl.supervisor.cause
    _assert_passive_torque(cmd)
    assert d.ctl.hal_errors == {"read": 0, "write": 1}


def test_hal_errors_are_counted_in_every_state() -> None:
    d = Driver("hold")
    for k in range(1, 4):
        d.ctl.tick(k * DT, DT, d.feed.snap(k * DT), Status.ERROR, Status.ERROR)
    assert d.state == State.IDLE  # IDLE judges nothing, but the errors are counted
    assert d.ctl.hal_errors == {"read": 3, "write": 3}


def test_a_saturated_ship_rate_does_not_reach_the_hold_law() -> None:
    """+-327.67 deg/s is the ship sensor's INTEGER16 full scale: before the bound, the hold law
    took it as true and pulled cable 2 to 379 N before the overload check fired."""
    d = Driver("hold")
    d.to_active()
    for _ in range(round(0.5 / DT)):
        d.tick()
    before = d.ctl.last.target_tension_n
    peak = 0.0
    for _ in range(round(0.5 / DT)):
        d.tick(roll_rate_rad_s=math.radians(327.67))
        assert d.state == State.HOLD
        assert d.ctl.last.force_demand_n == (0.0, 0.0)
        peak = max(peak, *d.ctl.last.target_tension_n)
    assert "ship motion sensor implausible: roll rate 327.7" in d.ctl.supervisor.cause
    assert peak <= max(*before, LIM.t_pre_n) + 1e-9  # only towards the pretension
    assert d.ctl.last.target_tension_n == pytest.approx((LIM.t_pre_n,) * 3)


def test_an_implausible_load_cell_faults() -> None:
    d = Driver("acat")
    d.to_active()
    cmd = d.tick(tension_n=[20.0, 20.0, -RIG.sensors.load_cell.range_n - 1.0])
    assert d.state == State.FAULT
    assert d.ctl.supervisor.cause.startswith("load cell 3 implausible")
    _assert_passive_torque(cmd)


def test_the_controller_takes_the_law_from_the_table(monkeypatch) -> None:
    """The controller takes the law from LAWS by name: a law that asks for nothing gives no
    demand."""
    still = Law(force=lambda x: (0.0, 0.0), allocate=allocate_min_norm)
    monkeypatch.setitem(LAWS, "still", still)
    d = Driver("still", Feed(lambda t: (0.05 * math.sin(3.0 * t), 0.0)))
    d.to_active()
    for _ in range(50):
        d.tick()
        assert d.ctl.last.force_demand_n == (0.0, 0.0)
    assert d.state == State.ACTIVE


def test_pretension_targets_stay_within_the_tension_limit() -> None:
    d = Driver("acat")
    d.ctl.start(0.0)
    for _ in range(10):
        cmd = d.tick(tension_n=[20.0, 400.0, 20.0])
        assert max(d.ctl.last.target_tension_n) <= LIM.t_max_n
        assert max(cmd.torque_n_m) <= RIG.winch.torque_limit_n_m


# --- the laws ----------------------------------------------------------------------------------


@pytest.mark.parametrize("rate", [(0.3, -0.2), (-0.05, 0.0), (0.0, 1.0), (1e-4, -1e-4)])
def test_acat_force_opposes_the_swing_rate(rate: tuple[float, float]) -> None:
    k = (C.acat.k_x_s, C.acat.k_y_s)
    f = acat_force(M, G, k[0], k[1], rate[0], rate[1])
    for i in range(2):
        assert f[i] == pytest.approx(-k[i] * M * G * rate[i], rel=1e-12, abs=1e-12)
        assert f[i] * rate[i] <= 0.0
        if rate[i] != 0.0:
            assert f[i] * rate[i] < 0.0


def test_controller_acat_demand_opposes_the_true_swing_rate() -> None:
    amp, w = math.radians(3.0), 2 * math.pi / 2.0
    d = Driver("acat", Feed(lambda t: (amp * math.sin(w * t), 0.7 * amp * math.cos(w * t))))
    d.to_active()
    for _ in range(round((C.engage_ramp_s + 0.5) / DT)):
        d.tick()
    checked = 0
    for _ in range(round(2.0 / DT)):
        d.tick()
        rec = d.ctl.last
        assert d.state == State.ACTIVE
        # the demand is the law applied to the estimated rate, at full weight after the ramp
        expected = acat_force(M, G, C.acat.k_x_s, C.acat.k_y_s, rec.rate_x_rad_s, rec.rate_y_rad_s)
        assert rec.force_demand_n == pytest.approx(expected, rel=1e-12, abs=1e-9)
        # and it opposes the TRUE rate wherever that is clearly non-zero
        t = d.t
        true_rate = (amp * w * math.cos(w * t), -0.7 * amp * w * math.sin(w * t))
        for i in range(2):
            if abs(true_rate[i]) > 0.3 * amp * w:
                assert rec.force_demand_n[i] * true_rate[i] < 0.0
                checked += 1
    assert checked > 400


def test_engage_ramp_fades_the_demand_in() -> None:
    amp, w = math.radians(3.0), 2 * math.pi / 2.0
    d = Driver("acat", Feed(lambda t: (amp * math.sin(w * t + 1.0), 0.0)))
    d.to_active()  # its last tick is the law's first: weight 0
    t_engage = d.t
    assert d.ctl.last.force_demand_n == (0.0, 0.0) or C.engage_ramp_s == 0.0
    for _ in range(round(C.engage_ramp_s / DT) + 2):
        d.tick()
        rec = d.ctl.last
        weight = min(1.0, (d.t - t_engage) / C.engage_ramp_s) if C.engage_ramp_s > 0 else 1.0
        full = acat_force(M, G, C.acat.k_x_s, C.acat.k_y_s, rec.rate_x_rad_s, rec.rate_y_rad_s)
        assert rec.force_demand_n[0] == pytest.approx(weight * full[0], rel=1e-9, abs=1e-12)


def test_hold_force_is_feedforward_minus_stiffness_and_damping() -> None:
    f = hold_force(600.0, 150.0, (0.02, -0.01), (0.1, 0.3), (5.0, -7.0))
    assert f == pytest.approx((5.0 - 600 * 0.02 - 150 * 0.1, -7.0 + 600 * 0.01 - 150 * 0.3))
    assert finite2(f)
    assert not finite2((math.nan, 0.0)) and not finite2((0.0, math.inf))


def _q(roll: float, pitch: float) -> np.ndarray:
    """Q = R_y(pitch) R_x(roll), written out here independently of ppcdm_ctrl.model.rotation."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return ry @ rx


@pytest.mark.parametrize(
    ("roll_deg", "pitch_deg"), [(5.0, 0.0), (0.0, 5.0), (3.0, -4.0), (-10.0, 7.0), (0.0, 0.0)]
)
def test_deck_feedforward_on_a_still_tilted_deck_is_gravity_along_the_deck(
    roll_deg: float, pitch_deg: float
) -> None:
    roll, pitch = math.radians(roll_deg), math.radians(pitch_deg)
    up_in_ship = _q(roll, pitch).T @ np.array([0.0, 0.0, 1.0])  # inertial up, ship axes
    expected = M * G * up_in_ship[:2]
    for hold_point in ((0.0, 0.6, 0.0), (0.3, -0.2, 1.5)):  # no effect on a still deck
        ff = deck_feedforward(M, G, hold_point, roll, 0.0, 0.0, pitch, 0.0, 0.0)
        assert ff == pytest.approx(tuple(expected), abs=1e-9)
    # small angles: m g (-pitch, roll)
    if abs(roll_deg) <= 5 and abs(pitch_deg) <= 5:
        assert ff[0] == pytest.approx(-M * G * pitch, rel=0.01, abs=1e-9)
        assert ff[1] == pytest.approx(M * G * roll, rel=0.01, abs=1e-9)


def test_deck_feedforward_on_a_moving_deck_matches_finite_differences() -> None:
    """m (Q^T Q'' s + g Q^T e_z), deck-plane part, with Q'' by central differences."""
    a_r, w_r, a_p, w_p = 0.08, 1.3, 0.05, 0.9
    hold_point = np.array([0.1, 0.65, 0.78])

    def angles(t: float) -> tuple[float, float]:
        return a_r * math.sin(w_r * t), a_p * math.sin(w_p * t + 0.4)

    for t in (0.0, 0.7, 2.1, 5.3):
        roll, pitch = angles(t)
        h = 1e-4
        qdd = (_q(*angles(t + h)) - 2 * _q(*angles(t)) + _q(*angles(t - h))) / (h * h)
        q = _q(roll, pitch)
        expected = M * (q.T @ (qdd @ hold_point) + G * q.T @ np.array([0.0, 0.0, 1.0]))
        ff = deck_feedforward(
            M,
            G,
            tuple(hold_point),
            roll,
            a_r * w_r * math.cos(w_r * t),
            -a_r * w_r * w_r * math.sin(w_r * t),
            pitch,
            a_p * w_p * math.cos(w_p * t + 0.4),
            -a_p * w_p * w_p * math.sin(w_p * t + 0.4),
        )
        assert ff == pytest.approx(tuple(expected[:2]), rel=1e-5, abs=1e-5)


@pytest.mark.parametrize(("roll_deg", "pitch_deg"), [(4.0, 0.0), (0.0, -3.0), (2.5, 3.5)])
def test_controller_hold_demand_on_a_still_tilted_deck(roll_deg: float, pitch_deg: float) -> None:
    """Payload straight below the boom tip along the deck normal, deck tilted and still: the
    demand is the feed-forward alone, m g times the deck-plane part of the inertial up."""
    roll, pitch = math.radians(roll_deg), math.radians(pitch_deg)
    d = Driver("hold", Feed(roll=roll, pitch=pitch))
    d.to_active()
    for _ in range(round((C.engage_ramp_s + 0.2) / DT)):
        d.tick()
    assert d.state == State.ACTIVE
    up = _q(roll, pitch).T @ np.array([0.0, 0.0, 1.0])
    expected = (M * G * up[0], M * G * up[1]) if C.hold.feedforward else (0.0, 0.0)
    assert d.ctl.last.force_demand_n == pytest.approx(expected, abs=0.05)


def test_controller_hold_demand_pulls_a_displaced_payload_back() -> None:
    tx, ty = math.radians(2.0), math.radians(-3.0)
    d = Driver("hold", Feed(theta=lambda t: (tx, ty)))
    d.to_active()
    for _ in range(round((C.engage_ramp_s + 0.2) / DT)):
        d.tick()
    assert d.state == State.ACTIVE
    displacement = (H0 * math.sin(tx), H0 * math.cos(tx) * math.sin(ty))  # s - hold point
    k = C.hold.stiffness_n_m
    expected = (-k * displacement[0], -k * displacement[1])  # level deck: no feed-forward
    assert d.ctl.last.force_demand_n == pytest.approx(expected, abs=0.05)
    assert d.ctl.last.force_demand_n[0] < 0.0 < d.ctl.last.force_demand_n[1]


# --- the cable model against the plant ---------------------------------------------------------

IX = TRUTH_INDEX
L_COLS = [IX["L1_m"], IX["L2_m"], IX["L3_m"]]
LRATE_COLS = [IX["L1_rate_m_s"], IX["L2_rate_m_s"], IX["L3_rate_m_s"]]


def _model_vs_truth(scenario: Scenario, every: int) -> tuple[float, float, float]:
    """Feed the plant's TRUE angles, rates and joints to a CableModel at every *every*-th
    physics step; return the largest length error (m), rate error (m/s) and |rate| seen."""
    record = run_scenario(RIG, scenario).record
    model = CableModel(ARM, scenario.base_height_m)
    step = every * scenario.physics_dt_s
    hoist_rate = np.gradient(record[:, IX["H_m"]], scenario.physics_dt_s)
    err_l = err_r = rate_max = 0.0
    for k in range(0, len(record), every):
        r = record[k]
        geo = model.update(
            r[IX["theta_x_rad"]],
            r[IX["theta_y_rad"]],
            r[IX["theta_x_rate_rad_s"]],
            r[IX["theta_y_rate_rad_s"]],
            r[IX["H_m"]],
            hoist_rate[k],
            r[IX["slew_rad"]],
            r[IX["luff_rad"]],
            r[IX["roll_rad"]],
            r[IX["pitch_rad"]],
            step,
        )
        if k < 2 * every:  # the arm-tip rates need two samples of the joints
            continue
        err_l = max(err_l, float(np.max(np.abs(np.array(geo.lengths_m) - r[L_COLS]))))
        err_r = max(err_r, float(np.max(np.abs(np.array(geo.length_rates_m_s) - r[LRATE_COLS]))))
        rate_max = max(rate_max, float(np.max(np.abs(r[LRATE_COLS]))))
        # the cable directions (payload -> arm tip) and their inertial vertical parts
        e_pt, *tips = crane_points(
            ARM, r[IX["slew_rad"]], r[IX["luff_rad"]], scenario.base_height_m
        )
        tx, ty = r[IX["theta_x_rad"]], r[IX["theta_y_rad"]]
        u = np.array([math.sin(tx), math.cos(tx) * math.sin(ty), -math.cos(tx) * math.cos(ty)])
        s = e_pt + r[IX["H_m"]] * u
        q = _q(r[IX["roll_rad"]], r[IX["pitch_rad"]])
        for i in range(3):
            e = (tips[i] - s) / np.linalg.norm(tips[i] - s)
            assert (geo.a_matrix[0][i], geo.a_matrix[1][i]) == pytest.approx(tuple(e[:2]))
            assert geo.ez_inertial[i] == pytest.approx((q @ e)[2], abs=1e-9)
    return err_l, err_r, rate_max


@pytest.mark.parametrize(
    ("name", "update"),
    [
        ("free-swing", {"duration_s": 4.0}),
        ("table4-5deg", {"duration_s": 4.0, "initial": {"theta_x_deg": -4.0, "theta_y_deg": 6.0}}),
        ("table4-5deg", {"duration_s": 3.0, "base_height_m": 2.0}),
    ],
    ids=["free-swing", "table4-5deg", "table4-5deg base 2 m"],
)
def test_cable_model_matches_the_plant_with_a_still_crane(name: str, update: dict) -> None:
    base = load_scenario(name).model_dump()
    scenario = Scenario.model_validate({**base, **update})
    err_l, err_r, rate_max = _model_vs_truth(scenario, every=round(DT / scenario.physics_dt_s))
    assert rate_max > 0.05  # the cables do move
    assert err_l < 1e-9
    assert err_r < 1e-9


def test_cable_model_matches_the_plant_while_the_crane_moves() -> None:
    """Hoist, slew and luff at once; the arm-tip rates come from differences of the joints
    between ticks, so the rates agree to a fraction of a mm/s."""
    scenario = Scenario.model_validate(
        {
            "name": "crane-moves",
            "duration_s": 4.0,
            "initial": {"theta_x_deg": 3.0, "theta_y_deg": -2.0},
            "crane_motion": {
                "hoist": [{"start_s": 0.2, "duration_s": 2.5, "delta": 0.3}],
                "slew": [{"start_s": 0.5, "duration_s": 2.5, "delta": 30.0}],
                "luff": [{"start_s": 0.8, "duration_s": 2.5, "delta": -10.0}],
            },
        }
    )
    err_l, err_r, rate_max = _model_vs_truth(scenario, every=round(DT / scenario.physics_dt_s))
    assert rate_max > 0.1
    assert err_l < 1e-9
    assert err_r < 2e-3 * rate_max
