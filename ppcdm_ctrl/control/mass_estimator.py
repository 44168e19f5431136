"""Online payload mass from the vertical balance of the four load cells.

The payload's inertial vertical force balance (rigid lifting cable, cables I-III pulling
towards their arm tips):

    m (g + z'') = T_lift v_lift + Σ T_i v_i

with v the inertial vertical part of each cable's unit vector from the payload (the lifting
cable's is -u; the anti-swing cables' are the cable model's ``ez_inertial``) and z'' the
payload's vertical acceleration: the hold point's (the deck's rotation, Q'' s) plus the swing's
centripetal part H (θ'x² + θ'y²). Each
tick's m is low-passed (time constant ``time_constant_s``) and bounded to
[min_fraction, max_fraction] x the config's mass.

Not trusted (the estimate holds, ``frozen`` counts it) while a load cell, angle or hoist
reading is missing or not finite, the lifting cable pulls less than half the config weight
from above (v_lift <= 0.5 or the sum <= 0), a swing rate exceeds ``max_rate_deg_s``, or the
hold point's vertical acceleration (from the deck's rotation) or the hoist's acceleration
exceeds ``max_accel_m_s2``: then z'' is not known well enough.
"""

from __future__ import annotations

import math

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.cable_geometry import CableGeometry
from ppcdm_ctrl.control.derivative import Derivative
from ppcdm_ctrl.model.params import MassEstimator as MassParams
from ppcdm_ctrl.model.rotation import deck_rotation_scalar


class MassEstimate:
    """The low-passed, bounded mass (:attr:`mass_kg`); starts at the config's mass."""

    __slots__ = ("_hoist_acc", "_hoist_rate", "cfg", "config_mass_kg", "frozen", "g", "mass_kg")

    def __init__(self, cfg: MassParams, config_mass_kg: float, g_m_s2: float) -> None:
        self.cfg = cfg
        self.config_mass_kg = config_mass_kg
        self.g = g_m_s2
        self.mass_kg = config_mass_kg
        self.frozen = 0  # ticks without an update (not trusted)
        self._hoist_rate = Derivative()
        self._hoist_acc = Derivative()

    def update(
        self,
        snap: SensorSnapshot,
        geo: CableGeometry,
        theta: tuple[float, float],
        rate: tuple[float, float],
        roll_acc: float,
        pitch_acc: float,
        dt: float,
    ) -> float:
        """Fold in this tick's vertical balance if trusted; the estimate (kg)."""
        c = self.cfg
        h = snap.hoist_m
        hacc = self._hoist_acc.update(self._hoist_rate.update(h, dt), dt)
        t, t_lift = snap.tension_n, snap.lift_tension_n
        tx, ty = theta
        f = math.isfinite
        rmax = math.radians(c.max_rate_deg_s)
        if not (
            f(t_lift)
            and f(t[0])
            and f(t[1])
            and f(t[2])
            and f(h)
            and f(tx)
            and f(ty)
            and f(snap.roll_rad)
            and f(snap.pitch_rad)
            and abs(rate[0]) <= rmax
            and abs(rate[1]) <= rmax
            and abs(hacc) <= c.max_accel_m_s2
        ):
            self.frozen += 1
            return self.mass_kg
        rr = snap.roll_rate_rad_s if f(snap.roll_rate_rad_s) else 0.0
        pr = snap.pitch_rate_rad_s if f(snap.pitch_rate_rad_s) else 0.0
        q, _qd, qdd = deck_rotation_scalar(
            snap.roll_rad, rr, roll_acc, snap.pitch_rad, pr, pitch_acc
        )
        s0, s1, s2 = geo.hold_point_m
        a_z = qdd[6] * s0 + qdd[7] * s1 + qdd[8] * s2  # the hold point's inertial vertical acc.
        # the lifting cable's direction from the payload, -u, and its inertial vertical part
        sx, cx, sy, cy = math.sin(tx), math.cos(tx), math.sin(ty), math.cos(ty)
        v_lift = -(q[6] * sx + q[7] * cx * sy - q[8] * cx * cy)
        ez = geo.ez_inertial
        up = t_lift * v_lift + t[0] * ez[0] + t[1] * ez[1] + t[2] * ez[2]
        if abs(a_z) > c.max_accel_m_s2 or not (v_lift > 0.5 and up > 0.0):
            self.frozen += 1
            return self.mass_kg
        z_acc = a_z + h * (rate[0] * rate[0] + rate[1] * rate[1])
        m = up / (self.g + z_acc)
        a = dt / (c.time_constant_s + dt)
        est = self.mass_kg + a * (m - self.mass_kg)
        m0 = self.config_mass_kg
        self.mass_kg = min(max(est, c.min_fraction * m0), c.max_fraction * m0)
        return self.mass_kg
