"""The deck-driven pendulum's drive for the swing estimator (``estimator.model: deck_pendulum``).

Per axis, linearised about the hold point below the boom tip E (ship frame, small angles):

    m H θ'' = -T_lift θ + F_cables - m d,     i.e.  θ'' = -w2 θ + b
    w2 = T_lift / (m H),   b = (F_cables / m - d) / H

with T_lift the lifting-cable load cell, F_cables = Σ T_i e_i (x_S or y_S part) the anti-swing
cables' measured tensions along the last tick's cable directions, and d the deck-plane
acceleration a payload moving with the deck needs per unit mass (hold's feed-forward divided by
m: the deck's rotation Q'' s and gravity along the tilted deck) from the measured roll, pitch,
their rates and their differentiated rates. Left out: the Coriolis terms of the deck rate and
the hoist rate, and the boom tip's own acceleration (slewing, luffing); they go to the filter's
process noise. The load cells' common gain error cancels in T / m when m is estimated from the
same cells (``mass_estimator.py``).

No drive (None: the estimator predicts with constant velocity) when an input is missing or
not finite, the hoist is below 5 cm or the lifting cable is not in tension.
"""

from __future__ import annotations

import math

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.cable_geometry import CableGeometry
from ppcdm_ctrl.control.derivative import Derivative
from ppcdm_ctrl.control.laws.hold import deck_feedforward

Drive = tuple[float, float, float, float]  # w2_x, b_x, w2_y, b_y

MIN_HOIST_M = 0.05


class SwingDrive:
    """Builds the drive ``(w2_x, b_x, w2_y, b_y)`` each tick; counts the ticks without one."""

    __slots__ = ("_pitch_acc", "_roll_acc", "g_m_s2", "unavailable")

    def __init__(self, g_m_s2: float) -> None:
        self.g_m_s2 = g_m_s2
        self._roll_acc = Derivative()
        self._pitch_acc = Derivative()
        self.unavailable = 0  # ticks predicted with constant velocity for want of an input

    def update(
        self, snap: SensorSnapshot, geo: CableGeometry | None, mass_kg: float, dt: float
    ) -> Drive | None:
        """This tick's drive from the snapshot and the last tick's cable geometry (None if the
        geometry is not current)."""
        rr, pr = snap.roll_rate_rad_s, snap.pitch_rate_rad_s
        racc = self._roll_acc.update(rr, dt)
        pacc = self._pitch_acc.update(pr, dt)
        h, t_lift, t = snap.hoist_m, snap.lift_tension_n, snap.tension_n
        f = math.isfinite
        if (
            geo is None
            or not (f(h) and h > MIN_HOIST_M and f(t_lift) and t_lift > 0.0 and mass_kg > 0.0)
            or not (f(t[0]) and f(t[1]) and f(t[2]))
            or not (f(snap.roll_rad) and f(snap.pitch_rad) and f(rr) and f(pr))
        ):
            self.unavailable += 1
            return None
        dx, dy = deck_feedforward(
            1.0, self.g_m_s2, geo.hold_point_m, snap.roll_rad, rr, racc, snap.pitch_rad, pr, pacc
        )
        ax, ay = geo.a_matrix
        m_h = mass_kg * h
        w2 = t_lift / m_h
        fx = t[0] * ax[0] + t[1] * ax[1] + t[2] * ax[2]
        fy = t[0] * ay[0] + t[1] * ay[1] + t[2] * ay[2]
        return (w2, fx / m_h - dx / h, w2, fy / m_h - dy / h)
