"""The safety supervisor: one state machine that owns every limit, with a cause per transition.

States and what the drives do in each:

* IDLE        drives disabled (brakes hold the drums).
* PRETENSION  drives enabled; tension targets ramp from what the cables carry to the pretension.
* ACTIVE      the anti-swing law runs; tensions within [t_min, t_max] and the lift limit.
* HOLD        the law is off, the cables hold the pretension under tension control. Entered when
              the swing estimate cannot be trusted (angle sensor stale, frozen or implausible,
              crane or ship data stale, swing beyond max_swing); back to ACTIVE once the cause has
              been clear for ``recover_s``.
* STOPPING    an operator stop: targets ramp down to the pretension, then IDLE.
* FAULT       a condition under which tension control itself is unsafe (load cell stale or
              implausible, a slack or overloaded cable, a drive fault, a non-finite command);
              lasts one tick, then SAFE.
* SAFE        the defined safe state: the drives switch to constant torque r T_pre (cyclic
              synchronous torque), so every cable is kept taut at the pretension by the motor
              alone, with no load cell and no law in the loop. Latched until ``reset()``.

The supervisor only judges values already in memory; it does no I/O and allocates nothing in
``check`` (transitions are rare and go to a bounded deque).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

from hal.types import SensorSnapshot
from ppcdm_ctrl.model.params import Limits


class State(enum.IntEnum):
    IDLE = 0
    PRETENSION = 1
    ACTIVE = 2
    HOLD = 3
    STOPPING = 4
    FAULT = 5
    SAFE = 6


@dataclass(frozen=True, slots=True)
class Transition:
    """One state change: when (controller time, s), from, to, and why."""

    t_s: float
    source: State
    target: State
    cause: str


IMPLAUSIBLE_ANGLE_RAD = math.radians(80.0)
RECOVER_S = 1.0
STARTUP_TIMEOUT_S = 2.0  # PRETENSION waits this long for every sensor's first sample


class Supervisor:
    """Judges each tick's snapshot and command and decides the state."""

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        self.state = State.IDLE
        self.transitions: deque[Transition] = deque(maxlen=256)
        self.n_transitions = 0  # all ever made (the deque keeps the last 256)
        self.cause = "start-up"
        self._hold_clear_since = math.nan
        self._last_angles = (math.nan, math.nan)
        self._angles_same_since = math.nan
        self.counts = {"nonfinite": 0, "hold": 0, "fault": 0}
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

    def start(self, now_s: float) -> None:
        """Operator start: IDLE -> PRETENSION."""
        if self.state == State.IDLE:
            self._start_s = now_s
            self._go(now_s, State.PRETENSION, "start requested")

    def pretensioned(self, now_s: float) -> None:
        """The controller reports the pretension ramp done: PRETENSION -> ACTIVE."""
        if self.state == State.PRETENSION:
            self._go(now_s, State.ACTIVE, "pretension reached")

    def request_stop(self, now_s: float, cause: str = "stop requested") -> None:
        """Operator stop: ramp down (STOPPING); from IDLE/SAFE nothing to do."""
        if self.state in (State.PRETENSION, State.ACTIVE, State.HOLD):
            self._go(now_s, State.STOPPING, cause)

    def stopped(self, now_s: float) -> None:
        """The stop ramp is done: STOPPING -> IDLE."""
        if self.state == State.STOPPING:
            self._go(now_s, State.IDLE, "stopped")

    def reset(self, now_s: float) -> None:
        """Operator reset after SAFE: back to IDLE (the drives then need a new start)."""
        if self.state == State.SAFE:
            self._go(now_s, State.IDLE, "reset by operator")

    def fault(self, now_s: float, cause: str) -> None:
        """Any component reports a condition that makes tension control unsafe."""
        if self.state not in (State.FAULT, State.SAFE, State.IDLE):
            self._go(now_s, State.FAULT, cause)

    # --- the per-tick judgement -------------------------------------------------------------
    def check(self, now_s: float, snap: SensorSnapshot, measured_ok: bool = True) -> State:
        """Judge the snapshot at controller time *now_s*; returns the state for this tick."""
        st = self.state
        if st == State.FAULT:
            self._go(now_s, State.SAFE, f"safe state after: {self.cause}")
            return self.state
        if st in (State.SAFE, State.IDLE):
            return st
        lim = self.limits
        hard = self._hard_fault(now_s, snap, lim)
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

    def _hard_fault(self, now_s: float, snap: SensorSnapshot, lim: Limits) -> str:
        """Conditions that end tension control: FAULT -> SAFE."""
        self._stale_cause = False
        if not snap.drives_ok:
            return f"drive fault: {snap.drive_fault or 'not operation enabled'}"
        age = now_s - snap.load_t_s
        if not age <= lim.stale_after_s:  # NaN (never received) counts as stale
            self._stale_cause = True
            return f"load cells stale ({_age(age)})"
        tensions = snap.tension_n
        t_max = lim.t_max_n + lim.overload_margin_n
        for i in range(3):
            t = tensions[i]
            if not math.isfinite(t):
                return f"load cell {i + 1} implausible ({t})"
            if t > t_max:
                return f"cable {i + 1} overloaded ({t:.1f} N > {t_max:.1f} N)"
            if self.state in (State.ACTIVE, State.HOLD) and t < lim.slack_margin_n:
                return f"cable {i + 1} slack ({t:.1f} N < {lim.slack_margin_n:.1f} N)"
        if not math.isfinite(snap.lift_tension_n):
            return "lifting-cable load cell implausible"
        return ""

    def _soft_fault(self, now_s: float, snap: SensorSnapshot, lim: Limits) -> str:
        """Conditions under which the law must not run (HOLD)."""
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
        crane = (snap.hoist_m, snap.slew_rad, snap.luff_rad)
        if not all(math.isfinite(v) for v in crane) or not snap.hoist_m > 0.0:
            return f"crane encoders implausible ({crane})"
        # every law uses roll and pitch (cable directions, lift limit); hold also its rates
        if not now_s - snap.ship_t_s <= lim.stale_after_s:
            return f"ship motion sensor stale ({_age(now_s - snap.ship_t_s)})"
        ship = (snap.roll_rad, snap.pitch_rad, snap.roll_rate_rad_s, snap.pitch_rate_rad_s)
        if not all(math.isfinite(v) for v in ship):
            return f"ship motion sensor implausible ({ship})"
        return ""


def _age(age_s: float) -> str:
    return "never received" if math.isnan(age_s) else f"{1000 * age_s:.0f} ms old"
