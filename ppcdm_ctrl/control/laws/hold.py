"""Position hold (beyond the paper): keep the payload still relative to the deck.

The hold point is straight below the boom tip along the deck normal. Stiffness and damping on
the deck-plane displacement d and its rate, plus a feed-forward of what the deck's motion asks
of a payload that moves with it: F_ff = m [Q^T Q'' s + g Q^T e_z] (deck-plane part) - gravity's
component along the tilted deck and the acceleration of the ship-fixed hold point. The demand
is allocated by least change from the pretension (min-norm).
"""

from __future__ import annotations

import math

from ppcdm_ctrl.control.allocation import allocate_min_norm
from ppcdm_ctrl.control.laws.base import Law, LawInputs, Vec2, Vec3
from ppcdm_ctrl.model.rotation import deck_rotation_scalar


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


def force(x: LawInputs) -> Vec2:
    """The hold demand from the cable model's payload position and rate and the deck motion."""
    h, geo = x.cfg.hold, x.geometry
    assert geo is not None  # the controller fills it before any law runs
    s, p0 = geo.payload_m, geo.hold_point_m
    ff = (0.0, 0.0)
    if h.feedforward:
        ff = deck_feedforward(
            x.mass_kg,
            x.g_m_s2,
            p0,
            x.roll_rad,
            _finite_or_zero(x.roll_rate_rad_s),
            x.roll_acc_rad_s2,
            x.pitch_rad,
            _finite_or_zero(x.pitch_rate_rad_s),
            x.pitch_acc_rad_s2,
        )
    v = geo.payload_rate_m_s
    return hold_force(
        h.stiffness_n_m, h.damping_n_s_m, (s[0] - p0[0], s[1] - p0[1]), (v[0], v[1]), ff
    )


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


LAW = Law(force=force, allocate=allocate_min_norm)
