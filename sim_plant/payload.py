"""The payload: a point mass on a rigid lifting cable from the moving boom tip (docs/model.md).

State (inertial frame): position x, velocity v, and per anti-swing cable the winch's free length
l_i, its rate, and the drive speed loop's integral, as one float64 vector of 15. The lifting
cable is a rigid massless rod of length H(t), reduced to index 1 with Baumgarte stabilisation
C'' + 2a C' + a^2 C = 0 on
C = |r|^2 - H^2, r = x - E. With w = v - E' and F the applied forces (gravity, air, cables, push):

    m v' = F - T r/|r|,
    T = (m/|r|) [ w.w + r.F/m - r.E'' - H'^2 - H H'' + a C' + a^2 C / 2 ],  C' = 2 r.w - 2 H H'.

With ``payload.lift_cable.model: elastic`` (PP_LIFT_ELASTIC) the lifting cable is instead a
unilateral spring-damper of unstretched length H: T = (EA/H)(|r| - H) + c (d|r|/dt - H') while
that is positive, else 0 (slack: the payload flies free until the rope snaps taut again). The
rigid rod's T can go negative (it pushes); the metrics report that as a slack event.

Integrated by classic RK4 on a fixed step; row 2k of the kinematic table (see
``kinematics.COLUMNS``) holds E, N_i, H and the push at the start of step k, row 2k+1 its middle.
Compiled with numba: the plant must run 50 times faster than real time at a 1 kHz step, and
the same code in plain Python costs ~100 µs a step (measured, see benchmarks/bench_plant.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sim_plant.cables import (
    cable_tension,
    velocity_loop_integral_rate,
    velocity_loop_torque,
    winch_acceleration,
)

BAUMGARTE_RATE_S = 10.0
N_STATE = 15
N_WORK = 12  # size of the work array applied_forces writes (callers must allocate this much)

# Layout of the payload parameter vector (PP_DRIVE_MODE + i is the mode of drive i, 0..2).
PP_MASS, PP_G, PP_AIR, PP_ATTACHED, PP_BAUMGARTE, PP_DRIVE_MODE = range(6)
PP_LIFT_ELASTIC, PP_LIFT_EA, PP_LIFT_DAMP = 8, 9, 10  # the lifting cable (1.0: elastic)
N_PAYLOAD_PARAMS = 11
DRIVE_TORQUE = 0.0  # commands are motor torques, N m, + hauls in
DRIVE_VELOCITY = 1.0  # commands are cable pay-out speeds, m/s, + pays out


def payload_vector(
    mass_kg: float,
    gravity_m_s2: float,
    air_damping_n_s_m: float,
    cables_attached: bool,
    baumgarte_rate_s: float = BAUMGARTE_RATE_S,
    drive_mode: float = DRIVE_VELOCITY,
    lift_elastic: bool = False,
    lift_ea_n: float = 1.0e6,
    lift_damping_n_s_m: float = 0.0,
) -> np.ndarray:
    """The payload parameter vector the compiled dynamics take (lift_*: the elastic lifting
    cable's EA and damping, used only with *lift_elastic*)."""
    p = np.empty(N_PAYLOAD_PARAMS)
    p[PP_MASS] = mass_kg
    p[PP_G] = gravity_m_s2
    p[PP_AIR] = air_damping_n_s_m
    p[PP_ATTACHED] = 1.0 if cables_attached else 0.0
    p[PP_BAUMGARTE] = baumgarte_rate_s
    p[PP_DRIVE_MODE : PP_DRIVE_MODE + 3] = drive_mode
    p[PP_LIFT_ELASTIC] = 1.0 if lift_elastic else 0.0
    p[PP_LIFT_EA] = lift_ea_n
    p[PP_LIFT_DAMP] = lift_damping_n_s_m
    return p


@njit(cache=True)
def applied_forces(row, s, cmd, pp, cp, out):
    """Applied force on the payload (inertial), cable tensions and winch accelerations.

    The one force routine every formulation uses (gravity, air, cables, push). *cmd* holds
    the drive commands (torques or speeds, PP_DRIVE_MODE). Writes out[0:3] = F,
    out[3:6] = tensions (N), out[6:9] = winch accelerations (m/s^2), out[9:12] = the speed
    loops' integral rates.
    """
    c = pp[PP_AIR]
    out[0] = row[30] - c * s[3]
    out[1] = row[31] - c * s[4]
    out[2] = row[32] - c * s[5] - pp[PP_MASS] * pp[PP_G]
    for i in range(3):
        out[3 + i] = 0.0
        out[6 + i] = 0.0
        out[9 + i] = 0.0
    if pp[PP_ATTACHED] == 0.0:
        return
    for i in range(3):
        j = 12 + 3 * i
        k = 21 + 3 * i
        dx = row[j] - s[0]
        dy = row[j + 1] - s[1]
        dz = row[j + 2] - s[2]
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        ex, ey, ez = dx / L, dy / L, dz / L
        L_dot = ex * (row[k] - s[3]) + ey * (row[k + 1] - s[4]) + ez * (row[k + 2] - s[5])
        t = cable_tension(cp, L, L_dot, s[6 + i], s[9 + i])
        out[0] += t * ex
        out[1] += t * ey
        out[2] += t * ez
        out[3 + i] = t
        if pp[PP_DRIVE_MODE + i] == DRIVE_VELOCITY:
            tau = velocity_loop_torque(cp, cmd[i], s[9 + i], s[12 + i])
            out[9 + i] = velocity_loop_integral_rate(cp, cmd[i], s[9 + i], s[12 + i])
        else:
            tau = cmd[i]
        out[6 + i] = winch_acceleration(cp, t, s[9 + i], tau)


@njit(cache=True)
def lift_tension(row, s, pp, fx, fy, fz):
    """Lifting-cable tension T (N, positive pulling): the rigid rod's force that keeps
    |x - E| = H (Baumgarte; may be negative), or the elastic rope's (>= 0)."""
    rx, ry, rz = s[0] - row[0], s[1] - row[1], s[2] - row[2]
    wx, wy, wz = s[3] - row[3], s[4] - row[4], s[5] - row[5]
    H, Hd, Hdd = row[9], row[10], row[11]
    r2 = rx * rx + ry * ry + rz * rz
    if pp[PP_LIFT_ELASTIC] != 0.0:
        rn = math.sqrt(r2)
        stretch = rn - H
        if stretch <= 0.0:
            return 0.0
        rn_dot = (rx * wx + ry * wy + rz * wz) / rn
        t = pp[PP_LIFT_EA] * stretch / H + pp[PP_LIFT_DAMP] * (rn_dot - Hd)
        return t if t > 0.0 else 0.0
    C = r2 - H * H
    Cd = 2.0 * (rx * wx + ry * wy + rz * wz) - 2.0 * H * Hd
    m, a = pp[PP_MASS], pp[PP_BAUMGARTE]
    bracket = (
        wx * wx
        + wy * wy
        + wz * wz
        + (rx * fx + ry * fy + rz * fz) / m
        - (rx * row[6] + ry * row[7] + rz * row[8])
        - Hd * Hd
        - H * Hdd
        + a * Cd
        + 0.5 * a * a * C
    )
    return m * bracket / math.sqrt(r2)


@njit(cache=True)
def derivative(row, s, torques, pp, cp, ds, work):
    """ds/dt for state *s* with the world *row* and held motor *torques* (written to ds)."""
    applied_forces(row, s, torques, pp, cp, work)
    fx, fy, fz = work[0], work[1], work[2]
    ds[12] = work[9]
    ds[13] = work[10]
    ds[14] = work[11]
    T = lift_tension(row, s, pp, fx, fy, fz)
    rx, ry, rz = s[0] - row[0], s[1] - row[1], s[2] - row[2]
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    m = pp[PP_MASS]
    k = T / (rn * m)
    ds[0] = s[3]
    ds[1] = s[4]
    ds[2] = s[5]
    ds[3] = fx / m - k * rx
    ds[4] = fy / m - k * ry
    ds[5] = fz / m - k * rz
    ds[6] = s[9]
    ds[7] = s[10]
    ds[8] = s[11]
    ds[9] = work[6]
    ds[10] = work[7]
    ds[11] = work[8]


@njit(cache=True)
def rk4_step(rows, k, s, torques, pp, cp, dt):
    """State after one classic RK4 step from step k (rows 2k, 2k+1, 2k+2), torques held."""
    n = s.shape[0]
    work = np.empty(N_WORK)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    derivative(rows[2 * k], s, torques, pp, cp, k1, work)
    for i in range(n):
        tmp[i] = s[i] + 0.5 * dt * k1[i]
    derivative(rows[2 * k + 1], tmp, torques, pp, cp, k2, work)
    for i in range(n):
        tmp[i] = s[i] + 0.5 * dt * k2[i]
    derivative(rows[2 * k + 1], tmp, torques, pp, cp, k3, work)
    for i in range(n):
        tmp[i] = s[i] + dt * k3[i]
    derivative(rows[2 * k + 2], tmp, torques, pp, cp, k4, work)
    out = np.empty(n)
    for i in range(n):
        out[i] = s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out
