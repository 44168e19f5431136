"""Tension allocation for the three anti-swing cables (docs/model.md, control laws).

Pure computation, no I/O, no numpy in the cyclic path: the 2×3 algebra is done on plain Python
floats, which is several times faster than numpy for arrays this small (see
``benchmarks/bench_allocation.py``). Nothing here raises on bad numbers in the cyclic path:
non-finite inputs give a safe tension set and the ``invalid_input`` flag.

Conventions (all in the ship frame S, SI units):

* Cable order: I (arm in the boom plane, tip at +y_S beyond the boom tip), II (+x_S side),
  III (−x_S side). Every 3-tuple is (cable I, cable II, cable III).
* ``e_i`` is the unit vector **from the payload M toward arm tip N_i**; a tension T_i ≥ 0
  pulls the payload along +e_i.
* ``A`` is 2×3: ``A[0][i]`` and ``A[1][i]`` are the x_S and y_S (deck-parallel) components of
  ``e_i``. So ``A @ T`` is the net horizontal force (N) of the cables on the payload.
* ``ez[i]`` is the vertical component of ``e_i`` (positive up); ``ez · T`` is the upward pull
  of the three cables, limited to ``lift_max_n`` (= f_lift·m·g).
* ``F_d`` is the demanded horizontal force (F_x, F_y) on the payload in N, e.g. the ACAT law
  F_d = −m g k θ̇.
* ``n = A[0] × A[1]`` spans the null space of A. When the payload's horizontal projection lies
  strictly inside the triangle of the arm tips, n can be signed so that n > 0: tensions along
  n add no net horizontal force. That is what the balanced pretension uses.

The demand is always realised as an *increment* on the pretension F_b: A (T − F_b) = γ F_d.
With the balanced pretension A F_b = 0, so this is also the net force; with the constant
pretension (chosen, or as the fallback) the net force is A F_b + γ F_d, and
``AllocationResult.force_n`` reports that net force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]

_G_M_S2 = 9.81
# det(A Aᵀ) = |n|² below this fraction of trace(A Aᵀ)² counts as rank-deficient (cond ≳ 1e6).
_RANK_EPS = 1e-12
# Relative slack when accepting a bracketing pair or comparing feasibility bounds.
_TOL = 1e-12

_new_tuple = tuple.__new__


@dataclass(frozen=True, slots=True)
class AllocationLimits:
    """Bounds and pretension settings of the allocator (docs/model.md: control laws, assumptions).

    ``lift_max_n`` is f_lift·m·g, the largest total upward pull of the three cables; the
    default is 0.6 · 20 kg · 9.81 m/s². Validated at construction, never in the cyclic path.
    """

    t_min_n: float = 5.0
    t_max_n: float = 300.0
    lift_max_n: float = 0.6 * 20.0 * _G_M_S2
    t_pre_n: float = 10.0
    pretension: Literal["balanced", "constant"] = "balanced"

    def __post_init__(self) -> None:
        vals = (self.t_min_n, self.t_max_n, self.lift_max_n, self.t_pre_n)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in vals):
            raise ValueError(f"allocation limits must be finite numbers, got {vals}")
        if not 0.0 <= self.t_min_n < self.t_max_n:
            raise ValueError(
                f"need 0 <= t_min_n < t_max_n, got t_min_n={self.t_min_n}, t_max_n={self.t_max_n}"
            )
        if not self.t_min_n <= self.t_pre_n <= self.t_max_n:
            raise ValueError(
                f"need t_min_n <= t_pre_n <= t_max_n, got t_pre_n={self.t_pre_n} "
                f"(range [{self.t_min_n}, {self.t_max_n}])"
            )
        if not self.lift_max_n > 0.0:
            raise ValueError(f"need lift_max_n > 0, got {self.lift_max_n}")
        if self.pretension not in ("balanced", "constant"):
            raise ValueError(
                f"pretension must be 'balanced' or 'constant', got {self.pretension!r}"
            )

    @classmethod
    def from_payload(
        cls, mass_kg: float, f_lift: float = 0.6, g_m_s2: float = _G_M_S2, **kwargs: Any
    ) -> AllocationLimits:
        """Limits with lift_max_n = f_lift · mass_kg · g (docs/model.md, control laws)."""
        return cls(lift_max_n=f_lift * mass_kg * g_m_s2, **kwargs)


class Pretension(NamedTuple):
    """Pretension set F_b and how it was obtained.

    ``fallback``: balanced pretension was configured but impossible for this geometry (n not
    strictly positive, rank-deficient A, or no balanced set within the hard bounds), so the
    constant set is used and adds a net horizontal force A·F_b. ``scaled``: F_b was reduced to
    ½t_max_n / ½lift_max_n, or raised to t_min_n. ``invalid_input``: A or ez non-finite; the
    set is t_min_n on each cable.
    """

    tensions_n: Vec3
    fallback: bool
    scaled: bool
    invalid_input: bool = False


class AllocationResult(NamedTuple):
    """Commanded tensions and what the allocator had to give up.

    ``tensions_n`` are always finite and within [t_min_n, t_max_n]. ``gamma`` ∈ [0, 1] is the
    fraction of the demand realised: A (T − F_b) = γ F_d. ``force_n`` is the net horizontal
    force A·T of the commanded tensions (NaN only when A itself is non-finite).
    ``saturated``: γ < 1. ``infeasible``: a non-zero demand got γ = 0 (or the pretension itself
    broke a bound and the nearest bounded set was returned). ``pretension_fallback``: see
    :class:`Pretension`. ``invalid_input``: non-finite or malformed A, ez or F_d.
    """

    tensions_n: Vec3
    gamma: float
    force_n: Vec2
    pretension_n: Vec3
    saturated: bool
    infeasible: bool
    pretension_fallback: bool
    invalid_input: bool


# ---------------------------------------------------------------------------------------------
# input handling


def _rows(A: Any, ez: Any) -> tuple[float, ...] | None:
    """Flatten A (2×3, nested sequence or ndarray) and ez (3) to 9 floats; None if invalid."""
    try:
        if hasattr(A, "tolist"):
            A = A.tolist()
        if hasattr(ez, "tolist"):
            ez = ez.tolist()
        (ax1, ax2, ax3), (ay1, ay2, ay3) = A
        ez1, ez2, ez3 = ez
        # 0·x is NaN for x = ±inf or NaN; the sum is finite iff every term is.
        if not math.isfinite(ax1 + ax2 + ax3 + ay1 + ay2 + ay3 + ez1 + ez2 + ez3):
            return None
        return (
            float(ax1),
            float(ax2),
            float(ax3),
            float(ay1),
            float(ay2),
            float(ay3),
            float(ez1),
            float(ez2),
            float(ez3),
        )
    except (TypeError, ValueError):
        return None


def _force(F_d: Any) -> Vec2 | None:
    """F_d as two floats; None if malformed or non-finite."""
    try:
        if hasattr(F_d, "tolist"):
            F_d = F_d.tolist()
        fx, fy = F_d
        if not math.isfinite(fx + fy):
            return None
        return float(fx), float(fy)
    except (TypeError, ValueError):
        return None


# ---------------------------------------------------------------------------------------------
# pretension


def _null(r: tuple[float, ...]) -> Vec3:
    """n = A[0] × A[1] (raw sign); n_i is also the 2-D cross product of the other two columns."""
    ax1, ax2, ax3, ay1, ay2, ay3 = r[0], r[1], r[2], r[3], r[4], r[5]
    return (ax2 * ay3 - ax3 * ay2, ax3 * ay1 - ax1 * ay3, ax1 * ay2 - ax2 * ay1)


def _capped(f1: float, f2: float, f3: float, ez: Vec3, lim: AllocationLimits) -> float:
    """Factor ≤ 1 keeping max(F) ≤ ½t_max_n and ez·F ≤ ½lift_max_n."""
    k = 1.0
    fmax = max(f1, f2, f3)
    if fmax > 0.5 * lim.t_max_n:
        k = 0.5 * lim.t_max_n / fmax
    v = ez[0] * f1 + ez[1] * f2 + ez[2] * f3
    if v > 0.0 and k * v > 0.5 * lim.lift_max_n:
        k = 0.5 * lim.lift_max_n / v
    return k


def _constant(ez: Vec3, lim: AllocationLimits) -> tuple[Vec3, bool]:
    """T_pre on each cable, capped like the balanced set but never below t_min_n."""
    t = lim.t_pre_n
    k = _capped(t, t, t, ez, lim)
    if k < 1.0:
        t = max(k * t, lim.t_min_n)
        return (t, t, t), True
    return (t, t, t), False


def _balanced(level: float, n1: float, n2: float, n3: float, nmin: float) -> Vec3:
    """level·n/nmin with the smallest cable at exactly *level*: level/nmin·nmin can round an
    ulp below it, and a pretension an ulp below t_min_n (the slack guard's floor may equal
    t_pre_n) reads as breaking the bound, so the allocators would give up the demand."""
    q = level / nmin
    return (
        level if n1 == nmin else q * n1,
        level if n2 == nmin else q * n2,
        level if n3 == nmin else q * n3,
    )


def _pretension(r: tuple[float, ...], n: Vec3, lim: AllocationLimits) -> tuple[Vec3, bool, bool]:
    """(F_b, fallback, scaled) for the flattened geometry r and its raw null vector n."""
    ez = (r[6], r[7], r[8])
    if lim.pretension == "constant":
        fb, scaled = _constant(ez, lim)
        return fb, False, scaled
    n1, n2, n3 = n
    if n1 + n2 + n3 < 0.0:
        n1, n2, n3 = -n1, -n2, -n3
    nmin = min(n1, n2, n3)
    trace = r[0] ** 2 + r[1] ** 2 + r[2] ** 2 + r[3] ** 2 + r[4] ** 2 + r[5] ** 2
    if nmin <= 0.0 or n1 * n1 + n2 * n2 + n3 * n3 <= _RANK_EPS * trace * trace:
        fb, scaled = _constant(ez, lim)
        return fb, True, scaled
    f1, f2, f3 = _balanced(lim.t_pre_n, n1, n2, n3, nmin)
    k = _capped(f1, f2, f3, ez, lim)
    if k >= 1.0:
        return (f1, f2, f3), False, False
    if k * lim.t_pre_n >= lim.t_min_n:
        return _balanced(k * lim.t_pre_n, n1, n2, n3, nmin), False, True
    # The ½-caps would push the smallest cable below t_min_n: keep min = t_min_n if the hard
    # bounds still hold, else balanced pretension is impossible here.
    f1, f2, f3 = _balanced(lim.t_min_n, n1, n2, n3, nmin)
    v = ez[0] * f1 + ez[1] * f2 + ez[2] * f3
    if max(f1, f2, f3) <= lim.t_max_n and v <= lim.lift_max_n:
        return (f1, f2, f3), False, True
    fb, scaled = _constant(ez, lim)
    return fb, True, scaled


def pretension_tensions(A: Any, ez: Any, limits: AllocationLimits) -> Pretension:
    """Pretension (drive tension) set F_b for the geometry (A, ez), docs/model.md, control laws.

    Balanced: F_b = T_pre·n/min(n), so every cable carries ≥ T_pre and A·F_b = 0; scaled down
    if it alone would exceed ½t_max_n or ½lift_max_n (never below t_min_n). If n is not
    strictly positive (payload outside the arm-tip triangle) the constant set is returned with
    ``fallback=True``. Non-finite input gives t_min_n on each cable and ``invalid_input``.
    """
    r = _rows(A, ez)
    if r is None:
        t = limits.t_min_n
        return Pretension((t, t, t), limits.pretension == "balanced", False, True)
    fb, fallback, scaled = _pretension(r, _null(r), limits)
    return Pretension(fb, fallback, scaled, False)


# ---------------------------------------------------------------------------------------------
# shared helpers


def _nearest_safe(fb: Vec3, ez: Vec3, lim: AllocationLimits) -> Vec3:
    """Point nearest fb in the box [t_min, t_max]³ ∩ {ez·T ≤ lift_max} (rare path).

    T(μ) = clip(fb − μ ez) for the multiplier μ ≥ 0 of the lift constraint; ez·T(μ) is
    piecewise linear and non-increasing, so μ is found exactly between its breakpoints.
    """
    lo, hi, lmax = lim.t_min_n, lim.t_max_n, lim.lift_max_n

    def at(mu: float) -> Vec3:
        return (
            min(max(fb[0] - mu * ez[0], lo), hi),
            min(max(fb[1] - mu * ez[1], lo), hi),
            min(max(fb[2] - mu * ez[2], lo), hi),
        )

    def lift(t: Vec3) -> float:
        return ez[0] * t[0] + ez[1] * t[1] + ez[2] * t[2]

    t0 = at(0.0)
    g0 = lift(t0)
    if g0 <= lmax:
        return t0
    breaks = sorted(
        mu
        for f, e in zip(fb, ez, strict=True)
        if e != 0.0
        for mu in ((f - lo) / e, (f - hi) / e)
        if mu > 0.0
    )
    mu_prev, g_prev = 0.0, g0
    for mu in breaks:
        g = lift(at(mu))
        if g <= lmax:
            mu_star = mu_prev + (mu - mu_prev) * (g_prev - lmax) / (g_prev - g)
            return at(mu_star)
        mu_prev, g_prev = mu, g
    return at(mu_prev)  # lift bound unreachable within the box: the least-lift vertex


def _result(
    t: Vec3,
    gamma: float,
    r: tuple[float, ...],
    fb: Vec3,
    infeasible: bool,
    fallback: bool,
) -> AllocationResult:
    """Build the result with the net horizontal force A·T."""
    t1, t2, t3 = t
    fx = r[0] * t1 + r[1] * t2 + r[2] * t3
    fy = r[3] * t1 + r[4] * t2 + r[5] * t3
    return _new_tuple(
        AllocationResult,
        (t, gamma, (fx, fy), fb, gamma < 1.0, infeasible, fallback, False),
    )


def _invalid(A: Any, ez: Any, lim: AllocationLimits) -> AllocationResult:
    """Safe set for non-finite input: the pretension if the geometry is usable, else t_min."""
    r = _rows(A, ez)
    if r is None:
        t_min = lim.t_min_n
        tt = (t_min, t_min, t_min)
        nan = math.nan
        return _new_tuple(
            AllocationResult,
            (tt, 0.0, (nan, nan), tt, True, False, lim.pretension == "balanced", True),
        )
    fb, fallback, _ = _pretension(r, _null(r), lim)
    ez3 = (r[6], r[7], r[8])
    t = _nearest_safe(fb, ez3, lim)
    res = _result(t, 0.0, r, fb, False, fallback)
    return res._replace(invalid_input=True)


def _clip3(t1: float, t2: float, t3: float, lo: float, hi: float) -> Vec3:
    return (
        lo if t1 < lo else hi if t1 > hi else t1,
        lo if t2 < lo else hi if t2 > hi else t2,
        lo if t3 < lo else hi if t3 > hi else t3,
    )


# ---------------------------------------------------------------------------------------------
# ACAT direction rule


def allocate_bracketing(A: Any, ez: Any, F_d: Any, limits: AllocationLimits) -> AllocationResult:
    """ACAT allocation: the demand goes to the (at most two) cables bracketing F_d.

    s ≥ 0 solves A s = F_d with one cable unused (unique when n > 0: the three pairwise cones
    of the columns tile the plane). Then T = clip(F_b + γ s, t_min, t_max) with γ ∈ [0, 1] the
    largest value with T_i ≤ t_max and ez·T ≤ lift_max; scaling by γ keeps the direction.
    If no pair brackets F_d (possible only outside the arm-tip triangle) the result is the
    pretension with γ = 0 and ``infeasible``.
    """
    r = _rows(A, ez)
    f = _force(F_d)
    if r is None or f is None:
        return _invalid(A, ez, limits)
    n = _null(r)
    fb, fallback, _ = _pretension(r, n, limits)
    fx, fy = f
    ax1, ax2, ax3, ay1, ay2, ay3, ez1, ez2, ez3 = r
    lo, hi, lmax = limits.t_min_n, limits.t_max_n, limits.lift_max_n
    b1, b2, b3 = fb

    s1 = s2 = s3 = 0.0
    found = fx == 0.0 and fy == 0.0
    if not found:
        # p_i = c_i × F_d. Pair (j, k) has determinant c_j × c_k = n_i (raw), so by Cramer
        # pair (2,3): s2 = −p3/n1, s3 = p2/n1; (3,1): s3 = −p1/n2, s1 = p3/n2;
        # (1,2): s1 = −p2/n3, s2 = p1/n3.
        p1 = ax1 * fy - ay1 * fx
        p2 = ax2 * fy - ay2 * fx
        p3 = ax3 * fy - ay3 * fx
        d1, d2, d3 = n
        eps = _RANK_EPS * (ax1 * ax1 + ax2 * ax2 + ax3 * ax3 + ay1 * ay1 + ay2 * ay2 + ay3 * ay3)
        best = math.inf
        if abs(d1) > eps:
            u, v = -p3 / d1, p2 / d1
            tol = _TOL * (abs(u) + abs(v))
            if u >= -tol and v >= -tol and u + v < best:
                best, s1, s2, s3 = u + v, 0.0, max(u, 0.0), max(v, 0.0)
        if abs(d2) > eps:
            u, v = -p1 / d2, p3 / d2
            tol = _TOL * (abs(u) + abs(v))
            if u >= -tol and v >= -tol and u + v < best:
                best, s1, s2, s3 = u + v, max(v, 0.0), 0.0, max(u, 0.0)
        if abs(d3) > eps:
            u, v = -p2 / d3, p1 / d3
            tol = _TOL * (abs(u) + abs(v))
            if u >= -tol and v >= -tol and u + v < best:
                best, s1, s2, s3 = u + v, max(u, 0.0), max(v, 0.0), 0.0
        found = best < math.inf

    vb = ez1 * b1 + ez2 * b2 + ez3 * b3
    if not (lo <= min(b1, b2, b3) and max(b1, b2, b3) <= hi and vb <= lmax):
        # The pretension alone breaks a bound (only with extreme limits): nearest safe set.
        t = _nearest_safe(fb, (ez1, ez2, ez3), limits)
        return _result(t, 0.0, r, fb, True, fallback)
    if not found:
        return _result(fb, 0.0, r, fb, True, fallback)

    g = 1.0
    if s1 > 0.0 and b1 + s1 > hi:
        g = (hi - b1) / s1
    if s2 > 0.0 and b2 + g * s2 > hi:
        g = (hi - b2) / s2
    if s3 > 0.0 and b3 + g * s3 > hi:
        g = (hi - b3) / s3
    vs = ez1 * s1 + ez2 * s2 + ez3 * s3
    if vs > 0.0 and vb + g * vs > lmax:
        g = (lmax - vb) / vs
    if g < 0.0:
        g = 0.0
    t = _clip3(b1 + g * s1, b2 + g * s2, b3 + g * s3, lo, hi)
    return _result(t, g, r, fb, g == 0.0 and (s1 + s2 + s3) > 0.0, fallback)


# ---------------------------------------------------------------------------------------------
# minimum-norm allocation


def allocate_min_norm(A: Any, ez: Any, F_d: Any, limits: AllocationLimits) -> AllocationResult:
    """Min ‖T − F_b‖ with A (T − F_b) = γ F_d, bounds and lift limit, largest γ ∈ [0, 1].

    T = F_b + γ A⁺F_d + λ n̂: the two parts are orthogonal, so for a given γ the best λ is the
    one closest to 0 in the interval the bounds allow. The largest γ for which that interval is
    non-empty is found exactly by eliminating λ (Fourier–Motzkin on the 7 linear bounds in
    (γ, λ)), no bisection. If no γ > 0 is feasible, γ = 0 and ``infeasible``.
    """
    r = _rows(A, ez)
    f = _force(F_d)
    if r is None or f is None:
        return _invalid(A, ez, limits)
    n = _null(r)
    fb, fallback, _ = _pretension(r, n, limits)
    fx, fy = f
    ax1, ax2, ax3, ay1, ay2, ay3, ez1, ez2, ez3 = r
    lo, hi, lmax = limits.t_min_n, limits.t_max_n, limits.lift_max_n
    b1, b2, b3 = fb
    demand = fx != 0.0 or fy != 0.0

    # A Aᵀ = [[a, b], [b, c]], det = |n|² (Lagrange identity).
    a = ax1 * ax1 + ax2 * ax2 + ax3 * ax3
    b = ax1 * ay1 + ax2 * ay2 + ax3 * ay3
    c = ay1 * ay1 + ay2 * ay2 + ay3 * ay3
    n1, n2, n3 = n
    det = n1 * n1 + n2 * n2 + n3 * n3
    if det <= _RANK_EPS * (a + c) * (a + c):
        # Rank-deficient geometry: no null direction, no pseudo-inverse. Keep the pretension.
        t = _nearest_safe(fb, (ez1, ez2, ez3), limits)
        return _result(t, 0.0 if demand else 1.0, r, fb, demand, fallback)
    w0 = (c * fx - b * fy) / det
    w1 = (a * fy - b * fx) / det
    d1 = ax1 * w0 + ay1 * w1
    d2 = ax2 * w0 + ay2 * w1
    d3 = ax3 * w0 + ay3 * w1
    nn = math.sqrt(det)
    h1, h2, h3 = n1 / nn, n2 / nn, n3 / nn

    # Bounds  a_k γ + b_k λ ≤ c_k.
    cons = (
        (d1, h1, hi - b1),
        (d2, h2, hi - b2),
        (d3, h3, hi - b3),
        (-d1, -h1, b1 - lo),
        (-d2, -h2, b2 - lo),
        (-d3, -h3, b3 - lo),
        (ez1 * d1 + ez2 * d2 + ez3 * d3, ez1 * h1 + ez2 * h2 + ez3 * h3,
         lmax - (ez1 * b1 + ez2 * b2 + ez3 * b3)),
    )  # fmt: skip
    g_lo, g_hi = 0.0, 1.0
    ok = True
    ups = []
    lows = []
    for con in cons:
        bk = con[1]
        if bk > 0.0:
            ups.append(con)
        elif bk < 0.0:
            lows.append(con)
        else:
            ak, ck = con[0], con[2]
            if ak > 0.0:
                g_hi = min(g_hi, ck / ak)
            elif ak < 0.0:
                g_lo = max(g_lo, ck / ak)
            elif ck < 0.0:
                ok = False
    for ak, bk, ck in ups:
        for al, bl, cl in lows:
            # λ ≤ (c_k − a_k γ)/b_k and λ ≥ (c_l − a_l γ)/b_l  ⇔  α γ ≤ β
            alpha = bk * al - bl * ak
            beta = bk * cl - bl * ck
            if alpha > 0.0:
                g_hi = min(g_hi, beta / alpha)
            elif alpha < 0.0:
                g_lo = max(g_lo, beta / alpha)
            elif beta < 0.0:
                ok = False

    if not ok or g_lo > g_hi + _TOL or g_hi < 0.0:
        t = _nearest_safe(fb, (ez1, ez2, ez3), limits)
        return _result(t, 0.0, r, fb, True, fallback)
    g = g_hi if demand else 1.0
    if g < g_lo:
        g = g_lo  # equal within _TOL
    l_lo, l_hi = -math.inf, math.inf
    for ak, bk, ck in ups:
        v = (ck - ak * g) / bk
        if v < l_hi:
            l_hi = v
    for ak, bk, ck in lows:
        v = (ck - ak * g) / bk
        if v > l_lo:
            l_lo = v
    if l_lo > l_hi:
        lam = 0.5 * (l_lo + l_hi)  # a single point, split by rounding
    else:
        lam = l_lo if l_lo > 0.0 else l_hi if l_hi < 0.0 else 0.0
    t = _clip3(b1 + g * d1 + lam * h1, b2 + g * d2 + lam * h2, b3 + g * d3 + lam * h3, lo, hi)
    return _result(t, g, r, fb, demand and g <= 0.0, fallback)


# ---------------------------------------------------------------------------------------------
# two cables (one drive lost)


def allocate_two_cable(
    A: Any, ez: Any, F_d: Any, limits: AllocationLimits, lost: int
) -> AllocationResult:
    """Allocation with cable *lost* (0..2) braked at its length: the other two realise F_d.

    The braked cable is not commanded; it is counted at its pretension share F_b,lost (what it
    carried before the loss, near enough: its brake holds the length that carried it). The two
    healthy columns of A span the plane whenever the three do, so A_jk s = F_d has one solution
    s; then T = F_b + γ s on the healthy cables with γ ∈ [0, 1] the largest value that keeps
    them within [t_min, t_max] and the three cables' vertical pull within lift_max (scaling
    keeps the direction). A healthy cable can only pull, so demands that need one of them
    below t_min are cut by γ: that is the price of a lost cable. The braked cable's entry
    in ``tensions_n`` is its F_b share (a report, not a command).
    """
    r = _rows(A, ez)
    f = _force(F_d)
    if r is None or f is None or lost not in (0, 1, 2):
        return _invalid(A, ez, limits)
    fb, fallback, _ = _pretension(r, _null(r), limits)
    fx, fy = f
    lo, hi, lmax = limits.t_min_n, limits.t_max_n, limits.lift_max_n
    j, k = (1, 2) if lost == 0 else (0, 2) if lost == 1 else (0, 1)
    axj, axk, ayj, ayk = r[j], r[k], r[3 + j], r[3 + k]
    ezj, ezk = r[6 + j], r[6 + k]
    demand = fx != 0.0 or fy != 0.0
    det = axj * ayk - axk * ayj
    scale = axj * axj + axk * axk + ayj * ayj + ayk * ayk
    vb = r[6] * fb[0] + r[7] * fb[1] + r[8] * fb[2]
    if abs(det) <= math.sqrt(_RANK_EPS) * scale or not (
        lo <= min(fb) and max(fb) <= hi and vb <= lmax
    ):
        # the two healthy cables are parallel in the deck plane, or the pretension alone
        # breaks a bound: no demand, the nearest safe set
        t = _nearest_safe(fb, (r[6], r[7], r[8]), limits)
        return _result(t, 0.0 if demand else 1.0, r, fb, demand, fallback)
    sj = (fx * ayk - fy * axk) / det
    sk = (axj * fy - ayj * fx) / det
    bj, bk = fb[j], fb[k]
    g = 1.0
    for b, s in ((bj, sj), (bk, sk)):
        if s > 0.0 and b + g * s > hi:
            g = (hi - b) / s
        elif s < 0.0 and b + g * s < lo:
            g = (lo - b) / s
    vs = ezj * sj + ezk * sk
    if vs > 0.0 and vb + g * vs > lmax:
        g = (lmax - vb) / vs
    if g < 0.0:
        g = 0.0
    tj = min(max(bj + g * sj, lo), hi)
    tk = min(max(bk + g * sk, lo), hi)
    t1 = fb[0] if lost == 0 else tj
    t2 = fb[1] if lost == 1 else (tj if lost == 0 else tk)
    t3 = fb[2] if lost == 2 else tk
    return _result((t1, t2, t3), g, r, fb, demand and g == 0.0, fallback)
