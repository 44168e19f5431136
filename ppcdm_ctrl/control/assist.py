"""Tension assist (paper Figs. 16-17): the cables take some of the weight off the lifting cable.

An integral on the lifting-cable load cell gives the extra vertical pull wanted; the allocator's
pretension is scaled so that its vertical pull grows by that much. It adds no horizontal force
(balanced mode) and is capped at half the lift limit, the allocator's own cap on the
pretension. It runs in ACTIVE and HOLD only.
"""

from __future__ import annotations

import math

from ppcdm_ctrl.control.allocation import AllocationLimits, pretension_tensions
from ppcdm_ctrl.control.cable_geometry import CableGeometry
from ppcdm_ctrl.model.params import Controller


class TensionAssist:
    """The assist's integral (:attr:`value_n`, the extra vertical pull) and the limits it gives."""

    def __init__(self, cfg: Controller, weight_n: float) -> None:
        self.cfg = cfg
        self.weight_n = weight_n
        self.value_n = 0.0

    def reset(self) -> None:
        self.value_n = 0.0

    def limits(
        self, base: AllocationLimits, lift_tension_n: float, dt: float, geo: CableGeometry
    ) -> AllocationLimits:
        """Integrate the lifting-cable error; *base* with the pretension raised to match."""
        a = self.cfg.assist
        if not a.enabled:
            self.value_n = 0.0
            return base
        if math.isfinite(lift_tension_n):
            goal = a.target_fraction * self.weight_n
            self.value_n += a.gain_per_s * dt * (lift_tension_n - goal)
        self.value_n = min(max(self.value_n, 0.0), 0.5 * base.lift_max_n)
        if self.value_n <= 0.0:
            return base
        pre = pretension_tensions(geo.a_matrix, geo.ez_inertial, base)
        ez = geo.ez_inertial
        lift = sum(e * t for e, t in zip(ez, pre.tensions_n, strict=True))
        if not lift > 0.0:
            return base
        t_pre = min(base.t_pre_n * (1.0 + self.value_n / lift), 0.5 * base.t_max_n)
        return AllocationLimits(
            t_min_n=base.t_min_n,
            t_max_n=base.t_max_n,
            lift_max_n=base.lift_max_n,
            t_pre_n=t_pre,
            pretension=base.pretension,
        )
