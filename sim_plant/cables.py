"""Anti-swing cables and their servo winches: the laws, compiled for the integrator's hot loop.

A cable runs from its winch drum over the arm tip N_i to the hook. Its free length l_i (the
cable paid out beyond the arm tip, unstretched) is a state of the winch: l_dot = r omega. The
cable is a unilateral spring-damper: with geometric length L_i = |N_i - M| it carries
T = (EA / l) (L - l) + c (L_dot - l_dot) while L > l, clipped at zero: it pulls, never pushes,
and goes slack when the winch pays out too far.

The winch, in cable coordinates (m_eq = J / r^2): m_eq l_ddot = T - tau / r - friction, where the
motor torque tau (N m, positive hauls in) plus the drive's speed limiter is clipped to the drive's
torque limit: the drive cannot give more than it has.

In velocity mode (CiA 402 cyclic synchronous velocity) the drive closes its own PI speed loop
on the drum at its own (continuous, here) rate: tau / r = -m_eq w_v (v_cmd - l_dot) - m_eq w_v w_i
z, z' = v_cmd - l_dot, the integral clamped so that it never asks more than the torque limit.

The parameters travel as one float64 vector (indices ``P_*``), which numba compiles well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ppcdm_ctrl.model.params import Cable, Winch

SPEED_LIMIT_TIME_CONSTANT_S = 0.001  # how hard the drive's speed limiter acts
COULOMB_SMOOTHING_RAD_S = 0.05  # tanh width of the Coulomb friction (keeps the ODE smooth)

# Layout of the cable/winch parameter vector.
(P_EA, P_DAMP, P_R, P_MEQ, P_VISC, P_COUL, P_TLIM, P_VMAX, P_LIMITER, P_COUL_V, P_WV, P_WI) = range(
    12
)
N_CABLE_PARAMS = 12


@dataclass(frozen=True)
class CableWinchModel:
    """Parameters of one cable + winch in the units the hot loop uses."""

    ea_n: float
    damping_n_s_m: float
    drum_radius_m: float
    mass_eq_kg: float
    viscous_n_s_m: float  # b / r^2: viscous friction seen at the cable
    coulomb_n: float  # Coulomb friction force at the cable
    torque_limit_n_m: float
    speed_limit_m_s: float  # at the cable
    limiter_n_s_m: float  # speed-limiter gain at the cable
    velocity_bandwidth_rad_s: float  # the drive's speed loop (velocity mode)
    velocity_integral_rad_s: float

    @classmethod
    def from_params(cls, cable: Cable, winch: Winch) -> CableWinchModel:
        r = winch.drum_radius_m
        m_eq = winch.inertia_kg_m2 / r**2
        return cls(
            ea_n=cable.axial_stiffness_n,
            damping_n_s_m=cable.damping_n_s_m,
            drum_radius_m=r,
            mass_eq_kg=m_eq,
            viscous_n_s_m=winch.viscous_friction_n_m_s / r**2,
            coulomb_n=winch.coulomb_friction_n_m / r,
            torque_limit_n_m=winch.torque_limit_n_m,
            speed_limit_m_s=winch.speed_limit_rad_s * r,
            limiter_n_s_m=m_eq / SPEED_LIMIT_TIME_CONSTANT_S,
            velocity_bandwidth_rad_s=winch.velocity_loop_bandwidth_rad_s,
            velocity_integral_rad_s=winch.velocity_loop_integral_rad_s,
        )

    def vector(self) -> np.ndarray:
        """The parameter vector the compiled laws take."""
        p = np.empty(N_CABLE_PARAMS)
        p[P_EA] = self.ea_n
        p[P_DAMP] = self.damping_n_s_m
        p[P_R] = self.drum_radius_m
        p[P_MEQ] = self.mass_eq_kg
        p[P_VISC] = self.viscous_n_s_m
        p[P_COUL] = self.coulomb_n
        p[P_TLIM] = self.torque_limit_n_m
        p[P_VMAX] = self.speed_limit_m_s
        p[P_LIMITER] = self.limiter_n_s_m
        p[P_COUL_V] = self.drum_radius_m * COULOMB_SMOOTHING_RAD_S
        p[P_WV] = self.velocity_bandwidth_rad_s
        p[P_WI] = self.velocity_integral_rad_s
        return p

    def free_length_for(self, length_m: float, tension_n: float) -> float:
        """The free length that gives *tension_n* at geometric length *length_m*, at rest."""
        return self.ea_n * length_m / (self.ea_n + tension_n)


@njit(cache=True)
def cable_tension(p: np.ndarray, L: float, L_dot: float, l: float, l_dot: float) -> float:
    """Tension (N, >= 0) of a cable of geometric length L and free length l."""
    stretch = L - l
    if stretch <= 0.0 or l <= 0.0:
        return 0.0
    t = p[P_EA] * stretch / l + p[P_DAMP] * (L_dot - l_dot)
    return t if t > 0.0 else 0.0


@njit(cache=True)
def winch_acceleration(p: np.ndarray, tension_n: float, l_dot: float, torque_n_m: float) -> float:
    """Pay-out acceleration (m/s^2) of the winch under cable tension and motor torque.

    Beyond its speed limit the drive drops the part of the command that would drive it faster
    and brakes with its speed limiter; the sum is clipped to the torque limit, since the drive
    cannot give more (a load heavier than that still runs away, as on a real winch).
    """
    vmax = p[P_VMAX]
    r = p[P_R]
    tau = torque_n_m
    if l_dot > vmax:
        if tau < 0.0:
            tau = 0.0
        tau += p[P_LIMITER] * r * (l_dot - vmax)
    elif l_dot < -vmax:
        if tau > 0.0:
            tau = 0.0
        tau += p[P_LIMITER] * r * (l_dot + vmax)
    lim = p[P_TLIM]
    if tau > lim:
        tau = lim
    elif tau < -lim:
        tau = -lim
    force = tension_n - tau / r
    force -= p[P_VISC] * l_dot + p[P_COUL] * math.tanh(l_dot / p[P_COUL_V])
    return force / p[P_MEQ]


@njit(cache=True)
def velocity_loop_torque(p: np.ndarray, v_cmd: float, l_dot: float, integral: float) -> float:
    """Motor torque (N m, + hauls in) the drive's PI speed loop asks for (command clamped)."""
    m, wv = p[P_MEQ], p[P_WV]
    vmax = p[P_VMAX]
    v_cmd = min(max(v_cmd, -vmax), vmax)
    return p[P_R] * (-m * wv * (v_cmd - l_dot) - m * wv * p[P_WI] * integral)


@njit(cache=True)
def velocity_loop_integral_rate(
    p: np.ndarray, v_cmd: float, l_dot: float, integral: float
) -> float:
    """d/dt of the speed loop's integral, held when it would ask beyond the torque limit."""
    vmax = p[P_VMAX]
    rate = min(max(v_cmd, -vmax), vmax) - l_dot
    gain = p[P_MEQ] * p[P_WV] * p[P_WI] * p[P_R]
    if gain <= 0.0:
        return 0.0
    limit = p[P_TLIM] / gain
    if (integral >= limit and rate > 0.0) or (integral <= -limit and rate < 0.0):
        return 0.0
    return rate
