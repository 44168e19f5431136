"""The predictive law (``mpc``): a constrained QP over a short horizon, solved every tick.

Model (per deck axis, linearised about the hold point straight below the boom tip): the
payload's deck-plane displacement d from the hold point obeys

    m d'' = A T - (m g / H) d - W(t)

where A T is the horizontal force of the three cable tensions T (``allocation``'s A) and W the
force the deck's motion asks of a payload that moves with it (``hold.deck_feedforward``), which
is predicted over the horizon from the ship-motion sensor: roll and pitch extrapolated from
their measured values, rates and accelerations, the acceleration held (the horizon, ~0.6 s, is
short against the ship's periods of 5 s and more; a harmonic extrapolation at a frequency
fitted online was tried and dropped: a poor early fit faulted sea-state-2 with a slack cable).
Air drag is left out of the model (the feedback takes it). The input (the tensions) is held
over each prediction step.

The decision variables are the three tensions at every step, so the constraints are explicit
and exact for the linearised model: T_min + margin <= T_i <= T_max - headroom (simple bounds),
ez . T <= (1 - margin) lift limit (the cables' vertical pull), and the cable speeds
|L'_i| = |A_i . d'| <= the speed limit at each predicted state (soft: a state already beyond
it cannot make the problem infeasible). The cost (Bryson scales, ``controller.mpc``) weighs d,
d', the tension above the pretension and the tension change per step.

The solver is DAQP (dense dual active set, warm-started from the last tick's multipliers).
When it fails, runs out of iterations or over its time budget, or gives a non-finite answer,
the law returns position hold's demand for that tick instead: counted in ``counts`` (the
controller's ``law_counts``, in status and the sim's summary), never silent.

The first step's force A T_0 is the demand; the allocation (``allocate``) realises it as a net
force with the least change from the pretension in force, within the same bounds.
"""

from __future__ import annotations

import math
import time
from typing import Any

import daqp
import numpy as np

from ppcdm_ctrl.control.allocation import (
    AllocationLimits,
    AllocationResult,
    allocate_min_norm,
    pretension_tensions,
)
from ppcdm_ctrl.control.laws import hold
from ppcdm_ctrl.control.laws.base import Law, LawInputs, Vec2
from ppcdm_ctrl.model.params import Controller

_SOFT = 8  # DAQP sense: a soft constraint
_OPTIMAL = (1, 2)  # DAQP exit flags: optimal; optimal with soft constraints violated
_INF = 1e30
_KNOTS = 4  # deck-motion force evaluated at this many steps, interpolated between


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix (scaling and squaring of a Taylor series)."""
    norm = float(np.max(np.sum(np.abs(m), axis=1)))
    k = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0.5 else 0
    a = m / 2.0**k
    out = np.eye(m.shape[0])
    term = np.eye(m.shape[0])
    for j in range(1, 16):
        term = term @ a / j
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


class Prediction:
    """The condensed prediction matrices of one (hoist length, tuning): constant between them.

    z_k = (d, d') at step k, z_{k+1} = Phi z_k + Gam (u_k - w_k). Stacked over the horizon,
    Z = Sx z_0 + Su (U - W); ``g`` = Su' Q Su and ``fz`` = Su' Q Sx enter the cost; ``vx``,
    ``vu`` are the velocity rows of Sx, Su (the speed constraints).
    """

    def __init__(self, mass_kg: float, g_m_s2: float, hoist_m: float, cfg: Controller) -> None:
        p = cfg.mpc
        n = p.horizon_steps
        w2 = g_m_s2 / hoist_m
        ac = np.array([[0.0, 1.0, 0.0], [-w2, 0.0, 1.0 / mass_kg], [0.0, 0.0, 0.0]])
        e = _expm(ac * p.step_s)
        phi, gam = e[:2, :2], e[:2, 2]
        sx = np.zeros((2 * n, 2))
        su = np.zeros((2 * n, n))
        pk = np.eye(2)
        powers = []
        for k in range(n):
            powers.append(pk @ gam)  # Phi^k Gam
            pk = phi @ pk
            sx[2 * k : 2 * k + 2] = pk
        for k in range(n):
            for j in range(k + 1):
                su[2 * k : 2 * k + 2, j] = powers[k - j]
        q = np.tile([p.position_scale_m**-2, p.velocity_scale_m_s**-2], n)
        q[-2:] *= p.terminal_factor
        self.g = su.T @ (q[:, None] * su)
        self.fz = su.T @ (q[:, None] * sx)
        self.vx = np.ascontiguousarray(sx[1::2])
        self.vu = np.ascontiguousarray(su[1::2])
        r_t = p.tension_scale_n**-2
        r_d = p.tension_step_scale_n**-2
        dtd = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
        dtd[-1, -1] = 1.0
        self.reg = r_t * np.eye(3 * n) + r_d * np.kron(dtd, np.eye(3))
        self.r_t, self.r_d = r_t, r_d
        self.tau = (np.arange(n) + 0.5) * p.step_s  # mid-step times of the disturbance
        # the disturbance is evaluated at a few knots and interpolated (cubic Lagrange)
        knots = np.unique(np.linspace(0, n - 1, min(n, _KNOTS)).round().astype(int))
        tk = self.tau[knots]
        lag = np.ones((n, knots.size))
        for j in range(knots.size):
            for m in range(knots.size):
                if m != j:
                    lag[:, j] *= (self.tau - tk[m]) / (tk[j] - tk[m])
        self.knot_tau, self.lagrange = tk, lag
        self.hoist_m = hoist_m
        self.cfg = cfg
        self.n = n
        # workspace, filled in place every tick
        self.h4 = np.empty((n, 3, n, 3))
        self.h = self.h4.reshape(3 * n, 3 * n)
        self.amat = np.zeros((4 * n, 3 * n))
        self.lift3 = self.amat[:n].reshape(n, n, 3)  # a view: lift row k is block (k, k)
        self.diag = np.arange(n)
        self.speed4 = self.amat[n:].reshape(n, 3, n, 3)
        self.bu = np.empty(7 * n)
        self.bl = np.empty(7 * n)
        self.bu[3 * n : 4 * n] = 0.0
        self.bl[3 * n : 4 * n] = -_INF
        self.sense = np.zeros(7 * n, dtype=np.intc)
        self.sense[4 * n :] = _SOFT
        self.w = np.empty((n, 2))
        self.wk = np.empty((knots.size, 2))
        self.g4 = self.g[:, None, :, None]
        self.vu4 = -self.vu[:, None, :, None]


class MpcState:
    """One controller's predictive-law state: the prediction, warm start, counters."""

    def __init__(self, x: LawInputs) -> None:
        self.counts = {"solved": 0, "fallback": 0, "solver_failed": 0, "timeout": 0}
        self.warm_start = True
        self.pred: Prediction | None = None
        self.lam: np.ndarray | None = None
        self.t_prev: np.ndarray | None = None
        self.last_tensions_n: np.ndarray | None = None  # the QP's whole plan (3 per step)
        self.last_status = "not run"
        self.last_solve_s = 0.0
        self.fallback = False
        self.force_failure = False  # tests: make the next solves fail

    def prediction(self, x: LawInputs) -> Prediction:
        """The prediction for this tick's hoist length and tuning (rebuilt on a change)."""
        h = x.hoist_m if math.isfinite(x.hoist_m) and x.hoist_m > 0.05 else math.nan
        p = self.pred
        if math.isnan(h):
            if p is not None and p.cfg is x.cfg:
                return p
            h = 1.0
        if p is None or p.cfg is not x.cfg or abs(h - p.hoist_m) > 0.01 * p.hoist_m:
            p = self.pred = Prediction(x.mass_kg, x.g_m_s2, h, x.cfg)
            self.lam = None
        return p


def _fin(v: float) -> float:
    return v if math.isfinite(v) else 0.0


def disturbance(x: LawInputs, st: MpcState, pred: Prediction) -> np.ndarray:
    """The deck-motion force W (N x 2, N) over the horizon, from the ship-motion sensor."""
    geo = x.geometry
    assert geo is not None
    r, rd = x.roll_rad, _fin(x.roll_rate_rad_s)
    p, pd = x.pitch_rad, _fin(x.pitch_rate_rad_s)
    w, m, g, p0 = pred.w, x.mass_kg, x.g_m_s2, geo.hold_point_m
    mode = x.cfg.mpc.deck_prediction
    if not x.cfg.hold.feedforward:
        w[:] = 0.0
        return w
    if mode == "none":
        w[:] = hold.deck_feedforward(m, g, p0, r, rd, x.roll_acc_rad_s2, p, pd, x.pitch_acc_rad_s2)
        return w
    wk = pred.wk
    ra, pa = x.roll_acc_rad_s2, x.pitch_acc_rad_s2
    for k, tau in enumerate(pred.knot_tau):  # the acceleration held over the horizon
        rk, rdk = r + tau * (rd + 0.5 * tau * ra), rd + tau * ra
        pk, pdk = p + tau * (pd + 0.5 * tau * pa), pd + tau * pa
        wk[k] = hold.deck_feedforward(m, g, p0, rk, rdk, ra, pk, pdk, pa)
    np.matmul(pred.lagrange, wk, out=w)
    return w


def solve(x: LawInputs, st: MpcState) -> np.ndarray | None:
    """The QP's tensions (3 per step, N x 3) for this tick, or None (counted) on failure."""
    geo = x.geometry
    assert geo is not None
    pred = st.prediction(x)
    cfg, mp = x.cfg, x.cfg.mpc
    lim = cfg.limits
    n = pred.n
    a2 = np.array(geo.a_matrix)
    ez = np.array(geo.ez_inertial)
    ata = a2.T @ a2
    base = AllocationLimits(
        t_min_n=lim.t_min_n,
        t_max_n=lim.t_max_n - lim.headroom_n,
        lift_max_n=lim.lift_fraction * x.mass_kg * x.g_m_s2,
        t_pre_n=lim.t_pre_n,
        pretension=lim.pretension,
    )
    tb = np.array(pretension_tensions(geo.a_matrix, geo.ez_inertial, base).tensions_n)
    s, p0, v = geo.payload_m, geo.hold_point_m, geo.payload_rate_m_s
    z0 = np.array([[s[0] - p0[0], s[1] - p0[1]], [v[0], v[1]]])  # rows d, d'; columns x, y
    w = disturbance(x, st, pred)
    t_prev = st.t_prev if st.t_prev is not None else tb
    # cost 0.5 T'HT + f'T; H = G (x) A'A + regularisation
    np.multiply(pred.g4, ata[None, :, None, :], out=pred.h4)
    h = pred.h
    h += pred.reg
    gz = pred.fz @ z0 - pred.g @ w  # N x 2
    f = (gz @ a2).ravel()
    f -= np.tile(pred.r_t * tb, n)
    f[:3] -= pred.r_d * t_prev
    # constraints: bounds (3N), lift rows (N), speed rows (3N, soft)
    amat, bu, bl = pred.amat, pred.bu, pred.bl
    pred.lift3[pred.diag, pred.diag] = ez
    np.multiply(pred.vu4, ata[None, :, None, :], out=pred.speed4)
    hv = pred.vx @ z0 - pred.vu @ w  # predicted velocity with zero force, N x 2
    c = (hv @ a2).ravel()  # minus the cable speed offsets
    vmax = lim.max_cable_speed_m_s
    bu[: 3 * n] = lim.t_max_n - lim.headroom_n
    bl[: 3 * n] = lim.t_min_n + mp.tension_margin_n
    bu[3 * n : 4 * n] = (1.0 - mp.lift_margin) * base.lift_max_n
    np.add(c, vmax, out=bu[4 * n :])
    np.subtract(c, vmax, out=bl[4 * n :])
    sense = pred.sense.copy()
    kw: dict[str, Any] = {}
    if st.warm_start and st.lam is not None:
        kw["dual_start"] = st.lam
    t0 = time.perf_counter()
    try:
        if st.force_failure:
            raise RuntimeError("forced solver failure (test)")
        t, _fval, flag, info = daqp.solve(
            h, f, amat, bu, bl, sense,
            iter_limit=mp.iteration_limit, time_limit=mp.solver_time_limit_s,
        )  # fmt: skip
    except (RuntimeError, ValueError, TypeError) as exc:
        st.last_solve_s = time.perf_counter() - t0
        st.counts["solver_failed"] += 1
        st.last_status = f"solver error: {exc}"
        st.lam = None
        return None
    st.last_solve_s = dt = time.perf_counter() - t0
    if flag not in _OPTIMAL or not np.all(np.isfinite(t)):
        st.counts["solver_failed"] += 1
        st.last_status = f"DAQP exit flag {flag}"
        st.lam = None
        return None
    if dt > mp.solver_time_limit_s:
        st.counts["timeout"] += 1
        st.last_status = f"solve took {1e3 * dt:.3f} ms > {1e3 * mp.solver_time_limit_s:.3f} ms"
        return None
    st.lam = info["lam"]
    st.last_status = "optimal"
    st.counts["solved"] += 1
    return t.reshape(n, 3)


def force(x: LawInputs) -> Vec2:
    """The first step's net horizontal force A T_0 of the QP; hold's demand if it failed."""
    st: MpcState = x.state
    geo = x.geometry
    assert st is not None and geo is not None  # the controller fills both before any law runs
    plan = solve(x, st)
    if plan is None:
        st.counts["fallback"] += 1
        st.fallback = True
        st.t_prev = None
        return hold.force(x)
    st.fallback = False
    st.last_tensions_n = plan
    t0 = plan[0]
    st.t_prev = t0
    a = geo.a_matrix
    return (
        a[0][0] * t0[0] + a[0][1] * t0[1] + a[0][2] * t0[2],
        a[1][0] * t0[0] + a[1][1] * t0[1] + a[1][2] * t0[2],
    )


def allocate(A: Any, ez: Any, F_d: Vec2, limits: AllocationLimits) -> AllocationResult:
    """Realise *F_d* as the net horizontal force: min-norm on the increment F_d - A F_b.

    With the balanced pretension A F_b = 0 and this is ``allocate_min_norm`` itself; with the
    constant one it takes the pretension's own net force out, so the QP's force is what acts.
    """
    fb = pretension_tensions(A, ez, limits)
    if fb.invalid_input:
        return allocate_min_norm(A, ez, F_d, limits)
    t = fb.tensions_n
    fx = F_d[0] - (A[0][0] * t[0] + A[0][1] * t[1] + A[0][2] * t[2])
    fy = F_d[1] - (A[1][0] * t[0] + A[1][1] * t[1] + A[1][2] * t[2])
    return allocate_min_norm(A, ez, (fx, fy), limits)


LAW = Law(force=force, allocate=allocate, new_state=MpcState)
