"""The preview bound: an ideal-actuator controller that knows the ship's motion ahead.

Every ``step_s`` it solves a QP over the next ``horizon_steps`` steps: the payload's deck-plane
displacement d from the hold point and its rate (relative to the deck) as the state, the three
tensions as the input, the linearised swing

    m d'' = A T - F(t) - K(t) d - C(t) d',
    K = (T_L / H) I + sum_i (T_i / L_i) (I - e_i e_i^T)_xy + m (Q^T Q'')_xy,   C = 2 m (Q^T Q')_xy

(F the force perfect hold needs, from the known deck motion; T_L the lifting cable's tension;
the geometric stiffness of the cables and the rotating frame's terms are evaluated along the
last plan), the tensions within [t_min, t_max], the cables' vertical pull within the allocation's
limit and the lifting cable at or above the slack-sling floor, at every step of the horizon. It
minimises the displacement and its rate (and, lightly, the tensions above the pretension and
their steps), applies the first step's tensions to the nonlinear pendulum of
:mod:`~ppcdm_ctrl.tools.bound.pendulum` (ideal tension actuators, the true state fed back
without noise or delay) and starts again from the state reached.

What it reaches is *achievable* within the limits (the tensions are checked against them on the
nonlinear trajectory), so its η figures are a floor under what the best controller could reach
and a target for a real one; the cost is quadratic, not the peak-to-peak metric, so the true
optimum of the η figures may lie a little higher. The external push is not previewed by default:
no controller knows it before it acts (``preview_push``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ppcdm_ctrl.tools.bound.pendulum import IdealPendulum
from ppcdm_ctrl.tools.bound.solver import osqp_module, sparse_module
from ppcdm_ctrl.tools.bound.world import World
from sim_plant.cables import COULOMB_SMOOTHING_RAD_S

MM = 1000.0  # the QP's state is in mm and mm/s (weights of order one)
NX, NU = 4, 3


@dataclass(frozen=True)
class PreviewSettings:
    """Horizon, step and weights of the preview QP (weights per mm², (mm/s)², N²)."""

    step_s: float = 0.02
    horizon_steps: int = 100
    substeps: int = 4
    position_weight: float = 1.0
    velocity_weight: float = 0.3
    terminal_factor: float = 10.0
    tension_weight: float = 1e-5
    tension_step_weight: float = 1e-4
    # the vertical-pull and floor rows are kept this far inside: the QP writes them at the hold
    # point and the step's start, the pendulum is a little off the one and later than the other
    margin_n: float = 1.0
    preview_push: bool = False

    def __post_init__(self) -> None:
        if not self.step_s > 0.0 or self.horizon_steps < 2 or self.substeps < 1:
            raise ValueError(
                f"preview settings: need step_s > 0, horizon_steps >= 2, substeps >= 1, got "
                f"{self.step_s}, {self.horizon_steps}, {self.substeps}"
            )


@dataclass
class PreviewRun:
    """The bound's trajectory (every substep) and what it commanded (every step)."""

    t_s: np.ndarray
    theta_x_rad: np.ndarray
    theta_y_rad: np.ndarray
    x_deck_m: np.ndarray
    y_deck_m: np.ndarray
    lift_tension_n: np.ndarray
    lift_pull_n: np.ndarray
    length_rates_m_s: np.ndarray  # (n, 3)
    drive_force_n: np.ndarray  # (n, 3) tension - winch inertia and friction: torque / r
    command_t_s: np.ndarray
    tensions_n: np.ndarray  # (steps, 3)
    solver_failures: int
    solve_s: float

    def metrics(self, t_from_s: float = 0.0) -> dict[str, float]:
        """The figures ``sim_plant.metrics.compute_metrics`` gives a run (the η inputs), and
        the limits' figures, from *t_from_s*."""
        from sim_plant.metrics import swing_space_cm2

        w = self.t_s >= t_from_s - 1e-12
        cw = self.command_t_s >= t_from_s - 1e-12
        deg = 180.0 / math.pi
        tens = self.tensions_n[cw]
        return {
            "theta_x_pp_deg": float(np.ptp(self.theta_x_rad[w]) * deg),
            "theta_y_pp_deg": float(np.ptp(self.theta_y_rad[w]) * deg),
            "swing_space_cm2": swing_space_cm2(self.x_deck_m[w], self.y_deck_m[w]),
            "cable_tension_min_n": float(np.min(tens)),
            "cable_tension_max_n": float(np.max(tens)),
            "lift_tension_min_n": float(np.min(self.lift_tension_n[w])),
            "lift_pull_max_n": float(np.max(self.lift_pull_n[w])),
            "cable_speed_max_m_s": float(np.max(np.abs(self.length_rates_m_s[w]))),
            "drive_force_max_n": float(np.max(np.abs(self.drive_force_n[w]))),
        }


class PreviewQP:
    """The receding-horizon QP of one world, set up once; every solve updates its data."""

    def __init__(self, world: World, settings: PreviewSettings) -> None:
        self.world, self.cfg = world, settings
        osqp, self._sparse = osqp_module(), sparse_module()
        self._ok = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        n = settings.horizon_steps
        self.n = n
        geo = world.geometry
        self.a = geo.a_matrix
        self.normal = geo.normal
        self.u_ref = balanced_pretension(self.a, world.limits.t_pre_n)
        self._rows, self._cols = self._pattern()
        ids = self._sparse.coo_matrix(
            (np.arange(1, self._rows.size + 1, dtype=float), (self._rows, self._cols)),
            shape=(9 * n, (NX + NU) * n),
        ).tocsc()
        ids.sort_indices()
        self._perm = ids.data.astype(np.int64) - 1
        self._a_csc = ids
        self._p = self._cost()
        self._solver = osqp.OSQP()
        lim = world.limits
        lo = np.concatenate(
            (np.zeros(NX * n), np.full(NU * n, lim.t_min_n), np.full(2 * n, -np.inf))
        )
        hi = np.concatenate(
            (np.zeros(NX * n), np.full(NU * n, lim.t_max_n), np.full(2 * n, np.inf))
        )
        self._lo, self._hi = lo, hi
        self._set_values(np.ones(self._rows.size))
        self._solver.setup(
            self._p,
            np.zeros((NX + NU) * n),
            self._a_csc,
            lo,
            hi,
            verbose=False,
            polishing=False,
            eps_abs=1e-6,
            eps_rel=1e-6,
            max_iter=20000,
        )
        self._last_x: np.ndarray | None = None

    # --- structure -------------------------------------------------------------------------
    def _pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of every stored entry of the constraint matrix, in value order.

        Variables: x_1..x_N (4 each), then u_0..u_{N-1} (3 each). Rows: the dynamics
        x_{k+1} - Phi_k x_k - Gamma_k u_k = g_k (4 per step), the tension box (3 per step),
        the vertical-pull row and the floor row (one per step each).
        """
        n, ux = self.n, NX * self.n
        k2, a2 = np.meshgrid(np.arange(n), np.arange(NX), indexing="ij")
        ident = (4 * k2 + a2, 4 * k2 + a2)
        k3, a3, b3 = np.meshgrid(np.arange(1, n), np.arange(NX), np.arange(NX), indexing="ij")
        phi = (4 * k3 + a3, 4 * (k3 - 1) + b3)
        k3, a3, c3 = np.meshgrid(np.arange(n), np.arange(NX), np.arange(NU), indexing="ij")
        gam = (4 * k3 + a3, ux + 3 * k3 + c3)
        k2, c2 = np.meshgrid(np.arange(n), np.arange(NU), indexing="ij")
        box = (ux + 3 * k2 + c2, ux + 3 * k2 + c2)
        lift = (7 * n + k2, ux + 3 * k2 + c2)
        floor = (8 * n + k2, ux + 3 * k2 + c2)
        parts = (ident, phi, gam, box, lift, floor)
        return (
            np.concatenate([p[0].ravel() for p in parts]),
            np.concatenate([p[1].ravel() for p in parts]),
        )

    def _set_values(self, values: np.ndarray) -> np.ndarray:
        """Store *values* (pattern order) in the CSC matrix; returns its data array."""
        self._a_csc.data = values[self._perm]
        return self._a_csc.data

    def _cost(self):
        """P (upper triangle) of ½ zᵀPz: state weights, tension weight, tension-step weight."""
        c, n = self.cfg, self.n
        wx = np.tile([c.position_weight] * 2 + [c.velocity_weight] * 2, n)
        wx[-NX:] *= c.terminal_factor
        r, rd = c.tension_weight, c.tension_step_weight
        diag_u = np.full(NU * n, 2.0 * (r + 2.0 * rd))
        diag_u[-NU:] = 2.0 * (r + rd)
        diag = np.concatenate((2.0 * wx, diag_u))
        size = (NX + NU) * n
        off = np.full(NU * (n - 1), -2.0 * rd)
        base = NX * n
        rows = np.concatenate((np.arange(size), base + np.arange(NU * (n - 1))))
        cols = np.concatenate((np.arange(size), base + NU + np.arange(NU * (n - 1))))
        return self._sparse.csc_matrix(
            (np.concatenate((diag, off)), (rows, cols)), shape=(size, size)
        )

    # --- one solve -------------------------------------------------------------------------
    def solve(
        self,
        x0: np.ndarray,
        t0_s: float,
        plan: np.ndarray,
        u_prev: np.ndarray,
    ) -> np.ndarray | None:
        """The planned tensions (N, 3) from state *x0* (mm, mm/s) at *t0_s*, the model along
        the last *plan* (N, 3); None if the solver fails."""
        c, n, w = self.cfg, self.n, self.world
        h = c.step_s
        t_mid = t0_s + h * (np.arange(n) + 0.5)
        dem = w.hold_demand(t_mid, with_push=c.preview_push)
        t_start = t0_s + h * np.arange(n)
        dem0 = w.hold_demand(t_start, with_push=c.preview_push)
        deck = w.deck(t_mid)
        m, geo = w.mass_kg, w.geometry
        lift_tension = dem.normal_n - plan @ self.normal
        # stiffness K (n, 2, 2) and damping C (n, 2, 2) along the plan
        proj = np.eye(3)[None] - np.einsum("ia,ib->iab", geo.directions, geo.directions)
        k_geo = np.einsum("ni,iab->nab", plan / geo.lengths_m, proj)[:, :2, :2]
        rot = np.einsum("nji,njk->nik", deck.q, deck.q_ddot)[:, :2, :2]
        cor = np.einsum("nji,njk->nik", deck.q, deck.q_dot)[:, :2, :2]
        stiff = (lift_tension / geo.hoist_m)[:, None, None] * np.eye(2) + k_geo + m * rot
        ac = np.zeros((n, NX, NX))
        ac[:, 0:2, 2:4] = np.eye(2)
        ac[:, 2:4, 0:2] = -stiff / m
        ac[:, 2:4, 2:4] = -2.0 * cor
        bc = np.zeros((NX, NU))
        bc[2:4] = MM * self.a / m
        wc = np.zeros((n, NX))
        wc[:, 2:4] = -MM * dem.force_n / m
        ach = ac * h
        phi = np.eye(NX)[None] + ach + 0.5 * ach @ ach
        psi = h * (np.eye(NX)[None] + 0.5 * ach)
        gam = psi @ bc
        g = np.einsum("nab,nb->na", psi, wc)
        values = np.concatenate(
            (
                np.ones(NX * n),
                -phi[1:].ravel(),
                -gam.ravel(),
                np.ones(NU * n),
                dem0.lift_rows.ravel(),
                np.tile(self.normal, n),
            )
        )
        lim = w.limits
        eq = g.copy()
        eq[0] += phi[0] @ x0
        lo, hi = self._lo, self._hi
        ne = NX * n
        lo[:ne] = hi[:ne] = eq.ravel()
        hi[ne + NU * n : ne + NU * n + n] = lim.lift_max_n - c.margin_n
        hi[ne + NU * n + n :] = dem0.normal_n - lim.lift_floor_n - c.margin_n
        q = np.zeros((NX + NU) * n)
        qu = q[ne:].reshape(n, NU)
        qu[:] = -2.0 * c.tension_weight * self.u_ref
        qu[0] -= 2.0 * c.tension_step_weight * u_prev
        self._solver.update(q=q, l=lo, u=hi, Ax=self._set_values(values))
        if self._last_x is not None:
            shifted = self._last_x.copy()
            xs = shifted[:ne].reshape(n, NX)
            xs[:-1] = xs[1:].copy()
            us = shifted[ne:].reshape(n, NU)
            us[:-1] = us[1:].copy()
            self._solver.warm_start(x=shifted)
        res = self._solver.solve(raise_error=False)
        if res.info.status_val not in self._ok or res.x is None:
            self._last_x = None
            return None
        self._last_x = res.x
        return res.x[ne:].reshape(n, NU).copy()


def balanced_pretension(a_matrix: np.ndarray, t_pre_n: float) -> np.ndarray:
    """T_pre n / min(n), n > 0 spanning A's null space: no net deck-plane force (allocation's
    balanced pretension); T_pre on each cable if no such n exists."""
    n = np.cross(a_matrix[0], a_matrix[1])
    if n.sum() < 0.0:
        n = -n
    if not np.all(n > 0.0):
        return np.full(3, t_pre_n)
    return t_pre_n * n / n.min()


def drive_force(
    world: World, tensions_n: np.ndarray, rates: np.ndarray, accels: np.ndarray
) -> np.ndarray:
    """What each drive must give at the drum, as a cable force (N; its torque / drum radius):
    the tension less the winch's inertia and friction (``sim_plant.cables`` winch law), for
    cable pay-out *rates* (m/s) and their *accels* (m/s^2)."""
    w = world.rig.winch
    r = w.drum_radius_m
    friction = (w.viscous_friction_n_m_s / r**2) * rates + (w.coulomb_friction_n_m / r) * np.tanh(
        rates / (r * COULOMB_SMOOTHING_RAD_S)
    )
    return tensions_n - world.limits.winch_mass_kg * accels - friction


def preview_bound(world: World, settings: PreviewSettings | None = None) -> PreviewRun:
    """Run the preview bound over *world*'s scenario."""
    cfg = settings or PreviewSettings()
    qp = PreviewQP(world, cfg)
    dt = cfg.step_s / cfg.substeps
    pend = IdealPendulum(world, dt)
    n_ctrl = math.ceil(world.scenario.duration_s / cfg.step_s - 1e-9)
    x, v = pend.initial_state()
    plan = np.tile(qp.u_ref, (cfg.horizon_steps, 1))
    u_prev = qp.u_ref.copy()
    rec = _Recorder(pend.n_steps + 1)
    cmd_t = np.empty(n_ctrl)
    cmd = np.empty((n_ctrl, 3))
    failures = 0
    solve_s = 0.0
    obs = pend.observe(0, x, v, u_prev)
    rec.add(0.0, obs)
    prev_rates = obs.length_rates_m_s
    k = 0
    for j in range(n_ctrl):
        t0 = j * cfg.step_s
        x0 = MM * np.concatenate((obs.offset_m, obs.offset_rate_m_s))
        c0 = time.perf_counter()
        new = qp.solve(x0, t0, np.vstack((plan[1:], plan[-1:])), u_prev)
        solve_s += time.perf_counter() - c0
        if new is None:
            failures += 1
            new = np.vstack((plan[1:], plan[-1:]))
        plan = new
        # into the tension box (the solver's tolerance); the vertical-pull and floor rows hold
        # with their margin, checked again on the nonlinear trajectory (PreviewRun.metrics)
        u = np.clip(plan[0], world.limits.t_min_n, world.limits.t_max_n)
        cmd_t[j], cmd[j] = t0, u
        u_prev = u
        for _ in range(cfg.substeps):
            if k >= pend.n_steps:
                break
            x, v = pend.step(k, x, v, u)
            k += 1
            obs = pend.observe(k, x, v, u)
            rates = obs.length_rates_m_s
            rec.add(k * dt, obs, drive_force(world, u, rates, (rates - prev_rates) / dt))
            prev_rates = rates
    return rec.run(cmd_t, cmd, failures, solve_s)


class _Recorder:
    """Preallocated per-substep arrays of the trajectory."""

    def __init__(self, n: int) -> None:
        self.i = 0
        self.t = np.empty(n)
        self.tx = np.empty(n)
        self.ty = np.empty(n)
        self.xd = np.empty(n)
        self.yd = np.empty(n)
        self.lift = np.empty(n)
        self.pull = np.empty(n)
        self.rates = np.empty((n, 3))
        self.drive = np.empty((n, 3))

    def add(self, t: float, o, drive: np.ndarray | None = None) -> None:
        i = self.i
        self.t[i], self.tx[i], self.ty[i] = t, o.theta_x_rad, o.theta_y_rad
        self.xd[i], self.yd[i] = o.deck_m
        self.lift[i], self.pull[i] = o.lift_tension_n, o.lift_pull_n
        self.rates[i] = o.length_rates_m_s
        self.drive[i] = drive if drive is not None else 0.0
        self.i += 1

    def run(
        self, command_t_s: np.ndarray, tensions_n: np.ndarray, failures: int, solve_s: float
    ) -> PreviewRun:
        i = self.i
        return PreviewRun(
            t_s=self.t[:i],
            theta_x_rad=self.tx[:i],
            theta_y_rad=self.ty[:i],
            x_deck_m=self.xd[:i],
            y_deck_m=self.yd[:i],
            lift_tension_n=self.lift[:i],
            lift_pull_n=self.pull[:i],
            length_rates_m_s=self.rates[:i],
            drive_force_n=self.drive[:i],
            command_t_s=command_t_s,
            tensions_n=tensions_n,
            solver_failures=failures,
            solve_s=solve_s,
        )
