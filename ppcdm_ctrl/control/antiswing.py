"""Anti-swing laws: the horizontal (deck-plane) force the cables should put on the payload.

Pure functions of the estimate, no I/O. Forces in newtons along x_S and y_S.

* ACAT (paper eqs. 42-43, 52, as docs/model.md reads them): F = -m g [k_x theta_x', k_y theta_y'],
  magnitude k m g |theta'| on each axis, always opposing the swing rate. It is a damper on the
  swing rate relative to the deck, so it leaves a residual swing of the order of the deck tilt.
* Position hold (beyond the paper): hold the payload still relative to the deck, straight below
  the boom tip along the deck normal. Stiffness and damping on the deck-plane displacement d and
  its rate, plus a feed-forward of what the deck's motion asks of a payload that moves with it:
  F_ff = m [Q^T Q'' s + g Q^T e_z] (deck-plane part) - gravity's component along the tilted deck
  and the acceleration of the ship-fixed hold point.
"""

from __future__ import annotations

import math

from ppcdm_ctrl.model.rotation import deck_rotation_scalar

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


def acat_force(
    mass_kg: float, g_m_s2: float, k_x_s: float, k_y_s: float, rate_x: float, rate_y: float
) -> Vec2:
    """ACAT demand (N): -k m g theta' per axis."""
    w = mass_kg * g_m_s2
    return (-k_x_s * w * rate_x, -k_y_s * w * rate_y)


def deck_feedforward(
    mass_kg: float,
    g_m_s2: float,
    hold_point_m: Vec3,
    roll: float,
    roll_rate: float,
    roll_acc: float,
    pitch: float,
    pitch_rate: float,
    pitch_acc: float,
) -> Vec2:
    """Deck-plane force (N) that keeps a payload at the ship-fixed *hold_point_m* moving with it.

    m (Q^T Q'' s + g Q^T e_z), x_S and y_S parts: the lifting cable along the deck normal
    cannot give these, so the anti-swing cables must.
    """
    q, _qd, qdd = deck_rotation_scalar(roll, roll_rate, roll_acc, pitch, pitch_rate, pitch_acc)
    s0, s1, s2 = hold_point_m
    # inertial acceleration of the hold point, a = Q'' s
    a0 = qdd[0] * s0 + qdd[1] * s1 + qdd[2] * s2
    a1 = qdd[3] * s0 + qdd[4] * s1 + qdd[5] * s2
    a2 = qdd[6] * s0 + qdd[7] * s1 + qdd[8] * s2
    # to ship axes (Q^T a), plus g Q^T e_z (= g times row 2 of Q)
    fx = q[0] * a0 + q[3] * a1 + q[6] * a2 + g_m_s2 * q[6]
    fy = q[1] * a0 + q[4] * a1 + q[7] * a2 + g_m_s2 * q[7]
    return (mass_kg * fx, mass_kg * fy)


def hold_force(
    stiffness_n_m: float,
    damping_n_s_m: float,
    displacement_m: Vec2,
    velocity_m_s: Vec2,
    feedforward_n: Vec2,
) -> Vec2:
    """Position-hold demand (N): F_ff - K_p d - K_d d'."""
    return (
        feedforward_n[0] - stiffness_n_m * displacement_m[0] - damping_n_s_m * velocity_m_s[0],
        feedforward_n[1] - stiffness_n_m * displacement_m[1] - damping_n_s_m * velocity_m_s[1],
    )


def finite2(v: Vec2) -> bool:
    """Both components finite (PX4_ISFINITE)."""
    return math.isfinite(v[0]) and math.isfinite(v[1])
