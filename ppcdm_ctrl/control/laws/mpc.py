"""The predictive law (``mpc``): a constrained QP over a short horizon, solved every tick.

Model (per deck axis, linearised about the hold point straight below the boom tip): the
payload's deck-plane displacement d from the hold point obeys

    m d'' = A T - (m g / H) d - W(t)

where A T is the horizontal force of the three cable tensions T (``allocation``'s A) and W the
force the deck's motion asks of a payload that moves with it (``hold.deck_feedforward``), which
is predicted over the horizon from the ship-motion sensor: roll and pitch extrapolated from
their measured values, rates and accelerations, the acceleration held (``taylor``), or along
the oscillation through them at each axis' frequency estimated online (``harmonic``: it
predicts the deck's acceleration 1-1.5 s ahead with a third to a half of the Taylor error, but
bought nothing measurable in sea-state-3, so it is not the default; a harmonic fit tried
earlier, without the Taylor start, faulted sea-state-2 with a slack cable). Air drag is left
out of the model (the feedback takes it). The input (the tensions) is held over each step.

The plan starts ``latency_s`` (25 ms, a whole number of ticks) ahead: the measured state,
some 12-20 ms old (the swing sensor and the estimate's lag), is run forward through the model
tick by tick under the forces already applied in the last ticks (the targets' net force, after
the engage ramp and the allocation: the tension loop realises a target some 5-10 ms late, so
they act over [now, now + latency_s]), the deck force taken at that window's middle, and the
deck's motion is predicted from now + latency_s on (``state_ahead``). The controller records
those forces (``applied``) and clears them with the warm start on entering ACTIVE (``engage``).
Without it the loop's fast mode (about 3 Hz) had so little damping left that 20 ms more sensor
delay, a hoist 10 % shorter than the encoder reads, or a payload 40 % lighter than the model's
before the mass estimate converged made it grow (SAFE on a slack cable; a slack lifting cable).
The cost: a push the model cannot know is met a little later (the push's θy 93.9 %
against 95.7 % with latency_s 0, through the bus: benchmarks/control_quality.py, the command in
docs/control.md); a disturbance estimate that gave it back undid the compensation under an
unknown delay (docs/control.md).

The grid is non-uniform: ``short_steps`` of ``step_s`` (50 ms: the reaction to a push), then
``long_step_s`` (100 ms) to a horizon of 1.7 s (the lift-limited episode of sea-state-3 wants
the longer look: 0.6 s of uniform 50 ms steps gave theta_y 88 % there where 1.7 s gives 91 %).
Stage weights count in proportion to a step's length.

The decision variables are the three tensions at every step, so the constraints are explicit
and exact for the linearised model: T_min + margin <= T_i <= T_max - headroom (simple bounds),
ez_k . T <= (1 - margin) lift limit (the cables' vertical pull; ez_k the cables' inertial
vertical parts at step k, turned with the predicted roll and pitch, the cables' ship-frame
directions held), and the cable speeds |L'_i| = |A_i . d'| <= the speed limit at each
predicted state of the short steps (soft: a state already beyond it cannot make the problem
infeasible; far from binding when the payload is held). The cost (Bryson scales,
``controller.mpc``) weighs d, d', the tension above the pretension and the tension change per
step.

The solver is DAQP (dense dual active set, warm-started from the last tick's multipliers).
When it fails, runs out of iterations or over its time budget, or gives a non-finite answer,
the law returns position hold's demand for that tick instead: counted in ``counts`` (the
controller's ``law_counts``, in status and the sim's summary), never silent.

The first step's force A T_0 is the demand; the allocation (``allocate``) realises it as a net
force with the least change from the pretension in force, within the same bounds: its floor is
the plan's, t_min + ``tension_margin_n`` (``floor_margin_n``; with the plain t_min it put a
cable at 10 N where the plan had 15 N, and the true tension dipped to 4 N).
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
REBUILD_SHARE = 0.01  # the prediction is rebuilt when the hoist or the mass estimate moves more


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
        dts = np.array(p.step_lengths_s)
        w2 = g_m_s2 / hoist_m
        ac = np.array([[0.0, 1.0, 0.0], [-w2, 0.0, 1.0 / mass_kg], [0.0, 0.0, 0.0]])
        steps = {}  # (Phi, Gam) per distinct step length
        # over the loop's latency the state moves on under the forces demanded in its last
        # ticks: the plan starts from the state predicted that far ahead (``latency_s``), tick
        # by tick with each tick's force (z_lat = Phi^N z0 + sum_j Phi^(N-1-j) Gam (F_j - W))
        tick = 1.0 / cfg.rate_hz
        self.n_lat = n_lat = latency_ticks(cfg)
        self.latency_s = lat = n_lat * tick
        e = _expm(ac * tick)
        phi1, gam1 = e[:2, :2], e[:2, 2]
        self.phi_lat = np.linalg.matrix_power(phi1, n_lat)
        self.g_lat = np.zeros((2, n_lat))  # column j: the force of the j-th tick, oldest first
        for j in range(n_lat):
            self.g_lat[:, j] = np.linalg.matrix_power(phi1, n_lat - 1 - j) @ gam1
        self.g_lat_sum = self.g_lat.sum(axis=1)
        for dt in set(p.step_lengths_s):
            e = _expm(ac * dt)
            steps[dt] = (e[:2, :2], e[:2, 2])
        sx = np.zeros((2 * n, 2))
        su = np.zeros((2 * n, n))
        pk = np.eye(2)
        for k, dt in enumerate(p.step_lengths_s):
            phi, gam = steps[dt]
            pk = phi @ pk
            sx[2 * k : 2 * k + 2] = pk
            su[2 * k : 2 * k + 2, k] = gam
            if k > 0:
                su[2 * k : 2 * k + 2, :k] = phi @ su[2 * k - 2 : 2 * k, :k]
        # stage weights in proportion to the time a step stands for (a long step counts more)
        rel = dts / p.step_s
        q = np.repeat(rel, 2) * np.tile([p.position_scale_m**-2, p.velocity_scale_m_s**-2], n)
        q[-2:] *= p.terminal_factor
        self.sx, self.su = sx, su  # kept for the tests and the benchmark
        self.g = su.T @ (q[:, None] * su)
        self.fz = su.T @ (q[:, None] * sx)
        # the cable speeds are checked over the short steps only: far from binding when the
        # payload is held (the bound's 0.04 m/s against 1.5), and 3 rows a step cost solve time
        ns = self.n_speed = p.short_steps
        self.vx = np.ascontiguousarray(sx[1::2][:ns])
        self.vu = np.ascontiguousarray(su[1::2][:ns])
        r_t = p.tension_scale_n**-2
        r_d = p.tension_step_scale_n**-2
        dtd = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
        dtd[-1, -1] = 1.0
        self.reg = r_t * np.kron(np.diag(rel), np.eye(3)) + r_d * np.kron(dtd, np.eye(3))
        self.r_t, self.r_d = r_t, r_d
        self.rt_rel = np.repeat(r_t * rel, 3)  # the linear term's tension weights, per variable
        self.tau = np.cumsum(dts) - 0.5 * dts  # mid-step times of the disturbance
        # the disturbance is evaluated at a few knots and interpolated (cubic Lagrange)
        knots = np.unique(np.linspace(0, n - 1, min(n, _KNOTS)).round().astype(int))
        tk = self.tau[knots]
        lag = np.ones((n, knots.size))
        for j in range(knots.size):
            for m in range(knots.size):
                if m != j:
                    lag[:, j] *= (self.tau - tk[m]) / (tk[j] - tk[m])
        # the horizon starts latency_s ahead: its times, from now, shifted by it
        self.knot_tau, self.lagrange = tk + lat, lag
        self.tau += lat
        self.hoist_m = hoist_m
        self.mass_kg = mass_kg
        self.cfg = cfg
        self.n = n
        # workspace, filled in place every tick
        self.h4 = np.empty((n, 3, n, 3))
        self.h = self.h4.reshape(3 * n, 3 * n)
        self.amat = np.zeros((n + 3 * ns, 3 * n))
        self.lift3 = self.amat[:n].reshape(n, n, 3)  # a view: lift row k is block (k, k)
        self.diag = np.arange(n)
        self.speed4 = self.amat[n:].reshape(ns, 3, n, 3)
        self.bu = np.empty(4 * n + 3 * ns)
        self.bl = np.empty(4 * n + 3 * ns)
        self.bu[3 * n : 4 * n] = 0.0
        self.bl[3 * n : 4 * n] = -_INF
        self.sense = np.zeros(4 * n + 3 * ns, dtype=np.intc)
        self.sense[4 * n :] = _SOFT
        self.w = np.empty((n, 2))
        self.w_lat = np.zeros(2)  # the deck force over the latency window (its middle)
        self.z_lat = np.empty((2, 2))  # state_ahead's result and scratch (rows d, d')
        self.z_tmp = np.empty((2, 2))
        self.wk = np.empty((knots.size, 2))
        # the inertial vertical in ship axes (row 2 of Q) at the knots and at every step
        self.zk = np.empty((knots.size, 3))
        self.zrow = np.empty((n, 3))
        self.ez_steps = np.empty((n, 3))
        self.dirs = np.empty((3, 3))  # ship-frame cable directions, one column per cable
        self.g4 = self.g[:, None, :, None]
        self.vu4 = -self.vu[:, None, :, None]


class Frequency:
    """One deck axis' frequency, online: omega = rms(rate) / rms(angle - its mean), each an
    exponential average over ``window_s`` (exact for one sinusoid; no fit that can go wrong
    early: until a window of data is in, ``omega`` is 0, i.e. the Taylor prediction)."""

    __slots__ = ("mean", "omega", "seen_s", "var_angle", "var_rate")

    def __init__(self) -> None:
        self.mean = self.var_angle = self.var_rate = self.seen_s = self.omega = 0.0

    def update(self, angle: float, rate: float, dt: float, window_s: float, band) -> float:
        """Fold in one sample; the frequency (rad/s) clipped into *band* (w_lo, w_hi), or 0."""
        if not (math.isfinite(angle) and math.isfinite(rate)) or dt <= 0.0:
            return self.omega
        a = min(dt / window_s, 1.0)
        self.mean += a * (angle - self.mean)
        dev = angle - self.mean
        self.var_angle += a * (dev * dev - self.var_angle)
        self.var_rate += a * (rate * rate - self.var_rate)
        self.seen_s += dt
        if self.seen_s < window_s or not self.var_angle > 0.0:
            self.omega = 0.0
        else:
            w = math.sqrt(self.var_rate / self.var_angle)
            self.omega = min(max(w, band[0]), band[1])
        return self.omega


def _oscillate(angle: float, rate: float, acc: float, omega: float, tau: float):
    """Angle, rate, acceleration *tau* s ahead on c + A cos(wt) + B sin(wt) through the
    measured angle, rate and acceleration (the Taylor prediction, acceleration held, if w = 0)."""
    if omega <= 0.0:
        return angle + tau * (rate + 0.5 * tau * acc), rate + tau * acc, acc
    w2 = omega * omega
    a, b = -acc / w2, rate / omega
    c, s = math.cos(omega * tau), math.sin(omega * tau)
    return (
        angle - a + a * c + b * s,
        omega * (b * c - a * s),
        -w2 * (a * c + b * s),
    )


class MpcState:
    """One controller's predictive-law state: the prediction, warm start, counters."""

    def __init__(self, x: LawInputs) -> None:
        latency_ticks(x.cfg)  # refuse a latency that is not whole ticks when the law is built
        self.counts = {"solved": 0, "fallback": 0, "solver_failed": 0, "timeout": 0}
        self.warm_start = True
        self.pred: Prediction | None = None
        self.lam: np.ndarray | None = None
        self.t_prev: np.ndarray | None = None
        # the net forces applied in the last ticks (oldest first): in effect over the latency
        self.f_hist = np.zeros((0, 2))
        self.last_tensions_n: np.ndarray | None = None  # the QP's whole plan (3 per step)
        self.last_status = "not run"
        self.last_solve_s = 0.0
        self.fallback = False
        self.force_failure = False  # tests: make the next solves fail
        self.roll_freq = Frequency()
        self.pitch_freq = Frequency()

    def history(self, n: int) -> np.ndarray:
        """The last *n* ticks' forces (n x 2, oldest first; zeros before the first)."""
        h = self.f_hist
        if h.shape[0] != n:
            new = np.zeros((n, 2))
            k = min(n, h.shape[0])
            if k:
                new[n - k :] = h[h.shape[0] - k :]
            self.f_hist = h = new
        return h

    def push_force(self, fx: float, fy: float) -> None:
        """Record this tick's applied net force (the newest of the latency window)."""
        h = self.f_hist
        n = h.shape[0]
        if n:
            h[: n - 1] = h[1:]
            h[n - 1, 0], h[n - 1, 1] = fx, fy

    def engage(self) -> None:
        """Entering ACTIVE (or DEGRADED): forget the forces and the warm start of an earlier
        engagement (HOLD, a stop, a re-arm): none of them is in flight now."""
        self.f_hist[:] = 0.0
        self.t_prev = None
        self.lam = None

    def prediction(self, x: LawInputs) -> Prediction:
        """The prediction for this tick's hoist length, payload mass and tuning (rebuilt when
        one changes: the hoist or the mass estimate by more than ``REBUILD_SHARE``)."""
        h = x.hoist_m if math.isfinite(x.hoist_m) and x.hoist_m > 0.05 else math.nan
        p = self.pred
        if math.isnan(h):
            if p is not None and p.cfg is x.cfg:
                return p
            h = 1.0
        if (
            p is None
            or p.cfg is not x.cfg
            or abs(h - p.hoist_m) > REBUILD_SHARE * p.hoist_m
            or abs(x.mass_kg - p.mass_kg) > REBUILD_SHARE * p.mass_kg
        ):
            p = self.pred = Prediction(x.mass_kg, x.g_m_s2, h, x.cfg)
            self.lam = None
        return p


def _fin(v: float) -> float:
    return v if math.isfinite(v) else 0.0


def disturbance(x: LawInputs, st: MpcState, pred: Prediction) -> np.ndarray:
    """The deck-motion force W (N x 2, N) over the horizon, from the ship-motion sensor, and
    (``pred.w_lat``) the one in the middle of the latency window [now, now + latency_s], the
    time the forces already applied act over before the plan's first step."""
    geo = x.geometry
    assert geo is not None
    r, rd = x.roll_rad, _fin(x.roll_rate_rad_s)
    p, pd = x.pitch_rad, _fin(x.pitch_rate_rad_s)
    w, m, g, p0 = pred.w, x.mass_kg, x.g_m_s2, geo.hold_point_m
    mode = x.cfg.mpc.deck_prediction
    if mode == "none":
        pred.zrow[:] = _vertical(r, p)
        if x.cfg.hold.feedforward:
            ra, pa = x.roll_acc_rad_s2, x.pitch_acc_rad_s2
            w[:] = hold.deck_feedforward(m, g, p0, r, rd, ra, p, pd, pa)
        else:
            w[:] = 0.0
        pred.w_lat[:] = w[0]
        return w
    wk, zk = pred.wk, pred.zk
    ra, pa = x.roll_acc_rad_s2, x.pitch_acc_rad_s2
    wr = wp = 0.0
    if mode == "harmonic":
        mp = x.cfg.mpc
        lo, hi = mp.harmonic_min_period_s, mp.harmonic_max_period_s
        band = (2.0 * math.pi / hi, 2.0 * math.pi / lo)
        dt = 1.0 / x.cfg.rate_hz
        wr = st.roll_freq.update(r, rd, dt, mp.harmonic_window_s, band)
        wp = st.pitch_freq.update(p, pd, dt, mp.harmonic_window_s, band)
    for k, tau in enumerate(pred.knot_tau):
        rk, rdk, rak = _oscillate(r, rd, ra, wr, tau)
        pk, pdk, pak = _oscillate(p, pd, pa, wp, tau)
        wk[k] = hold.deck_feedforward(m, g, p0, rk, rdk, rak, pk, pdk, pak)
        zk[k] = _vertical(rk, pk)
    np.matmul(pred.lagrange, zk, out=pred.zrow)
    if not x.cfg.hold.feedforward:
        w[:] = 0.0
        pred.w_lat[:] = 0.0
        return w
    np.matmul(pred.lagrange, wk, out=w)
    if pred.n_lat > 0:
        tau = 0.5 * pred.latency_s
        rk, rdk, rak = _oscillate(r, rd, ra, wr, tau)
        pk, pdk, pak = _oscillate(p, pd, pa, wp, tau)
        pred.w_lat[:] = hold.deck_feedforward(m, g, p0, rk, rdk, rak, pk, pdk, pak)
    return w


def _vertical(roll: float, pitch: float) -> tuple[float, float, float]:
    """The inertial vertical in ship axes (row 2 of the deck rotation Q)."""
    cp = math.cos(pitch)
    return (-math.sin(pitch), cp * math.sin(roll), cp * math.cos(roll))


def predicted_vertical_pull(x: LawInputs, pred: Prediction, a2: np.ndarray) -> np.ndarray:
    """Each cable's inertial vertical component at every step (N x 3), the deck's roll and
    pitch as predicted (``disturbance`` fills them): the lift rows' coefficients.

    The cables' ship-frame directions are held (the payload near the hold point, the anchors
    and the boom tip ship-fixed); the vertical turns with the deck. Their deck-normal parts
    come from this tick's inertial vertical parts and the measured roll and pitch.
    """
    geo = x.geometry
    assert geo is not None
    z0 = _vertical(x.roll_rad, x.pitch_rad)
    d = pred.dirs
    d[0], d[1] = a2[0], a2[1]
    ez = geo.ez_inertial
    for i in range(3):
        d[2, i] = (ez[i] - z0[0] * a2[0, i] - z0[1] * a2[1, i]) / z0[2]
    return np.matmul(pred.zrow, d, out=pred.ez_steps)


def state_ahead(pred: Prediction, st: MpcState, z0: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """The measured state *z0* (rows d, d'; columns x, y) ``latency_s`` ahead: the model run
    tick by tick under the forces applied in the last ticks and the deck force *w0*. In
    ``pred``'s buffer (no allocation in the tick): valid until the next call.

    Without it the plan starts from a state some 25 ms old and its first step acts some 10 ms
    late; the loop's fast mode (some 3 Hz) then lost its damping to 20 ms more sensor delay,
    a 10 % shorter hoist or 40 % less mass than the model's (robustness on sea-state-2).
    """
    if pred.n_lat == 0:
        return z0
    z, tmp = pred.z_lat, pred.z_tmp
    np.matmul(pred.phi_lat, z0, out=z)
    np.matmul(pred.g_lat, st.history(pred.n_lat), out=tmp)
    z += tmp
    np.multiply.outer(pred.g_lat_sum, w0, out=tmp)
    z -= tmp
    return z


def solve(x: LawInputs, st: MpcState) -> np.ndarray | None:
    """The QP's tensions (3 per step, N x 3) for this tick, or None (counted) on failure."""
    geo = x.geometry
    assert geo is not None
    pred = st.prediction(x)
    cfg, mp = x.cfg, x.cfg.mpc
    lim = cfg.limits
    n = pred.n
    a2 = np.array(geo.a_matrix)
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
    z0 = state_ahead(pred, st, z0, pred.w_lat)
    t_prev = st.t_prev if st.t_prev is not None else tb
    # cost 0.5 T'HT + f'T; H = G (x) A'A + regularisation
    np.multiply(pred.g4, ata[None, :, None, :], out=pred.h4)
    h = pred.h
    h += pred.reg
    gz = pred.fz @ z0 - pred.g @ w  # N x 2
    f = (gz @ a2).ravel()
    f -= pred.rt_rel * np.tile(tb, n)
    f[:3] -= pred.r_d * t_prev
    # constraints: bounds (3N), lift rows (N), speed rows (3N, soft)
    amat, bu, bl = pred.amat, pred.bu, pred.bl
    pred.lift3[pred.diag, pred.diag] = predicted_vertical_pull(x, pred, a2)
    np.multiply(pred.vu4, ata[None, :, None, :], out=pred.speed4)
    hv = pred.vx @ z0 - pred.vu @ w  # predicted velocity with zero force, N x 2
    c = (hv @ a2).ravel()  # minus the cable speed offsets
    vmax = lim.max_cable_speed_m_s
    bu[: 3 * n] = lim.t_max_n - lim.headroom_n
    bl[: 3 * n] = lim.t_min_n + mp.tension_margin_n
    # with the slack guard on, the allocation keeps the targets' pull pull_margin_n below the
    # limit (the tension loop's overshoot): the plan must keep the same margin or the
    # allocation cuts its first step
    pull_margin = lim.pull_margin_n if lim.slack_guard else 0.0
    bu[3 * n : 4 * n] = (1.0 - mp.lift_margin) * base.lift_max_n - pull_margin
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
    return net_force(geo.a_matrix, t0)


def net_force(a: Any, tensions_n: Any) -> Vec2:
    """The net horizontal force A T (N, ship frame) of three tensions."""
    return (
        a[0][0] * tensions_n[0] + a[0][1] * tensions_n[1] + a[0][2] * tensions_n[2],
        a[1][0] * tensions_n[0] + a[1][1] * tensions_n[1] + a[1][2] * tensions_n[2],
    )


def allocate(A: Any, ez: Any, F_d: Vec2, limits: AllocationLimits) -> AllocationResult:
    """Realise *F_d* as the net horizontal force: min-norm on the increment F_d - A F_b.

    With the balanced pretension A F_b = 0 and this is ``allocate_min_norm`` itself; with the
    constant one it takes the pretension's own net force out, so the QP's force is what acts.
    """
    fb = pretension_tensions(A, ez, limits)
    if fb.invalid_input:
        return allocate_min_norm(A, ez, F_d, limits)
    fbx, fby = net_force(A, fb.tensions_n)
    return allocate_min_norm(A, ez, (F_d[0] - fbx, F_d[1] - fby), limits)


def engage(state: MpcState) -> None:
    """The controller enters ACTIVE or DEGRADED: clear the state of an earlier engagement."""
    state.engage()


def applied(state: MpcState, a: Any, tensions_n: Any) -> None:
    """The controller's targets of this tick (after the engage ramp, the allocation's scaling
    and the shaping): their net horizontal force A T is the force the latency window holds."""
    state.push_force(*net_force(a, tensions_n))


def latency_ticks(cfg: Controller) -> int:
    """``controller.mpc.latency_s`` in ticks (``Mpc.latency_ticks``: a value that is not a
    whole number of ticks is refused, never rounded; the window is run tick by tick).

    :raises ValueError: naming the key, its value and the tick.
    """
    return cfg.mpc.latency_ticks(cfg.rate_hz)


def floor_margin_n(cfg: Controller) -> float:
    """The allocation's targets stay as far above t_min as the plan does (``tension_margin_n``):
    with the plain t_min the min-norm allocation put a cable at 10 N where the plan had 15 N,
    and the tension loop's ripple took the true tension to 4 N."""
    return cfg.mpc.tension_margin_n


LAW = Law(
    force=force,
    allocate=allocate,
    new_state=MpcState,
    floor_margin_n=floor_margin_n,
    engage=engage,
    applied=applied,
)
