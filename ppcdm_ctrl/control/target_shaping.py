"""The tension targets over time: pretension ramp on start, stop ramp, slew limit in between.

Between the allocator (what the cables should carry) and the tension loop (what the drives do),
the targets are shaped: PRETENSION ramps from what the cables carry to the pretension set,
STOPPING ramps from the last target down to the pretension, ACTIVE and HOLD slew-limit every
target so a jump in demand does not ring the cables. The shaper only reports that a ramp has
finished (:attr:`TargetShaper.finished`); the supervisor makes the transition at the next tick.
"""

from __future__ import annotations

import math

from ppcdm_ctrl.control.allocation import AllocationResult
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Controller

Vec3 = tuple[float, float, float]


class TargetShaper:
    """Shapes the allocator's tensions into this tick's targets; remembers the last one."""

    def __init__(self, cfg: Controller) -> None:
        self.cfg = cfg
        self._ramp_start_s = math.nan
        self._ramp_from: Vec3 = (0.0, 0.0, 0.0)
        self.last: Vec3 = (cfg.limits.t_pre_n,) * 3
        self.finished: State | None = None  # the state whose ramp ended this tick

    def as_measured(self, measured) -> Vec3:
        """Start-up, not every sensor has spoken: keep the cables as they are (within limits)."""
        self._ramp_start_s = math.nan
        self.finished = None
        lim = self.cfg.limits
        return tuple(
            min(max(t, lim.t_min_n), lim.t_max_n) if math.isfinite(t) else lim.t_min_n
            for t in measured
        )

    def shape(self, now_s: float, state: State, res: AllocationResult, measured) -> Vec3:
        """Pretension ramp in PRETENSION, stop ramp in STOPPING, else the slew-limited tensions."""
        cfg = self.cfg
        self.finished = None
        target = res.tensions_n
        ramp = None
        if state == State.PRETENSION:
            ramp = cfg.pretension_ramp_s
            if math.isnan(self._ramp_start_s):
                self._ramp_start_s = now_s
                self._ramp_from = tuple(
                    t if math.isfinite(t) else cfg.limits.t_min_n for t in measured
                )
        elif state == State.STOPPING:
            ramp = cfg.stop_ramp_s
            if math.isnan(self._ramp_start_s):
                self._ramp_start_s = now_s
                self._ramp_from = self.last
            target = res.pretension_n
        else:
            self._ramp_start_s = math.nan
            step = cfg.max_tension_rate_n_s * (1.0 / cfg.rate_hz)
            target = tuple(
                min(max(t, p - step), p + step) for t, p in zip(target, self.last, strict=True)
            )
        if ramp is not None:
            w = min(1.0, (now_s - self._ramp_start_s) / ramp)
            target = tuple(
                (1.0 - w) * a + w * b for a, b in zip(self._ramp_from, target, strict=True)
            )
            if w >= 1.0:
                self._ramp_start_s = math.nan
                self.finished = state
        self.last = target
        return target
