"""The controller's model of the cables: directions, lengths and length rates from estimates.

From the swing estimate (eq. 14 angles and rates relative to the deck), the hoist length and the
crane joints, the payload's ship-frame position s = E + H u and velocity s' = H' u + H u', and
for each cable the unit vector e_i from the payload to the arm tip N_i, its length L_i = |N_i - s|
and rate L'_i = -e_i . s' (N_i is ship-fixed while the crane does not move; crane motion adds
e_i . N_i'). These are eqs. 27-32 of the paper with the y-terms that its (31)-(32) drop.
Plain floats: this runs every tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from ppcdm_ctrl.model.geometry import ArmGeometry, crane_points

Vec3 = tuple[float, float, float]
Points = tuple[Vec3, Vec3, Vec3, Vec3]  # E, N1, N2, N3
_ZERO_POINTS: Points = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(slots=True)
class CableGeometry:
    """Per-tick result: everything the laws and the allocator need (ship frame unless noted)."""

    payload_m: Vec3 = (0.0, 0.0, 0.0)  # s, ship frame, from the sway centre
    payload_rate_m_s: Vec3 = (0.0, 0.0, 0.0)  # s', relative to the deck
    hold_point_m: Vec3 = (0.0, 0.0, 0.0)  # E + H (0, 0, -1): straight below E along the normal
    a_matrix: tuple[Vec3, Vec3] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # x_S, y_S parts of e_i
    ez_inertial: Vec3 = (0.0, 0.0, 0.0)  # inertial vertical parts of e_i
    lengths_m: Vec3 = (0.0, 0.0, 0.0)
    length_rates_m_s: Vec3 = (0.0, 0.0, 0.0)  # + pays out


def _vec3(p: Iterable[float]) -> Vec3:
    """A point of ``crane_points`` (a 3-array) as plain floats."""
    x, y, z = p
    return (float(x), float(y), float(z))


def _rate(p: Vec3, q: Vec3, dt_s: float) -> Vec3:
    """The finite-difference rate from *q* to *p* over *dt_s*."""
    return ((p[0] - q[0]) / dt_s, (p[1] - q[1]) / dt_s, (p[2] - q[2]) / dt_s)


class CableModel:
    """Computes :class:`CableGeometry`; caches the crane points while the joints do not move."""

    def __init__(self, geometry: ArmGeometry, base_z_m: float = 0.0) -> None:
        self.geometry = geometry
        self.base_z_m = base_z_m
        self._joints = (math.nan, math.nan)
        self._points: Points = _ZERO_POINTS
        self._prev_points: Points | None = None
        self._points_rate: Points = _ZERO_POINTS
        self.out = CableGeometry()

    def _update_points(self, slew_rad: float, luff_rad: float, dt_s: float) -> None:
        if (slew_rad, luff_rad) == self._joints:
            self._points_rate = _ZERO_POINTS
            return
        e, n1, n2, n3 = crane_points(self.geometry, slew_rad, luff_rad, self.base_z_m)
        pts: Points = (_vec3(e), _vec3(n1), _vec3(n2), _vec3(n3))
        if self._prev_points is not None and dt_s > 0.0:
            old = self._points
            self._points_rate = (
                _rate(pts[0], old[0], dt_s),
                _rate(pts[1], old[1], dt_s),
                _rate(pts[2], old[2], dt_s),
                _rate(pts[3], old[3], dt_s),
            )
        self._prev_points = self._points
        self._points = pts
        self._joints = (slew_rad, luff_rad)

    def update(
        self,
        theta_x: float,
        theta_y: float,
        rate_x: float,
        rate_y: float,
        hoist_m: float,
        hoist_rate_m_s: float,
        slew_rad: float,
        luff_rad: float,
        roll_rad: float,
        pitch_rad: float,
        dt_s: float,
    ) -> CableGeometry:
        """The cable geometry for the current estimate (all angles in rad)."""
        self._update_points(slew_rad, luff_rad, dt_s)
        (ex, ey, ez), *arm_tips = self._points
        e_rate = self._points_rate[0]
        sx, cx = math.sin(theta_x), math.cos(theta_x)
        sy, cy = math.sin(theta_y), math.cos(theta_y)
        u = (sx, cx * sy, -cx * cy)
        u_dot = (
            cx * rate_x,
            -sx * sy * rate_x + cx * cy * rate_y,
            sx * cy * rate_x + cx * sy * rate_y,
        )
        H, Hd = hoist_m, hoist_rate_m_s
        s = (ex + H * u[0], ey + H * u[1], ez + H * u[2])
        sd = (
            e_rate[0] + Hd * u[0] + H * u_dot[0],
            e_rate[1] + Hd * u[1] + H * u_dot[1],
            e_rate[2] + Hd * u[2] + H * u_dot[2],
        )
        # inertial vertical of a ship-frame vector: row 2 of Q = R_y(pitch) R_x(roll)
        sp, cp = math.sin(pitch_rad), math.cos(pitch_rad)
        sr, cr = math.sin(roll_rad), math.cos(roll_rad)
        q2 = (-sp, cp * sr, cp * cr)
        ax, ay, vz, lengths, rates = [], [], [], [], []
        for i, (nx, ny, nz) in enumerate(arm_tips):
            dx, dy, dz = nx - s[0], ny - s[1], nz - s[2]
            L = math.sqrt(dx * dx + dy * dy + dz * dz)
            e = (dx / L, dy / L, dz / L)
            n_rate = self._points_rate[1 + i]
            ax.append(e[0])
            ay.append(e[1])
            vz.append(q2[0] * e[0] + q2[1] * e[1] + q2[2] * e[2])
            lengths.append(L)
            rates.append(
                e[0] * (n_rate[0] - sd[0]) + e[1] * (n_rate[1] - sd[1]) + e[2] * (n_rate[2] - sd[2])
            )
        out = self.out
        out.payload_m = s
        out.payload_rate_m_s = sd
        out.hold_point_m = (ex, ey, ez - H)
        out.a_matrix = ((ax[0], ax[1], ax[2]), (ay[0], ay[1], ay[2]))
        out.ez_inertial = (vz[0], vz[1], vz[2])
        out.lengths_m = (lengths[0], lengths[1], lengths[2])
        out.length_rates_m_s = (rates[0], rates[1], rates[2])
        return out
