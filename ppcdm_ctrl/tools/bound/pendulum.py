"""The payload under ideal tension control: the nonlinear pendulum the bound's tensions act on.

The same physics as the software rig's payload (``sim_plant.payload``: a point mass on a rigid
lifting cable from the moving boom tip, index-1 with Baumgarte stabilisation, docs/model.md),
but the anti-swing cables are ideal: each pulls with exactly the tension commanded, along the
straight line to its arm tip. No cable elasticity, winch inertia or tension loop stands between
the command and the payload, so whatever this pendulum does is within reach of a perfect
actuator. Integrated by classic RK4 with the tensions held over each step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ppcdm_ctrl.tools.bound.world import DeckMotion, World

BAUMGARTE_RATE_S = 10.0  # as the software rig's payload (sim_plant.payload)


@dataclass(frozen=True)
class PendulumSample:
    """Observables at one instant (ship frame unless noted; SI units, radians)."""

    theta_x_rad: float
    theta_y_rad: float
    deck_m: tuple[float, float]  # payload x_S, y_S relative to the crane base G
    offset_m: np.ndarray  # (2,) deck-plane displacement from the hold point
    offset_rate_m_s: np.ndarray  # (2,) its rate relative to the deck
    lift_tension_n: float  # the lifting cable's tension (positive pulling)
    lift_pull_n: float  # inertial vertical pull of the three cables
    lengths_m: np.ndarray  # (3,)
    length_rates_m_s: np.ndarray  # (3,) + pays out


class IdealPendulum:
    """The payload of *world* on a time grid of step *dt_s* (the deck sampled at half steps)."""

    def __init__(self, world: World, dt_s: float) -> None:
        if not dt_s > 0.0:
            raise ValueError(f"ideal pendulum: dt_s must be > 0, got {dt_s}")
        self.world = world
        self.dt = dt_s
        n = math.ceil(world.scenario.duration_s / dt_s - 1e-9)
        self.n_steps = n
        self.deck: DeckMotion = world.deck(0.5 * dt_s * np.arange(2 * n + 1))
        g = world.geometry
        self._p_e = g.boom_tip_m
        self._tips = g.arm_tips_m
        self._s0 = g.hold_point_m
        self._h = g.hoist_m
        self._m = world.mass_kg
        self._g = world.g_m_s2

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Inertial (x, v) at t = 0: the scenario's initial swing, at rest relative to the deck."""
        ini = self.world.scenario.initial
        tx, ty = math.radians(ini.theta_x_deg), math.radians(ini.theta_y_deg)
        u = np.array([math.sin(tx), math.cos(tx) * math.sin(ty), -math.cos(tx) * math.cos(ty)])
        s = self._p_e + self._h * u
        return self.deck.q[0] @ s, self.deck.q_dot[0] @ s

    def _forces(self, j: int, x: np.ndarray, v: np.ndarray, t: np.ndarray):
        """Acceleration, lifting-cable tension and cable directions at half-step index *j*."""
        d = self.deck
        q, qd, qdd = d.q[j], d.q_dot[j], d.q_ddot[j]
        s = q.T @ x
        to_tips = self._tips - s
        lengths = np.sqrt(np.einsum("ij,ij->i", to_tips, to_tips))
        e = to_tips / lengths[:, None]
        f = q @ (e.T @ t + d.push_n[j])
        f[2] -= self._m * self._g
        pe = self._p_e
        r = x - q @ pe
        w = v - qd @ pe
        rn = math.sqrt(float(r @ r))
        a = BAUMGARTE_RATE_S
        c = float(r @ r) - self._h**2
        cd = 2.0 * float(r @ w)
        lift = (self._m / rn) * (
            float(w @ w) + float(r @ f) / self._m - float(r @ (qdd @ pe)) + a * cd + 0.5 * a * a * c
        )
        acc = f / self._m - (lift / (rn * self._m)) * r
        return acc, lift, e, lengths

    def step(
        self, k: int, x: np.ndarray, v: np.ndarray, tensions_n: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x, v) after step *k* (from t = k dt) with *tensions_n* held."""
        h, j = self.dt, 2 * k
        a1 = self._forces(j, x, v, tensions_n)[0]
        x2, v2 = x + 0.5 * h * v, v + 0.5 * h * a1
        a2 = self._forces(j + 1, x2, v2, tensions_n)[0]
        x3, v3 = x + 0.5 * h * v2, v + 0.5 * h * a2
        a3 = self._forces(j + 1, x3, v3, tensions_n)[0]
        x4, v4 = x + h * v3, v + h * a3
        a4 = self._forces(j + 2, x4, v4, tensions_n)[0]
        return (
            x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4),
            v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        )

    def observe(
        self, k: int, x: np.ndarray, v: np.ndarray, tensions_n: np.ndarray
    ) -> PendulumSample:
        """What the rig's truth record would hold at t = k dt (docs/model.md, sensor quantities)."""
        j = 2 * k
        d = self.deck
        q, qd = d.q[j], d.q_dot[j]
        _acc, lift, e, lengths = self._forces(j, x, v, tensions_n)
        s = q.T @ x
        s_dot = q.T @ v + qd.T @ x
        u = s - self._p_e
        u = u / math.sqrt(float(u @ u))
        tx = math.asin(max(-1.0, min(1.0, float(u[0]))))
        ty = math.atan2(float(u[1]), float(-u[2]))
        pull = float(q[2] @ (e.T @ tensions_n))
        return PendulumSample(
            theta_x_rad=tx,
            theta_y_rad=ty,
            deck_m=(float(s[0]), float(s[1])),
            offset_m=s[:2] - self._s0[:2],
            offset_rate_m_s=s_dot[:2].copy(),
            lift_tension_n=float(lift),
            lift_pull_n=pull,
            lengths_m=lengths,
            length_rates_m_s=-(e @ s_dot),
        )
