"""The safety supervisor: one state machine that owns every limit, with a cause per transition.

States and what the drives do in each:

* IDLE        drives disabled (brakes hold the drums).
* PRETENSION  drives enabled; tension targets ramp from what the cables carry to the pretension.
* ACTIVE      the anti-swing law runs; tensions within [t_min, t_max] and the lift limit.
* HOLD        the law is off, the cables hold the pretension under tension control. Entered when
              the swing estimate cannot be trusted (angle sensor stale, frozen or implausible,
              crane or ship data stale or implausible, swing beyond max_swing); back to ACTIVE
              once the cause has been clear for ``recover_s``.
* STOPPING    an operator stop: targets ramp down to the pretension, then IDLE.
* FAULT       a condition under which tension control itself is unsafe (load cell stale or
              implausible, a slack or overloaded cable, a drive fault, a failed HAL read or
              write, a command the controller could not compute); lasts one tick, then SAFE.
* SAFE        the defined safe state: the drives switch to constant torque r T_pre (cyclic
              synchronous torque), so every cable is kept taut at the pretension by the motor
              alone, with no load cell and no law in the loop. Latched until ``reset()``.
* DEGRADED    one drive was lost (its fault is the only thing wrong; its brake holds its
              cable's length) and ``controller.supervisor.on_drive_loss`` is ``degraded``: the
              law goes on with the two healthy cables (FAULT lasts one tick, then DEGRADED
              instead of SAFE). Latched like SAFE until ``reset()``; anything else going wrong
              (another drive, a slack or overloaded cable, untrusted swing data, a stop) is a
              FAULT, then SAFE.

One judgement per tick, :meth:`Supervisor.judge`, from what the tick read (the snapshot and the
HAL read status) and what the ticks before produced (the last write's status and the
controller's :class:`Outcome`: a ramp that finished, a command it could not send). Every
channel is judged against plausibility bounds (:class:`SensorRanges`, ``controller.limits``):
an implausible load cell is a FAULT, implausible swing, ship or crane data a HOLD. Operator
requests (start, stop, reset) come between ticks.

The supervisor only judges values already in memory; it does no I/O and allocates nothing in
``judge`` (transitions are rare and go to a bounded deque).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

from hal.types import SensorSnapshot, Status
from ppcdm_ctrl.model.params import CraneGeometry, DriveLoss, Limits, Payload, Rig, field_range


class State(enum.IntEnum):
    IDLE = 0
    PRETENSION = 1
    ACTIVE = 2
    HOLD = 3
    STOPPING = 4
    FAULT = 5
    SAFE = 6
    DEGRADED = 7


@dataclass(frozen=True, slots=True)
class Transition:
    """One state change: when (controller time, s), from, to, and why."""

    t_s: float
    source: State
    target: State
    cause: str


@dataclass(slots=True)
class Outcome:
    """What the controller's tick produced that the supervisor judges at the next tick."""

    finished: State | None = None  # the PRETENSION or STOPPING ramp reached its end
    refused: str = ""  # why the tick sent the safe command instead of the one it computed

    def clear(self) -> None:
        self.finished = None
        self.refused = ""


@dataclass(frozen=True, slots=True)
class SensorRanges:
    """What the load cells and crane encoders can plausibly read (SI units, radians).

    The load-cell ranges are ``sensors.load_cell.range_n`` / ``lift_range_n``; the crane's are
    the ranges the config schema allows for the slew, luff and hoist length.
    """

    load_cell_n: float
    lift_cell_n: float
    slew_rad: tuple[float, float]
    luff_rad: tuple[float, float]
    hoist_m: tuple[float, float]

    @classmethod
    def from_rig(cls, rig: Rig) -> SensorRanges:
        cell = rig.sensors.load_cell
        slew = field_range(CraneGeometry, "slew_deg")
        luff = field_range(CraneGeometry, "luff_deg")
        return cls(
            load_cell_n=cell.range_n,
            lift_cell_n=cell.lift_range_n,
            slew_rad=(math.radians(slew[0]), math.radians(slew[1])),
            luff_rad=(math.radians(luff[0]), math.radians(luff[1])),
            hoist_m=field_range(Payload, "hoist_length_m"),
        )


IMPLAUSIBLE_ANGLE_RAD = math.radians(80.0)
RECOVER_S = 1.0
STARTUP_TIMEOUT_S = 2.0  # PRETENSION waits this long for every sensor's first sample
NO_OUTCOME = Outcome()


class Supervisor:
    """Judges each tick's snapshot, HAL statuses and the controller's outcome; decides the state."""

    def __init__(
        self, limits: Limits, ranges: SensorRanges, on_drive_loss: DriveLoss = "safe"
    ) -> None:
        self.limits = limits
        self.ranges = ranges
        self.on_drive_loss: DriveLoss = on_drive_loss
        # the cable index (0..2) of the drive lost: set with the FAULT that leads to DEGRADED
        self.lost_drive = -1
        self.state = State.IDLE
        self.transitions: deque[Transition] = deque(maxlen=256)
        self.n_transitions = 0  # all ever made (the deque keeps the last 256)
        self.cause = "start-up"
        self._hold_clear_since = math.nan
        self._last_angles = (math.nan, math.nan)
        self._angles_same_since = math.nan
        self.counts = {"hold": 0, "fault": 0}
        self._start_s = math.nan
        self._stale_cause = False
        self.waiting = ""  # in PRETENSION: what the start-up still waits for

    # --- transitions ------------------------------------------------------------------------
    def _go(self, now_s: float, target: State, cause: str) -> None:
        if target == self.state:
            return
        self.transitions.append(Transition(now_s, self.state, target, cause))
        self.n_transitions += 1
        self.state = target
        self.cause = cause
        if target == State.HOLD:
            self.counts["hold"] += 1
        elif target == State.FAULT:
            self.counts["fault"] += 1
        elif target == State.IDLE:
            self.lost_drive = -1

    # --- operator requests (between ticks) --------------------------------------------------
    def start(self, now_s: float) -> None:
        """Operator start: IDLE -> PRETENSION."""
        if self.state == State.IDLE:
            self._start_s = now_s
            self._go(now_s, State.PRETENSION, "start requested")

    def request_stop(self, now_s: float, cause: str = "stop requested") -> None:
        """Operator stop: ramp down (STOPPING); from DEGRADED straight to SAFE (no ramp with a
        cable lost; the fault stays latched); from IDLE/SAFE nothing to do."""
        if self.state in (State.PRETENSION, State.ACTIVE, State.HOLD):
            self._go(now_s, State.STOPPING, cause)
        elif self.state == State.DEGRADED:
            lost = self.lost_drive + 1
            self._go(now_s, State.SAFE, f"safe state on {cause} in DEGRADED (cable {lost} lost)")

    def reset(self, now_s: float) -> None:
        """Operator reset after SAFE or DEGRADED: back to IDLE (the drives then need a new
        start; a drive still at fault fails that start-up)."""
        if self.state in (State.SAFE, State.DEGRADED):
            self._go(now_s, State.IDLE, "reset by operator")

    # --- the per-tick judgement -------------------------------------------------------------
    def judge(
        self,
        now_s: float,
        snap: SensorSnapshot,
        read_status: Status = Status.OK,
        write_status: Status = Status.OK,
        outcome: Outcome = NO_OUTCOME,
    ) -> State:
        """Decide the state this tick's command is built for, at controller time *now_s*.

        In this order: FAULT becomes SAFE; IDLE and SAFE stay; the controller's *outcome* of
        the last tick (a command it refused: FAULT; a finished ramp: ACTIVE or IDLE); then the
        snapshot with the HAL read status of this tick and the write status of the last one.
        """
        st = self.state
        if st == State.FAULT:
            if self.lost_drive >= 0:
                self._go(now_s, State.DEGRADED, f"degraded after: {self.cause}")
            else:
                self._go(now_s, State.SAFE, f"safe state after: {self.cause}")
            return self.state
        if st in (State.SAFE, State.IDLE):
            return st
        if st == State.DEGRADED:
            return self._judge_degraded(now_s, snap, read_status, write_status, outcome)
        if outcome.refused:
            self._go(now_s, State.FAULT, outcome.refused)
            return self.state
        if outcome.finished is not None and outcome.finished == st:
            if st == State.STOPPING:
                self._go(now_s, State.IDLE, "stopped")
                return self.state
            self._go(now_s, State.ACTIVE, "pretension reached")
            st = self.state
        lim = self.limits
        hard = self._hard_fault(now_s, snap, read_status, write_status, lim)
        if st == State.PRETENSION:
            # start-up: wait (do not ramp) until every sensor has spoken, for a bounded time;
            # anything else that is wrong (an overload, a drive fault) is a fault at once
            if hard and not self._stale_cause:
                self._go(now_s, State.FAULT, hard)
                return self.state
            soft = self._soft_fault(now_s, snap, lim)
            self.waiting = hard or soft
            if self.waiting and now_s - self._start_s > STARTUP_TIMEOUT_S:
                self._go(now_s, State.FAULT, f"start-up timed out: {self.waiting}")
            return self.state
        if hard:
            if self._degrade(snap, st):
                self.lost_drive = int(snap.lost_drive)  # a replayed record holds a float
            self._go(now_s, State.FAULT, hard)
            return self.state
        soft = self._soft_fault(now_s, snap, lim)
        if st == State.ACTIVE and soft:
            self._go(now_s, State.HOLD, soft)
            self._hold_clear_since = math.nan
        elif st == State.HOLD:
            if soft:
                self._hold_clear_since = math.nan
                self.cause = soft
            elif math.isnan(self._hold_clear_since):
                self._hold_clear_since = now_s
            elif now_s - self._hold_clear_since >= RECOVER_S:
                self._go(now_s, State.ACTIVE, "swing data trustworthy again")
        return self.state

    def _degrade(self, snap: SensorSnapshot, st: State) -> bool:
        """This hard fault is one drive lost, and the rig file asks for DEGRADED then."""
        return (
            self.on_drive_loss == "degraded"
            and st in (State.ACTIVE, State.HOLD)
            and not snap.drives_ok
            and 0 <= snap.lost_drive < 3
        )

    def _judge_degraded(
        self,
        now_s: float,
        snap: SensorSnapshot,
        read_status: Status,
        write_status: Status,
        outcome: Outcome,
    ) -> State:
        """DEGRADED: the lost drive's fault is expected; anything else is a FAULT (then SAFE)."""
        lost = self.lost_drive
        if outcome.refused:
            cause = outcome.refused
        else:
            cause = self._hard_fault(now_s, snap, read_status, write_status, self.limits)
            cause = cause or self._soft_fault(now_s, snap, self.limits)
        if cause:
            self.lost_drive = -1  # a second fault: SAFE, not DEGRADED again
            self._go(now_s, State.FAULT, f"{cause} (in DEGRADED, cable {lost + 1} lost)")
        return self.state

    def _hard_fault(
        self,
        now_s: float,
        snap: SensorSnapshot,
        read_status: Status,
        write_status: Status,
        lim: Limits,
        exempt_lost: bool = True,
    ) -> str:
        """Conditions that end tension control: FAULT -> SAFE. In DEGRADED the lost drive's
        fault (and its cable's slack) is expected, unless *exempt_lost* is off."""
        self._stale_cause = False
        degraded = self.state == State.DEGRADED and exempt_lost
        lost = self.lost_drive if degraded else -1
        if not snap.drives_ok and not (degraded and snap.lost_drive == lost):
            return f"drive fault: {snap.drive_fault or 'not operation enabled'}"
        if read_status != Status.OK:
            return f"HAL read failed ({_status_name(read_status)})"
        if write_status != Status.OK:
            return f"HAL write failed ({_status_name(write_status)}, the last command)"
        if snap.sensor_fault and snap.sensor_fault_hard:  # a node's own report (EMCY, NMT)
            return f"sensor fault: {snap.sensor_fault}"
        age = now_s - snap.load_t_s
        if not age <= lim.stale_after_s:  # NaN (never received) counts as stale
            self._stale_cause = True
            return f"load cells stale ({_age(age)})"
        tensions = snap.tension_n
        t_max = lim.t_max_n + lim.overload_margin_n
        t_range = self.ranges.load_cell_n
        for i in range(3):
            t = tensions[i]
            if not math.isfinite(t):
                return f"load cell {i + 1} implausible ({t})"
            if not -t_range <= t <= t_range:
                return f"load cell {i + 1} implausible ({t:.1f} N beyond +-{t_range:g} N)"
            if t > t_max:
                return f"cable {i + 1} overloaded ({t:.1f} N > {t_max:.1f} N)"
            taut = self.state in (State.ACTIVE, State.HOLD) or (degraded and i != lost)
            if taut and t < lim.slack_margin_n:
                return f"cable {i + 1} slack ({t:.1f} N < {lim.slack_margin_n:.1f} N)"
        lift, lift_range = snap.lift_tension_n, self.ranges.lift_cell_n
        if not math.isfinite(lift):
            return "lifting-cable load cell implausible"
        if not -lift_range <= lift <= lift_range:
            return f"lifting-cable load cell implausible ({lift:.1f} N beyond +-{lift_range:g} N)"
        return ""

    def _soft_fault(self, now_s: float, snap: SensorSnapshot, lim: Limits) -> str:
        """Conditions under which the law must not run (HOLD)."""
        if snap.sensor_fault:  # a sensor node's warning (hard ones are judged above)
            return f"sensor warning: {snap.sensor_fault}"
        age = now_s - snap.swing_t_s
        if not age <= lim.stale_after_s:
            return f"swing-angle sensor stale ({_age(age)})"
        tx, ty = snap.theta_x_rad, snap.theta_y_rad
        if not (math.isfinite(tx) and math.isfinite(ty)) or max(abs(tx), abs(ty)) > (
            IMPLAUSIBLE_ANGLE_RAD
        ):
            return f"swing-angle sensor implausible ({tx!r}, {ty!r} rad)"
        if (tx, ty) != self._last_angles:
            self._last_angles = (tx, ty)
            self._angles_same_since = snap.swing_t_s
        elif snap.swing_t_s - self._angles_same_since > lim.freeze_after_s:
            return f"swing-angle sensor frozen (same value for > {lim.freeze_after_s:g} s)"
        max_swing = math.radians(lim.max_swing_deg)
        if max(abs(tx), abs(ty)) > max_swing:
            return f"swing beyond {lim.max_swing_deg:g} deg"
        if not now_s - snap.crane_t_s <= lim.stale_after_s:
            return f"crane encoders stale ({_age(now_s - snap.crane_t_s)})"
        crane = self._crane_implausible(snap)
        if crane:
            return crane
        # every law uses roll and pitch (cable directions, lift limit); hold also its rates
        if not now_s - snap.ship_t_s <= lim.stale_after_s:
            return f"ship motion sensor stale ({_age(now_s - snap.ship_t_s)})"
        return _ship_implausible(snap, lim)

    def _crane_implausible(self, snap: SensorSnapshot) -> str:
        crane = (snap.hoist_m, snap.slew_rad, snap.luff_rad)
        if not all(math.isfinite(v) for v in crane):
            return f"crane encoders implausible ({crane})"
        r = self.ranges
        if not r.hoist_m[0] <= snap.hoist_m <= r.hoist_m[1]:
            return (
                f"crane encoders implausible: hoist {snap.hoist_m:.3f} m outside "
                f"[{r.hoist_m[0]:g}, {r.hoist_m[1]:g}] m"
            )
        if not r.slew_rad[0] <= snap.slew_rad <= r.slew_rad[1]:
            return _angle_outside("slew", snap.slew_rad, r.slew_rad)
        if not r.luff_rad[0] <= snap.luff_rad <= r.luff_rad[1]:
            return _angle_outside("luff", snap.luff_rad, r.luff_rad)
        return ""


def _angle_outside(name: str, value_rad: float, bounds_rad: tuple[float, float]) -> str:
    lo, hi = (math.degrees(b) for b in bounds_rad)
    return (
        f"crane encoders implausible: {name} {math.degrees(value_rad):.1f} deg outside "
        f"[{lo:g}, {hi:g}] deg"
    )


def _ship_implausible(snap: SensorSnapshot, lim: Limits) -> str:
    ship = (snap.roll_rad, snap.pitch_rad, snap.roll_rate_rad_s, snap.pitch_rate_rad_s)
    if not all(math.isfinite(v) for v in ship):
        return f"ship motion sensor implausible ({ship})"
    max_angle = math.radians(lim.max_ship_angle_deg)
    max_rate = math.radians(lim.max_ship_rate_deg_s)
    if abs(snap.roll_rad) > max_angle or abs(snap.pitch_rad) > max_angle:
        return (
            f"ship motion sensor implausible: roll {math.degrees(snap.roll_rad):.1f}, pitch "
            f"{math.degrees(snap.pitch_rad):.1f} deg beyond +-{lim.max_ship_angle_deg:g} deg"
        )
    if abs(snap.roll_rate_rad_s) > max_rate or abs(snap.pitch_rate_rad_s) > max_rate:
        return (
            f"ship motion sensor implausible: roll rate {math.degrees(snap.roll_rate_rad_s):.1f}, "
            f"pitch rate {math.degrees(snap.pitch_rate_rad_s):.1f} deg/s beyond "
            f"+-{lim.max_ship_rate_deg_s:g} deg/s"
        )
    return ""


def _status_name(status: Status) -> str:
    return status.name if isinstance(status, Status) else repr(status)


def _age(age_s: float) -> str:
    return "never received" if math.isnan(age_s) else f"{1000 * age_s:.0f} ms old"
