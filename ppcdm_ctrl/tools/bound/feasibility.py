"""Instant-by-instant feasibility of perfect hold: can the cables give what holding still needs?

At every sample, perfect hold (the payload still at the hold point relative to the deck, see
:mod:`ppcdm_ctrl.tools.bound.world`) needs the deck-plane cable force F and leaves the lifting
cable T_L = N - e_z_S . T. The tensions T are feasible when

    t_min <= T_i <= t_max,   ez . T <= lift_max (the allocation's vertical-pull limit),
    T_L >= lift_floor (the slack-sling floor)    <=>   e_z_S . T <= N - lift_floor,

and A T = F. The residual is the distance, in newtons, from F to the forces the cables can
give within those limits: min ||A T - F|| over the feasible T, a 3-variable QP (OSQP). Zero:
perfect hold is possible at that instant; positive: no controller can hold the payload still
then, and the residual is the force that is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ppcdm_ctrl.tools.bound.solver import osqp_module, sparse_module
from ppcdm_ctrl.tools.bound.world import BoundLimits, World

FEASIBLE_TOL_N = 0.01  # a residual below this counts as zero (the QP's accuracy is ~1e-6 N)
ACTIVE_TOL_N = 1e-3  # a bound within this of its limit is binding


@dataclass(frozen=True)
class HoldCheck:
    """One sample's answer: the nearest feasible tensions, the missing force, what binds.

    ``empty``: no tension set meets the limits at all (then ``residual_n`` is inf and the
    tensions NaN). ``binding`` names the limits the answer sits on (``t_max``, ``t_min``,
    ``lift``, ``floor``).
    """

    tensions_n: np.ndarray
    residual_n: float
    empty: bool
    binding: frozenset[str]

    @property
    def feasible(self) -> bool:
        return not self.empty and self.residual_n <= FEASIBLE_TOL_N


class HoldQP:
    """The per-sample QP, set up once (fixed A and deck-normal parts e_z_S of the cables) and
    updated per sample (OSQP warm start)."""

    def __init__(self, a_matrix: np.ndarray, normal: np.ndarray, limits: BoundLimits) -> None:
        osqp, sparse = osqp_module(), sparse_module()
        a = np.asarray(a_matrix, dtype=float)
        nz = np.asarray(normal, dtype=float)
        if a.shape != (2, 3) or nz.shape != (3,) or not np.all(np.isfinite(a) & np.isfinite(nz)):
            raise ValueError(
                f"hold QP: need a finite 2x3 A and 3 deck-normal parts, got {a!r} and {nz!r}"
            )
        self.a = a
        self._normal = nz
        self.limits = limits
        p = a.T @ a
        self._p = sparse.csc_matrix(
            (np.array([p[0, 0], p[0, 1], p[1, 1], p[0, 2], p[1, 2], p[2, 2]]),
             np.array([0, 0, 1, 0, 1, 2]), np.array([0, 1, 3, 6])),
            shape=(3, 3),
        )  # fmt: skip
        self._rows = np.zeros((5, 3))
        self._rows[:3] = np.eye(3)
        self._lo = np.array([limits.t_min_n] * 3 + [-np.inf, -np.inf])
        self._hi = np.array([limits.t_max_n] * 3 + [0.0, 0.0])
        self._solver = osqp.OSQP()
        self._solver.setup(
            self._p,
            np.zeros(3),
            self._constraints(sparse),
            self._lo,
            self._hi,
            verbose=False,
            polishing=False,
            eps_abs=1e-9,
            eps_rel=1e-9,
            max_iter=20000,
        )
        self._solved_status = osqp.SolverStatus.OSQP_SOLVED
        self._inaccurate = osqp.SolverStatus.OSQP_SOLVED_INACCURATE
        self._infeasible = (
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
            osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
        )

    def _constraints(self, sparse):
        """The 5x3 constraint matrix (box rows, lift row, floor row) with every entry stored."""
        return sparse.csc_matrix(
            (self._rows.T.ravel().copy(), np.tile(np.arange(5), 3), np.arange(0, 16, 5)),
            shape=(5, 3),
        )

    def check(self, force_n: np.ndarray, normal_n: float, lift_row: np.ndarray) -> HoldCheck:
        """Feasibility of the deck-plane force *force_n* with deck-normal share *normal_n* and
        the cables' inertial vertical parts *lift_row*."""
        lim = self.limits
        f = np.asarray(force_n, dtype=float)
        self._rows[3] = lift_row
        self._rows[4] = self._normal
        self._hi[3] = lim.lift_max_n
        self._hi[4] = normal_n - lim.lift_floor_n
        self._solver.update(q=-(self.a.T @ f), u=self._hi, Ax=self._rows.T.ravel().copy())
        res = self._solver.solve(raise_error=False)
        status = res.info.status_val
        if status in self._infeasible:
            return HoldCheck(np.full(3, math.nan), math.inf, True, frozenset())
        if status not in (self._solved_status, self._inaccurate):
            raise RuntimeError(f"hold QP: OSQP ended with status {res.info.status!r}")
        t = np.clip(res.x, lim.t_min_n, lim.t_max_n)
        resid = float(np.linalg.norm(self.a @ t - f))
        binding = set()
        if np.any(t >= lim.t_max_n - ACTIVE_TOL_N):
            binding.add("t_max")
        if np.any(t <= lim.t_min_n + ACTIVE_TOL_N):
            binding.add("t_min")
        if float(lift_row @ t) >= lim.lift_max_n - ACTIVE_TOL_N:
            binding.add("lift")
        if float(self._normal @ t) >= self._hi[4] - ACTIVE_TOL_N:
            binding.add("floor")
        return HoldCheck(t, resid, False, frozenset(binding))


@dataclass(frozen=True)
class Feasibility:
    """Perfect-hold feasibility over a run, one entry per sample ``t_s``."""

    t_s: np.ndarray
    residual_n: np.ndarray  # inf where no tension set meets the limits at all
    tensions_n: np.ndarray  # (n, 3) the nearest feasible tensions
    demand_n: np.ndarray  # (n, 2) the deck-plane force perfect hold needs
    binding: dict[str, np.ndarray]  # limit name -> (n,) bool, where the answer sits on it

    @property
    def infeasible(self) -> np.ndarray:
        return ~(self.residual_n <= FEASIBLE_TOL_N)

    def summary(self, t_from_s: float = 0.0) -> dict[str, float]:
        """Share of samples (from *t_from_s*) where perfect hold is infeasible, and by how much:
        the largest and the mean missing force (over the infeasible samples), in N, and the
        share of the infeasible samples on which each limit binds."""
        w = self.t_s >= t_from_s - 1e-12
        bad = self.infeasible[w]
        r = self.residual_n[w]
        out = {
            "samples": float(w.sum()),
            "infeasible_share": float(bad.mean()) if bad.size else math.nan,
            "residual_max_n": float(np.max(r)) if r.size else math.nan,
            "residual_mean_infeasible_n": float(np.mean(r[bad])) if bad.any() else 0.0,
            "demand_max_n": float(np.max(np.linalg.norm(self.demand_n[w], axis=1))),
        }
        for name, mask in self.binding.items():
            out[f"binding_{name}_share"] = float(mask[w][bad].mean()) if bad.any() else 0.0
        return out


def hold_feasibility(world: World, sample_s: float = 0.01, with_push: bool = True) -> Feasibility:
    """Perfect-hold feasibility of *world*'s scenario every *sample_s* seconds.

    *with_push*: the external push is part of what holding still must cancel (a controller
    that knew it in advance); without it, the ship's motion alone.
    """
    if not sample_s > 0.0:
        raise ValueError(f"hold_feasibility: sample_s must be > 0, got {sample_s}")
    t = world.time_grid(sample_s)
    demand = world.hold_demand(t, with_push)
    qp = HoldQP(world.geometry.a_matrix, world.geometry.normal, world.limits)
    n = t.size
    resid = np.empty(n)
    tens = np.empty((n, 3))
    names = ("t_max", "t_min", "lift", "floor")
    binding = {k: np.zeros(n, dtype=bool) for k in names}
    for k in range(n):
        c = qp.check(demand.force_n[k], float(demand.normal_n[k]), demand.lift_rows[k])
        resid[k] = c.residual_n
        tens[k] = c.tensions_n
        for name in c.binding:
            binding[name][k] = True
    return Feasibility(t, resid, tens, demand.force_n, binding)
