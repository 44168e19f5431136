"""Deck rotation Q = R_y(pitch) R_x(roll) and its exact time derivatives (docs/model.md, frames).

x_I = Q x_S: a ship-fixed point p has inertial position Q p, velocity Q̇ p, acceleration Q̈ p.
Right-handed rotations, roll applied first. Angles in rad.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class ShipAngles(Protocol):
    """Roll and pitch with their rates and accelerations (rad, rad/s, rad/s²), arrays or floats."""

    roll: FloatArray
    roll_rate: FloatArray
    roll_acc: FloatArray
    pitch: FloatArray
    pitch_rate: FloatArray
    pitch_acc: FloatArray


Mat9 = tuple[float, float, float, float, float, float, float, float, float]


def _mats(rows: list[list[FloatArray]]) -> FloatArray:
    """Stack a 3×3 nested list of equally shaped arrays into shape (..., 3, 3)."""
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def _rx(a: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """R_x(a) and its first and second derivatives with respect to a."""
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    r = _mats([[i, o, o], [o, c, -s], [o, s, c]])
    d = _mats([[o, o, o], [o, -s, -c], [o, c, -s]])
    dd = _mats([[o, o, o], [o, -c, s], [o, -s, -c]])
    return r, d, dd


def _ry(a: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """R_y(a) and its first and second derivatives with respect to a."""
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    r = _mats([[c, o, s], [o, i, o], [-s, o, c]])
    d = _mats([[-s, o, c], [o, o, o], [-c, o, -s]])
    dd = _mats([[-c, o, -s], [o, o, o], [s, o, -c]])
    return r, d, dd


def deck_rotation(a: ShipAngles) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Q, Q̇, Q̈ with shape (n, 3, 3) (generally angles.shape + (3, 3)), by the product rule."""
    phi, phid, phidd = (np.asarray(v, dtype=float) for v in (a.roll, a.roll_rate, a.roll_acc))
    th, thd, thdd = (np.asarray(v, dtype=float) for v in (a.pitch, a.pitch_rate, a.pitch_acc))
    rx, drx, ddrx = _rx(phi)
    ry, dry, ddry = _ry(th)
    k = (..., None, None)  # broadcast scalar-per-time factors over the 3×3 block
    ry_t = dry * thd[k]  # dR_y/dt
    rx_t = drx * phid[k]  # dR_x/dt
    ry_tt = ddry * (thd**2)[k] + dry * thdd[k]
    rx_tt = ddrx * (phid**2)[k] + drx * phidd[k]
    q = ry @ rx
    qd = ry_t @ rx + ry @ rx_t
    qdd = ry_tt @ rx + 2.0 * (ry_t @ rx_t) + ry @ rx_tt
    return q, qd, qdd


def _prod(
    f: float, fd: float, fdd: float, g: float, gd: float, gdd: float
) -> tuple[float, float, float]:
    """(f g, (f g)', (f g)'') from the values and time derivatives of f and g."""
    return f * g, fd * g + f * gd, fdd * g + 2.0 * fd * gd + f * gdd


def deck_rotation_scalar(
    roll: float,
    roll_rate: float,
    roll_acc: float,
    pitch: float,
    pitch_rate: float,
    pitch_acc: float,
) -> tuple[Mat9, Mat9, Mat9]:
    """Q, Q̇, Q̈ as row-major 9-tuples of floats, for the simulator's per-step hot loop.

    Q = [[cθ, sθ sφ, sθ cφ], [0, cφ, −sφ], [−sθ, cθ sφ, cθ cφ]]; each entry is a product
    f(θ) g(φ), differentiated in time with the product rule.
    """
    sp, cp = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    pd2, td2 = roll_rate * roll_rate, pitch_rate * pitch_rate
    # (value, d/dt, d²/dt²) of sin/cos of each angle
    sp_d, sp_dd = cp * roll_rate, -sp * pd2 + cp * roll_acc
    cp_d, cp_dd = -sp * roll_rate, -cp * pd2 - sp * roll_acc
    st_d, st_dd = ct * pitch_rate, -st * td2 + ct * pitch_acc
    ct_d, ct_dd = -st * pitch_rate, -ct * td2 - st * pitch_acc

    q01 = _prod(st, st_d, st_dd, sp, sp_d, sp_dd)
    q02 = _prod(st, st_d, st_dd, cp, cp_d, cp_dd)
    q21 = _prod(ct, ct_d, ct_dd, sp, sp_d, sp_dd)
    q22 = _prod(ct, ct_d, ct_dd, cp, cp_d, cp_dd)
    q = (ct, q01[0], q02[0], 0.0, cp, -sp, -st, q21[0], q22[0])
    qd = (ct_d, q01[1], q02[1], 0.0, cp_d, -sp_d, -st_d, q21[1], q22[1])
    qdd = (ct_dd, q01[2], q02[2], 0.0, cp_dd, -sp_dd, -st_dd, q21[2], q22[2])
    return q, qd, qdd
