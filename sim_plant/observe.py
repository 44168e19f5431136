"""The rig's true observables from the physics state (docs/model.md, sensor quantities), compiled.

Swing angles relative to the deck (eq. 14) and their rates, the payload's deck-relative position,
cable lengths and rates, tensions and the lifting-cable tension. Column order: TRUTH_COLUMNS.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sim_plant.cables import cable_tension
from sim_plant.payload import N_WORK, PP_ATTACHED, applied_forces, lift_tension, rk4_step

TRUTH_COLUMNS = [
    "t_s",
    "roll_rad",
    "pitch_rad",
    "roll_rate_rad_s",
    "pitch_rate_rad_s",
    "theta_x_rad",
    "theta_y_rad",
    "theta_x_rate_rad_s",
    "theta_y_rate_rad_s",
    "x_deck_m",
    "y_deck_m",
    "z_deck_m",
    "L1_m",
    "L2_m",
    "L3_m",
    "L1_rate_m_s",
    "L2_rate_m_s",
    "L3_rate_m_s",
    "T1_N",
    "T2_N",
    "T3_N",
    "T_lift_N",
    "H_m",
    "slew_rad",
    "luff_rad",
    "l1_m",
    "l2_m",
    "l3_m",
    "constraint_m",
]
TRUTH_INDEX = {name: i for i, name in enumerate(TRUTH_COLUMNS)}
N_TRUTH = len(TRUTH_COLUMNS)


class TruthRecord:
    """The plant's truth at every physics step of a run, in a preallocated array."""

    def __init__(self, duration_s: float, dt_s: float) -> None:
        self._rows = np.empty((round(duration_s / dt_s) + 1, N_TRUTH))
        self._n = 0

    def append(self, truth: np.ndarray) -> None:
        if self._n < len(self._rows):
            self._rows[self._n] = truth
            self._n += 1

    def view(self) -> np.ndarray:
        """The rows recorded so far (TRUTH_COLUMNS order); a view, not a copy."""
        return self._rows[: self._n]


@njit(cache=True)
def observe(t, row, out, s, torques, pp, cp, base_z):
    """True observables at time t; *row* is the kinematic row, *out* the output row."""
    res = np.empty(N_TRUTH)
    work = np.empty(N_WORK)
    # ship-frame position and velocity of the payload: s = Q^T (x - d), s' = Q^T (v - d') +
    # Q'^T (x - d), d the sway centre's translation (out[40:43], its rate out[43:46])
    ps = np.empty(3)
    vs = np.empty(3)
    x0, x1, x2 = s[0] - out[40], s[1] - out[41], s[2] - out[42]
    v0, v1, v2 = s[3] - out[43], s[4] - out[44], s[5] - out[45]
    for i in range(3):
        ps[i] = out[i] * x0 + out[3 + i] * x1 + out[6 + i] * x2
        vs[i] = (
            out[i] * v0
            + out[3 + i] * v1
            + out[6 + i] * v2
            + out[9 + i] * x0
            + out[12 + i] * x1
            + out[15 + i] * x2
        )
    rx, ry, rz = ps[0] - out[25], ps[1] - out[26], ps[2] - out[27]
    rdx, rdy, rdz = vs[0] - out[37], vs[1] - out[38], vs[2] - out[39]
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    ux, uy, uz = rx / rn, ry / rn, rz / rn
    ur = ux * rdx + uy * rdy + uz * rdz
    udx, udy, udz = (rdx - ux * ur) / rn, (rdy - uy * ur) / rn, (rdz - uz * ur) / rn
    tx = math.asin(max(-1.0, min(1.0, ux)))
    ty = math.atan2(uy, -uz)
    res[0] = t
    res[1] = out[18]
    res[2] = out[20]
    res[3] = out[19]
    res[4] = out[21]
    res[5] = tx
    res[6] = ty
    res[7] = udx / math.cos(tx)
    res[8] = (-udy * uz + uy * udz) / (uy * uy + uz * uz)
    res[9] = ps[0]
    res[10] = ps[1]
    res[11] = ps[2] - base_z
    attached = pp[PP_ATTACHED] != 0.0
    for i in range(3):
        j = 12 + 3 * i
        k = 21 + 3 * i
        dx, dy, dz = row[j] - s[0], row[j + 1] - s[1], row[j + 2] - s[2]
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        Ld = (dx * (row[k] - s[3]) + dy * (row[k + 1] - s[4]) + dz * (row[k + 2] - s[5])) / L
        res[12 + i] = L
        res[15 + i] = Ld
        res[18 + i] = cable_tension(cp, L, Ld, s[6 + i], s[9 + i]) if attached else 0.0
    applied_forces(row, s, torques, pp, cp, work)
    res[21] = lift_tension(row, s, pp, work[0], work[1], work[2])
    res[22] = out[22]
    res[23] = out[23]
    res[24] = out[24]
    res[25] = s[6]
    res[26] = s[7]
    res[27] = s[8]
    res[28] = rn - out[22]
    return res


@njit(cache=True)
def step_and_observe(rows, out_rows, k, s, cmd, pp, cp, dt, t_next, base_z):
    """One RK4 step from step k of the chunk and the observables at its end, in one call
    (saves a round trip through Python per physics step)."""
    s_next = rk4_step(rows, k, s, cmd, pp, cp, dt)
    return s_next, observe(t_next, rows[2 * k + 2], out_rows[k + 1], s_next, cmd, pp, cp, base_z)
