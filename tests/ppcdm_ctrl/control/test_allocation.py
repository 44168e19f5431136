"""Tests of the tension allocation (docs/model.md: crane geometry, control laws)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from ppcdm_ctrl.control.allocation import (
    AllocationLimits,
    AllocationResult,
    allocate_bracketing,
    allocate_min_norm,
    pretension_tensions,
)

# --- the paper's geometry at α = 0, β = 60°, built here independently of the package --------
M_KG = 20.0
G = 9.81
K_S = 2.0
H_M = 1.0
_F = np.array([0.0, 0.0, 0.42])
_E = _F + 1.2 * np.array([0.0, math.cos(math.pi / 3), math.sin(math.pi / 3)])
_N1 = _E + 0.4 * np.array([0.0, 1.0, 0.0])  # δ1 − β = 0: arm I horizontal
_N2 = _F + np.array([0.16 + 0.5 * math.cos(math.pi / 3), 0.5 * math.sin(math.pi / 3), 0.0])
_N3 = _F + np.array([-(0.16 + 0.5 * math.cos(math.pi / 3)), 0.5 * math.sin(math.pi / 3), 0.0])
TIPS = (_N1, _N2, _N3)

LIMITS = AllocationLimits()
ALLOCATORS = (allocate_bracketing, allocate_min_norm)
TOL_N = 1e-9


def payload(theta_x: float, theta_y: float) -> np.ndarray:
    """M = E + H u, u = [sin θx, cos θx sin θy, −cos θx cos θy] (docs/model.md, sensors)."""
    u = np.array(
        [
            math.sin(theta_x),
            math.cos(theta_x) * math.sin(theta_y),
            -math.cos(theta_x) * math.cos(theta_y),
        ]
    )
    return _E + H_M * u


def geometry(theta_x: float, theta_y: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, ez): horizontal (2×3) and vertical (3) parts of the unit vectors M → N_i."""
    m = payload(theta_x, theta_y)
    e = np.array([(n - m) / np.linalg.norm(n - m) for n in TIPS]).T  # columns e_i
    return e[:2].copy(), e[2].copy()


def inside_triangle(theta_x: float, theta_y: float) -> bool:
    """Is the payload's horizontal projection strictly inside the arm-tip triangle?"""
    p = payload(theta_x, theta_y)[:2]
    tips = [t[:2] for t in TIPS]
    s = []  # same sign of the 2-D cross product on all edges ⇔ inside
    for i in range(3):
        edge, rel = tips[(i + 1) % 3] - tips[i], p - tips[i]
        s.append(edge[0] * rel[1] - edge[1] * rel[0])
    return bool(all(v > 0 for v in s) or all(v < 0 for v in s))


def acat_demand(rate_x: float, rate_y: float) -> tuple[float, float]:
    """F_d = −m g k θ̇ (docs/model.md, control laws)."""
    return (-M_KG * G * K_S * rate_x, -M_KG * G * K_S * rate_y)


def check_bounds(res: AllocationResult, ez: np.ndarray, lim: AllocationLimits = LIMITS) -> None:
    t = np.asarray(res.tensions_n)
    assert t.shape == (3,)
    assert np.all(np.isfinite(t))
    assert np.all(t >= lim.t_min_n) and np.all(t <= lim.t_max_n)
    assert float(ez @ t) <= lim.lift_max_n + TOL_N
    assert 0.0 <= res.gamma <= 1.0
    assert res.saturated == (res.gamma < 1.0)


REST = (0.0, 0.0)
SWUNG = [
    (math.radians(8.0), 0.0),
    (math.radians(-8.0), 0.0),
    (0.0, math.radians(-6.0)),
    (0.0, math.radians(10.0)),
    (math.radians(5.0), math.radians(5.0)),
    (math.radians(-5.0), math.radians(-4.0)),
]


# --- geometry sanity ------------------------------------------------------------------------


def test_rest_geometry_matches_model() -> None:
    m = payload(*REST)
    np.testing.assert_allclose(m, [0.0, 0.6, 0.459], atol=1e-3)
    lengths = [np.linalg.norm(n - m) for n in TIPS]
    np.testing.assert_allclose(lengths, [1.077, 0.444, 0.444], atol=1e-3)
    assert inside_triangle(*REST)
    for angles in SWUNG:
        assert inside_triangle(*angles)


# --- pretension ------------------------------------------------------------------------------


@pytest.mark.parametrize("angles", [REST, *SWUNG])
def test_balanced_pretension_has_no_net_force_and_min_t_pre(angles: tuple[float, float]) -> None:
    A, ez = geometry(*angles)
    p = pretension_tensions(A, ez, LIMITS)
    fb = np.asarray(p.tensions_n)
    assert not p.fallback and not p.scaled and not p.invalid_input
    np.testing.assert_allclose(A @ fb, 0.0, atol=1e-9)
    assert min(fb) == pytest.approx(LIMITS.t_pre_n, abs=1e-12)
    n = np.cross(A[0], A[1])
    np.testing.assert_allclose(np.cross(fb, n), 0.0, atol=1e-9)  # along the null vector


def test_balanced_pretension_at_rest_loads_cable_one_most() -> None:
    # At rest II and III are symmetric; cable I must balance their y-pull.
    A, ez = geometry(*REST)
    t1, t2, t3 = pretension_tensions(A, ez, LIMITS).tensions_n
    assert t2 == pytest.approx(t3, abs=1e-12) == pytest.approx(10.0)
    assert t1 == pytest.approx(2 * 10.0 * abs(A[1, 1]) / A[1, 0], rel=1e-12)


@pytest.mark.parametrize("angles", [REST, *SWUNG])
def test_balanced_pretension_scaled_to_half_limits(angles: tuple[float, float]) -> None:
    lim = AllocationLimits(t_pre_n=100.0)
    A, ez = geometry(*angles)
    p = pretension_tensions(A, ez, lim)
    fb = np.asarray(p.tensions_n)
    assert p.scaled and not p.fallback
    assert max(fb) <= 0.5 * lim.t_max_n + 1e-9
    assert float(ez @ fb) <= 0.5 * lim.lift_max_n + 1e-9
    assert min(fb) >= lim.t_min_n
    np.testing.assert_allclose(A @ fb, 0.0, atol=1e-9)
    # one of the two caps is active
    assert max(fb) == pytest.approx(0.5 * lim.t_max_n) or float(ez @ fb) == pytest.approx(
        0.5 * lim.lift_max_n
    )


def test_balanced_pretension_never_below_t_min() -> None:
    # At θx = θy = 8° cable I is steep and II/III nearly opposed: T_pre·n/min(n) would use more
    # than ½lift_max, and scaling to ½lift_max would put cable III below T_min. The hard bound
    # wins: min = T_min, still balanced, still within the full lift limit.
    A, ez = geometry(math.radians(8.0), math.radians(8.0))
    p = pretension_tensions(A, ez, LIMITS)
    fb = np.asarray(p.tensions_n)
    assert p.scaled and not p.fallback
    assert min(fb) == pytest.approx(LIMITS.t_min_n, abs=1e-12)
    assert 0.5 * LIMITS.lift_max_n < float(ez @ fb) <= LIMITS.lift_max_n
    np.testing.assert_allclose(A @ fb, 0.0, atol=1e-9)


@pytest.mark.parametrize("angles", [(0.0, math.radians(-15.0)), (math.radians(25.0), 0.0)])
def test_outside_triangle_falls_back_to_constant_and_says_so(angles: tuple[float, float]) -> None:
    assert not inside_triangle(*angles)
    A, ez = geometry(*angles)
    n = np.cross(A[0], A[1])
    assert not (np.all(n > 0) or np.all(n < 0))
    p = pretension_tensions(A, ez, LIMITS)
    assert p.fallback
    assert p.tensions_n == (10.0, 10.0, 10.0)
    for alloc in ALLOCATORS:
        res = alloc(A, ez, (5.0, -5.0), LIMITS)
        assert res.pretension_fallback
        assert res.pretension_n == (10.0, 10.0, 10.0)
        check_bounds(res, ez)


def test_constant_mode_is_not_a_fallback() -> None:
    lim = AllocationLimits(pretension="constant")
    A, ez = geometry(*REST)
    p = pretension_tensions(A, ez, lim)
    assert p.tensions_n == (10.0, 10.0, 10.0) and not p.fallback
    res = allocate_bracketing(A, ez, (0.0, 0.0), lim)
    assert not res.pretension_fallback
    # the constant set pulls the payload toward +y... its net force is reported, not hidden
    np.testing.assert_allclose(res.force_n, A @ np.full(3, 10.0), atol=1e-12)


# --- ACAT direction rule -------------------------------------------------------------------

RATE = 0.05  # rad/s: 19.6 N, small enough to need no saturation


@pytest.mark.parametrize(
    ("rates", "cables"),
    [
        ((0.0, -RATE), {0}),  # θ̇y < 0 → +y → cable I
        ((0.0, +RATE), {1, 2}),  # θ̇y > 0 → −y → II and III
        ((+RATE, 0.0), {0, 2}),  # θ̇x > 0 → −x → III (and I)
        ((-RATE, 0.0), {0, 1}),  # θ̇x < 0 → +x → II (and I)
    ],
)
def test_bracketing_cable_choice_at_rest(rates: tuple[float, float], cables: set[int]) -> None:
    A, ez = geometry(*REST)
    f_d = acat_demand(*rates)
    res = allocate_bracketing(A, ez, f_d, LIMITS)
    check_bounds(res, ez)
    assert res.gamma == 1.0 and not res.saturated and not res.infeasible
    s = np.asarray(res.tensions_n) - np.asarray(res.pretension_n)
    assert {i for i in range(3) if s[i] > 1e-9} == cables
    np.testing.assert_allclose(A @ s, f_d, atol=1e-9)
    np.testing.assert_allclose(res.force_n, f_d, atol=1e-9)


def _min_sum_nonneg(A: np.ndarray, f_d: np.ndarray) -> np.ndarray:
    """Reference: min Σs s.t. A s = F_d, s ≥ 0 (the vertex with one cable unused)."""
    lp = linprog(np.ones(3), A_eq=A, b_eq=f_d, bounds=[(0, None)] * 3, method="highs")
    assert lp.success
    return lp.x


@pytest.mark.parametrize("angles", [REST, *SWUNG])
def test_bracketing_matches_two_cable_solution_at_swung_positions(
    angles: tuple[float, float],
) -> None:
    A, ez = geometry(*angles)
    rng = np.random.default_rng(7)
    for phi in rng.uniform(0.0, 2 * math.pi, 40):
        f_d = 15.0 * np.array([math.cos(phi), math.sin(phi)])
        res = allocate_bracketing(A, ez, tuple(f_d), LIMITS)
        check_bounds(res, ez)
        assert res.gamma > 0.0 and not res.infeasible
        s = np.asarray(res.tensions_n) - np.asarray(res.pretension_n)
        np.testing.assert_allclose(A @ s, res.gamma * f_d, atol=1e-9)
        assert np.all(s >= -1e-12)
        assert np.sum(s > 1e-9 * np.max(s)) <= 2
        # the used pair brackets F_d: F_d is a non-negative combination of their directions
        np.testing.assert_allclose(s / res.gamma, _min_sum_nonneg(A, f_d), atol=1e-7)


@pytest.mark.parametrize(
    "angles", [(0.0, math.radians(-15.0)), (math.radians(25.0), 0.0), (0.0, math.radians(28.0))]
)
def test_bracketing_outside_triangle_uses_least_tension_pair(angles: tuple[float, float]) -> None:
    # Outside the triangle the columns lie in a half-plane: some directions cannot be pulled
    # at all, and others are bracketed by two pairs; the rule must take the cheaper one.
    A, ez = geometry(*angles)
    n_feasible = n_infeasible = 0
    for phi in np.linspace(0.0, 2 * math.pi, 72, endpoint=False):
        f_d = 15.0 * np.array([math.cos(phi), math.sin(phi)])
        res = allocate_bracketing(A, ez, tuple(f_d), LIMITS)
        check_bounds(res, ez)
        assert res.pretension_fallback
        lp = linprog(np.ones(3), A_eq=A, b_eq=f_d, bounds=[(0, None)] * 3, method="highs")
        if lp.status == 2:  # no s >= 0 reaches this direction
            n_infeasible += 1
            assert res.infeasible and res.gamma == 0.0
            assert res.tensions_n == res.pretension_n
        else:
            n_feasible += 1
            assert not res.infeasible and res.gamma > 0.0
            s = np.asarray(res.tensions_n) - np.asarray(res.pretension_n)
            np.testing.assert_allclose(s / res.gamma, lp.x, atol=1e-7)
    assert n_feasible > 10 and n_infeasible > 10


def test_plus_y_demand_is_limited_by_lift() -> None:
    # Cable I rises steeply (ez ≈ 0.93): pulling toward +y uses up the lift allowance first.
    A, ez = geometry(*REST)
    res = allocate_bracketing(A, ez, acat_demand(0.0, -0.5), LIMITS)
    assert res.saturated and 0.0 < res.gamma < 1.0
    assert float(ez @ np.asarray(res.tensions_n)) == pytest.approx(LIMITS.lift_max_n, abs=1e-9)
    assert max(res.tensions_n) < LIMITS.t_max_n


# --- saturation keeps direction ------------------------------------------------------------


@pytest.mark.parametrize("alloc", ALLOCATORS)
@pytest.mark.parametrize("angles", [REST, *SWUNG])
def test_large_demands_saturate_and_keep_direction(alloc, angles: tuple[float, float]) -> None:
    A, ez = geometry(*angles)
    for phi in np.linspace(0.0, 2 * math.pi, 24, endpoint=False):
        f_d = 5000.0 * np.array([math.cos(phi), math.sin(phi)])
        res = alloc(A, ez, tuple(f_d), LIMITS)
        check_bounds(res, ez)
        assert res.saturated and 0.0 < res.gamma < 1.0 and not res.infeasible
        f = np.asarray(res.force_n)  # balanced pretension: net force = γ F_d
        assert abs(f[0] * f_d[1] - f[1] * f_d[0]) <= 1e-9 * np.linalg.norm(f) * 5000.0
        assert float(f @ f_d) > 0.0
        np.testing.assert_allclose(f, res.gamma * f_d, atol=1e-8)
        t = np.asarray(res.tensions_n)
        lift_active = math.isclose(float(ez @ t), LIMITS.lift_max_n, abs_tol=1e-7)
        high_active = np.any(np.isclose(t, LIMITS.t_max_n, atol=1e-7))
        low_active = np.any(np.isclose(t, LIMITS.t_min_n, atol=1e-7))
        # bracketing never lowers a cable below F_b, so only T_max or the lift can stop it
        assert lift_active or high_active or (alloc is allocate_min_norm and low_active)


def test_zero_demand_returns_pretension() -> None:
    A, ez = geometry(*SWUNG[4])
    fb = pretension_tensions(A, ez, LIMITS).tensions_n
    for alloc in ALLOCATORS:
        res = alloc(A, ez, (0.0, 0.0), LIMITS)
        assert res.gamma == 1.0 and not res.saturated and not res.infeasible
        np.testing.assert_allclose(res.tensions_n, fb, atol=1e-12)


# --- randomized sweep ------------------------------------------------------------------------


def _random_cases(rng: np.random.Generator, count: int):
    for _ in range(count):
        tx, ty = np.radians(rng.uniform(-30.0, 30.0, 2))
        A, ez = geometry(tx, ty)
        mag = 10 ** rng.uniform(-1.0, 3.5)
        phi = rng.uniform(0.0, 2 * math.pi)
        yield A, ez, mag * np.array([math.cos(phi), math.sin(phi)])


@pytest.mark.parametrize("pretension", ["balanced", "constant"])
@pytest.mark.parametrize("alloc", ALLOCATORS)
def test_random_sweep_bounds_and_force(alloc, pretension: str) -> None:
    lim = AllocationLimits(pretension=pretension)
    rng = np.random.default_rng(20240601)
    counts = {"fallback": 0, "saturated": 0, "infeasible": 0, "full": 0}
    for A, ez, f_d in _random_cases(rng, 2500):
        res = alloc(A, ez, tuple(f_d), lim)
        check_bounds(res, ez, lim)
        assert not res.invalid_input
        t, fb = np.asarray(res.tensions_n), np.asarray(res.pretension_n)
        if res.infeasible:
            counts["infeasible"] += 1
            assert res.gamma == 0.0
            np.testing.assert_allclose(t, fb, atol=1e-9)
        else:
            np.testing.assert_allclose(A @ (t - fb), res.gamma * f_d, atol=TOL_N * 10)
            assert res.gamma > 0.0
        np.testing.assert_allclose(res.force_n, A @ t, atol=1e-9)
        if res.pretension_fallback:
            counts["fallback"] += 1
        else:
            np.testing.assert_allclose(A @ fb, 0.0, atol=1e-9) if pretension == "balanced" else None
        counts["saturated" if res.saturated else "full"] += 1
    # the sweep must exercise every branch it claims to test
    assert counts["full"] > 200 and counts["saturated"] > 200
    if pretension == "balanced":
        assert counts["fallback"] > 100
    else:
        assert counts["fallback"] == 0


def test_min_norm_never_further_from_pretension_than_bracketing() -> None:
    rng = np.random.default_rng(3)
    compared = 0
    for A, ez, f_d in _random_cases(rng, 1500):
        br = allocate_bracketing(A, ez, tuple(f_d), LIMITS)
        mn = allocate_min_norm(A, ez, tuple(f_d), LIMITS)
        assert mn.gamma >= br.gamma - 1e-9  # bracketing's set is feasible for min-norm too
        if br.gamma == 1.0 and mn.gamma == 1.0:
            fb = np.asarray(br.pretension_n)
            d_br = np.linalg.norm(np.asarray(br.tensions_n) - fb)
            d_mn = np.linalg.norm(np.asarray(mn.tensions_n) - fb)
            assert d_mn <= d_br + 1e-9
            compared += 1
    assert compared > 100


# --- min-norm against scipy.optimize ---------------------------------------------------------


def _lp_gamma(A, ez, fb, f_d, lim: AllocationLimits) -> tuple[float, np.ndarray]:
    """Reference: max γ s.t. A(T − F_b) = γ F_d, bounds, lift; variables (T, γ)."""
    a_eq = np.hstack([A, -f_d[:, None]])
    res = linprog(
        c=[0, 0, 0, -1.0],
        A_ub=[[*ez, 0.0]],
        b_ub=[lim.lift_max_n],
        A_eq=a_eq,
        b_eq=A @ fb,
        bounds=[(lim.t_min_n, lim.t_max_n)] * 3 + [(0.0, 1.0)],
        method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )
    assert res.success
    return float(res.x[3]), res.x[:3]


def _slsqp(A, ez, fb, target, lim: AllocationLimits) -> np.ndarray:
    """Reference: min ‖T − F_b‖² s.t. A(T − F_b) = target, bounds, lift."""
    w = 1e-2  # objective scale; unscaled, SLSQP stops early with "positive directional derivative"
    res = minimize(
        lambda t: w * float((t - fb) @ (t - fb)),
        x0=fb,
        jac=lambda t: 2 * w * (t - fb),
        method="SLSQP",
        bounds=[(lim.t_min_n, lim.t_max_n)] * 3,
        constraints=[
            {"type": "eq", "fun": lambda t: A @ (t - fb) - target, "jac": lambda t: A},
            {"type": "ineq", "fun": lambda t: lim.lift_max_n - ez @ t, "jac": lambda t: -ez},
        ],
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert res.success, res.message
    return res.x


def test_min_norm_matches_scipy() -> None:
    rng = np.random.default_rng(11)
    n_full = n_sat = n_active = n_fallback = 0
    while n_full < 200 or n_sat < 150:
        tx, ty = np.radians(rng.uniform(-20.0, 20.0, 2))
        A, ez = geometry(tx, ty)
        f_d = rng.normal(0.0, 40.0, 2) * (10.0 if rng.random() < 0.4 else 1.0)
        res = allocate_min_norm(A, ez, tuple(f_d), LIMITS)
        n_fallback += res.pretension_fallback
        fb = np.asarray(res.pretension_n)
        t = np.asarray(res.tensions_n)
        g_ref, t_lp = _lp_gamma(A, ez, fb, f_d, LIMITS)
        assert res.gamma == pytest.approx(g_ref, abs=1e-6)
        if res.infeasible:
            continue
        if res.gamma < 1.0:
            n_sat += 1
            # at the largest γ the feasible T is a single point
            np.testing.assert_allclose(t, t_lp, atol=1e-6)
        else:
            n_full += 1
            t_ref = _slsqp(A, ez, fb, f_d, LIMITS)
            np.testing.assert_allclose(t, t_ref, atol=1e-6)
            lift = float(ez @ t)
            if np.any(np.isclose(t, LIMITS.t_min_n)) or math.isclose(lift, LIMITS.lift_max_n):
                n_active += 1
    assert n_active > 30  # cases where the bounds bend the solution away from A⁺F_d
    assert n_fallback > 30  # constant pretension (outside the triangle) is covered too


# --- bad input -----------------------------------------------------------------------------

_A0, _EZ0 = geometry(*REST)


def _with(arr: np.ndarray, idx, value: float) -> np.ndarray:
    out = arr.copy()
    out[idx] = value
    return out


BAD = [
    ("A nan", _with(_A0, (0, 1), math.nan), _EZ0, (10.0, 0.0)),
    ("A inf", _with(_A0, (1, 2), math.inf), _EZ0, (10.0, 0.0)),
    ("ez nan", _A0, _with(_EZ0, 0, math.nan), (10.0, 0.0)),
    ("F nan", _A0, _EZ0, (math.nan, 1.0)),
    ("F -inf", _A0, _EZ0, (1.0, -math.inf)),
    ("A shape", _A0.T, _EZ0, (1.0, 1.0)),
    ("F None", _A0, _EZ0, None),
]


@pytest.mark.parametrize("alloc", ALLOCATORS)
@pytest.mark.parametrize(("name", "A", "ez", "f_d"), BAD, ids=[b[0] for b in BAD])
def test_invalid_input_is_flagged_finite_and_bounded(alloc, name, A, ez, f_d) -> None:
    res = alloc(A, ez, f_d, LIMITS)
    assert res.invalid_input
    t = np.asarray(res.tensions_n)
    assert np.all(np.isfinite(t))
    assert np.all(t >= LIMITS.t_min_n) and np.all(t <= LIMITS.t_max_n)
    assert res.gamma == 0.0
    if name.startswith("F"):  # geometry usable: the pretension, with its zero net force
        np.testing.assert_allclose(t, pretension_tensions(A, ez, LIMITS).tensions_n)
        np.testing.assert_allclose(res.force_n, 0.0, atol=1e-9)
        assert float(_EZ0 @ t) <= LIMITS.lift_max_n
    else:
        assert res.tensions_n == (LIMITS.t_min_n,) * 3


def test_pretension_invalid_input() -> None:
    p = pretension_tensions(_with(_A0, (0, 0), math.nan), _EZ0, LIMITS)
    assert p.invalid_input and p.tensions_n == (5.0, 5.0, 5.0)


def test_plain_sequences_and_arrays_agree() -> None:
    A, ez = geometry(*SWUNG[4])
    for alloc in ALLOCATORS:
        r1 = alloc(A, ez, np.array([20.0, -7.0]), LIMITS)
        r2 = alloc(A.tolist(), tuple(ez.tolist()), (20.0, -7.0), LIMITS)
        assert r1 == r2
        assert all(type(v) is float for v in r2.tensions_n)


# --- limits ------------------------------------------------------------------------------------


def test_limits_defaults_and_from_payload() -> None:
    assert LIMITS.lift_max_n == pytest.approx(0.6 * 20.0 * 9.81)
    assert AllocationLimits.from_payload(30.0, f_lift=0.5).lift_max_n == pytest.approx(147.15)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"t_min_n": -1.0},
        {"t_max_n": 4.0},
        {"t_pre_n": 2.0},
        {"t_pre_n": 400.0},
        {"lift_max_n": 0.0},
        {"lift_max_n": math.nan},
        {"pretension": "balance"},
    ],
)
def test_limits_reject_bad_values(kwargs) -> None:
    with pytest.raises(ValueError):
        AllocationLimits(**kwargs)


def test_extreme_limits_give_nearest_bounded_set() -> None:
    # lift allowance smaller than what t_min alone needs on cable I: nothing is feasible.
    lim = AllocationLimits(t_min_n=5.0, t_pre_n=5.0, lift_max_n=1.0)
    A, ez = geometry(*REST)
    for alloc in ALLOCATORS:
        res = alloc(A, ez, (0.0, 10.0), lim)
        assert res.infeasible and res.gamma == 0.0
        t = np.asarray(res.tensions_n)
        assert np.all(t >= lim.t_min_n) and np.all(t <= lim.t_max_n)
        assert float(ez @ t) <= lim.lift_max_n + 1e-9  # met by raising II and III (ez < 0)
