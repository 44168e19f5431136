"""The tension targets over time: pretension ramp on start, stop ramp, slew limit in between.

Between the allocator (what the cables should carry) and the tension loop (what the drives do),
the targets are shaped: PRETENSION ramps from what the cables carry to the pretension set,
STOPPING ramps from the last target down to the pretension, ACTIVE and HOLD slew-limit every
target so a jump in demand does not ring the cables. The shaper only reports that a ramp has
finished (:attr:`TargetShaper.finished`); the supervisor makes the transition at the next tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ppcdm_ctrl.control.allocation import AllocationResult
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Controller

Vec3 = tuple[float, float, float]
# the laws whose targets approach the floor and the lift limit slowly (:meth:`_approach`,
# :meth:`_ceiling`): ACAT's bracketing demand swings its targets between the bounds at the
# full slew rate. Hold's targets move smoothly; for it the approach changed no minimum
# (its undershoot comes from the deck's motion) but made it more sensitive to the transport
# (hoist-and-slew theta_y p-p +4.6 % through the bus against +1.9 % without). mpc plans steps
# of up to its own 2000 N/s slew: without the approach its true anti-swing tensions dipped to
# 5.5-6.1 N (sea-state-1/3, push) and its true vertical pull passed the limit by 0.5-0.8 %
# (table4-10deg, sea-state-3); with it >= 8.1 N and <= 97.9 % (docs/control.md)
APPROACH_LAWS = ("acat", "mpc")


class TargetShaper:
    """Shapes the allocator's tensions into this tick's targets; remembers the last one."""

    def __init__(self, cfg: Controller, law: str = "") -> None:
        self.cfg = cfg
        self.law = law  # the law that runs: mpc has its own slew limit (it plans the steps)
        self._ramp_start_s = math.nan
        self._ramp_from: Vec3 = (0.0, 0.0, 0.0)
        self.last: Vec3 = (cfg.limits.t_pre_n,) * 3
        self.finished: State | None = None  # the state whose ramp ended this tick

    def as_measured(self, measured: Sequence[float]) -> Vec3:
        """Start-up, not every sensor has spoken: keep the cables as they are (within limits)."""
        self._ramp_start_s = math.nan
        self.finished = None
        lo, hi = self.cfg.limits.t_min_n, self.cfg.limits.t_max_n
        return (
            _clamped(measured[0], lo, hi),
            _clamped(measured[1], lo, hi),
            _clamped(measured[2], lo, hi),
        )

    def _approach(self, t: Vec3) -> Vec3:
        """*t* with every falling target slowed near the floor (t_min, plus the slack guard's
        floor headroom): it falls at most (its distance to the floor)·(1 - exp(-dt / tau))
        plus ``arrival_rate_n_s``·dt per tick, tau = ``approach_s``.

        A target that falls at the full slew rate onto the floor makes the true tension
        undershoot it (one tick of latency, the drum's inertia on the stiff cable): measured
        5-12 N below with ACAT on sea-state-3. So it arrives at about the arrival rate; far
        above the floor (where the slew step is the smaller) and for small moves near it
        nothing changes."""
        cfg = self.cfg
        lim = cfg.limits
        tau = lim.approach_s
        if tau <= 0.0:
            return t
        floor = lim.t_min_n + (lim.floor_headroom_n if lim.slack_guard else 0.0)
        share = 1.0 - math.exp(-1.0 / (cfg.rate_hz * tau))
        step = lim.arrival_rate_n_s / cfg.rate_hz
        p = self.last
        return (
            _above(t[0], p[0], floor, share, step),
            _above(t[1], p[1], floor, share, step),
            _above(t[2], p[2], floor, share, step),
        )

    def _ceiling(self, t: Vec3, ez: Vec3, lift_max_n: float) -> Vec3:
        """*t* moved less far from the last target when its vertical pull ez·t rises toward
        *lift_max_n*: by at most share·(distance left) + the arrival step per tick, share and
        step as for the floor. The true pull overshoots a target pull that rises fast onto
        the limit (measured 11.5 N above it with ACAT on table4-10deg and sea-state-3)."""
        lim = self.cfg.limits
        tau = lim.approach_s
        p = self.last
        vp = ez[0] * p[0] + ez[1] * p[1] + ez[2] * p[2]
        vt = ez[0] * t[0] + ez[1] * t[1] + ez[2] * t[2]
        if tau <= 0.0 or not vt > vp:
            return t
        rate = self.cfg.rate_hz
        left = lift_max_n - vp
        hi = vp + lim.arrival_rate_n_s / rate
        if left > 0.0:
            hi += left * (1.0 - math.exp(-1.0 / (rate * tau)))
        if vt <= hi:
            return t
        a = (hi - vp) / (vt - vp)  # in (0, 1): the move scaled, its direction kept
        return (p[0] + a * (t[0] - p[0]), p[1] + a * (t[1] - p[1]), p[2] + a * (t[2] - p[2]))

    def shape(
        self,
        now_s: float,
        state: State,
        res: AllocationResult,
        measured: Sequence[float],
        ez: Vec3 | None = None,
        lift_max_n: float = math.inf,
    ) -> Vec3:
        """Pretension ramp in PRETENSION, stop ramp in STOPPING, else the slew-limited tensions
        (ACAT and mpc in ACTIVE: slowed near the floor and, given the cables' inertial
        vertical parts *ez*, near the lift limit *lift_max_n*; every law in DEGRADED: near the
        lift limit)."""
        cfg = self.cfg
        self.finished = None
        target = res.tensions_n
        ramp = None
        if state == State.PRETENSION:
            ramp = cfg.pretension_ramp_s
            if math.isnan(self._ramp_start_s):
                self._ramp_start_s = now_s
                lo = cfg.limits.t_min_n
                self._ramp_from = (
                    _finite_or(measured[0], lo),
                    _finite_or(measured[1], lo),
                    _finite_or(measured[2], lo),
                )
        elif state == State.STOPPING:
            ramp = cfg.stop_ramp_s
            if math.isnan(self._ramp_start_s):
                self._ramp_start_s = now_s
                self._ramp_from = self.last
            target = res.pretension_n
        else:
            self._ramp_start_s = math.nan
            if self.law == "mpc":
                target = _slewed(target, self.last, cfg.mpc.max_tension_rate_n_s / cfg.rate_hz)
            else:
                target = _slewed(target, self.last, cfg.max_tension_rate_n_s / cfg.rate_hz)
            if self.law in APPROACH_LAWS and state == State.ACTIVE:
                target = self._approach(target)
                if ez is not None:
                    target = self._ceiling(target, ez, lift_max_n)
            elif state == State.DEGRADED and ez is not None:
                # two stiff cables and a braked one: the true pull passed the limit by
                # 1.5-3 % (table4-10deg, sea-state-3) until the rising pull slowed near it too
                target = self._ceiling(target, ez, lift_max_n)
        if ramp is not None:
            w = min(1.0, (now_s - self._ramp_start_s) / ramp)
            a, b = self._ramp_from, target
            target = (
                (1.0 - w) * a[0] + w * b[0],
                (1.0 - w) * a[1] + w * b[1],
                (1.0 - w) * a[2] + w * b[2],
            )
            if w >= 1.0:
                self._ramp_start_s = math.nan
                self.finished = state
        self.last = target
        return target


def _slewed(t: Vec3, p: Vec3, step: float) -> Vec3:
    """*t* within *step* of the last target *p*, per cable."""
    return (
        min(max(t[0], p[0] - step), p[0] + step),
        min(max(t[1], p[1] - step), p[1] + step),
        min(max(t[2], p[2] - step), p[2] + step),
    )


def _above(t: float, p: float, floor: float, share: float, step: float) -> float:
    """*t*, but not more than share·(p - floor) + step below the last target *p*."""
    lo = p - step - (share * (p - floor) if p > floor else 0.0)
    return t if t >= lo else lo


def _finite_or(t: float, default: float) -> float:
    """*t*, or *default* when it is not finite (a cable not measured)."""
    return t if math.isfinite(t) else default


def _clamped(t: float, lo: float, hi: float) -> float:
    """*t* within [lo, hi]; *lo* when it is not finite."""
    return min(max(t, lo), hi) if math.isfinite(t) else lo
