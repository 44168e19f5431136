"""Rig kinematics in the ship frame: boom tip E and arm tips N1..N3 (docs/model.md, eqs. 15-17).

Pure functions shared by the controller (scalars, every tick) and the simulator (arrays over
time). The frame is the ship frame S with its origin at the sway centre R; the crane base G is at
``base`` (r_RG). Slewing alpha turns the whole upper crane about z_S with S_alpha = R_z(-alpha),
which takes the alpha = 0 boom heading +y_S to [sin alpha, cos alpha, 0]. Luffing beta raises the
boom; arm I is hinged at E, arms II and III at the crane body, level with the boom foot F.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ppcdm_ctrl.model.params import CraneGeometry


@dataclass(frozen=True)
class ArmGeometry:
    """The fixed lengths and angles of the crane (metres, radians)."""

    base_height_m: float
    boom_length_m: float
    arm1_length_m: float
    arm1_angle_rad: float
    arm2_offset_m: float
    arm2_length_m: float
    arm2_angle_rad: float
    arm3_offset_m: float
    arm3_length_m: float
    arm3_angle_rad: float

    @classmethod
    def from_params(cls, c: CraneGeometry) -> ArmGeometry:
        return cls(
            base_height_m=c.base_height_m,
            boom_length_m=c.boom_length_m,
            arm1_length_m=c.arm1_length_m,
            arm1_angle_rad=np.radians(c.arm1_angle_deg).item(),
            arm2_offset_m=c.arm2_offset_m,
            arm2_length_m=c.arm2_length_m,
            arm2_angle_rad=np.radians(c.arm2_angle_deg).item(),
            arm3_offset_m=c.arm3_offset_m,
            arm3_length_m=c.arm3_length_m,
            arm3_angle_rad=np.radians(c.arm3_angle_deg).item(),
        )


def crane_points(
    g: ArmGeometry, slew_rad, luff_rad, base_z_m: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ship-frame positions of E, N1, N2, N3 for given slew and luff (floats or arrays).

    Returns four arrays of shape ``(..., 3)``; G = (0, 0, base_z_m), F = G + (0, 0, L_base).
    """
    sa, ca = np.sin(slew_rad), np.cos(slew_rad)
    sb, cb = np.sin(luff_rad), np.cos(luff_rad)
    fz = base_z_m + g.base_height_m
    L = g.boom_length_m
    ex, ey, ez = L * sa * cb, L * ca * cb, fz + L * sb
    d1 = g.arm1_angle_rad - luff_rad
    c1, s1 = np.cos(d1), np.sin(d1)
    n1 = (ex + g.arm1_length_m * sa * c1, ey + g.arm1_length_m * ca * c1, ez - g.arm1_length_m * s1)
    a2 = g.arm2_offset_m + g.arm2_length_m * np.cos(g.arm2_angle_rad)
    b2 = g.arm2_length_m * np.sin(g.arm2_angle_rad)
    a3 = -(g.arm3_offset_m + g.arm3_length_m * np.cos(g.arm3_angle_rad))
    b3 = g.arm3_length_m * np.sin(g.arm3_angle_rad)
    zero = np.zeros_like(ex)
    n2 = (a2 * ca + b2 * sa + zero, -a2 * sa + b2 * ca + zero, fz + zero)
    n3 = (a3 * ca + b3 * sa + zero, -a3 * sa + b3 * ca + zero, fz + zero)
    return (
        np.stack((ex, ey, ez), axis=-1),
        np.stack(n1, axis=-1),
        np.stack(n2, axis=-1),
        np.stack(n3, axis=-1),
    )


def swing_angles(u_ship: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 14 angles (theta_x, theta_y) from the ship-frame unit vector boom tip -> payload.

    u_S = [sin tx, cos tx sin ty, -cos tx cos ty], so tx = asin(u_x), ty = atan2(u_y, -u_z).
    """
    u = np.asarray(u_ship)
    tx = np.arcsin(np.clip(u[..., 0], -1.0, 1.0))
    ty = np.arctan2(u[..., 1], -u[..., 2])
    return tx, ty


def swing_direction(theta_x: float, theta_y: float) -> tuple[float, float, float]:
    """The ship-frame unit vector boom tip -> payload for eq. 14 angles (inverse of above)."""
    sx, cx = np.sin(theta_x), np.cos(theta_x)
    return (float(sx), float(cx * np.sin(theta_y)), float(-cx * np.cos(theta_y)))
