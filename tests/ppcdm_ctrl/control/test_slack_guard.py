"""The slack guard's margins (fixed and model-based, no load cell) and the floor approach of the
target shaping (docs/control.md, "Slack margins")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ppcdm_ctrl.control.allocation import (
    AllocationLimits,
    AllocationResult,
    allocate_bracketing,
    allocate_min_norm,
)
from ppcdm_ctrl.control.slack_guard import (
    MIN_LIFT_FRACTION,
    SlackGuard,
    down_share,
    lift_margin,
    rod_lift_limit,
)
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.control.target_shaping import TargetShaper
from ppcdm_ctrl.model.params import Controller

WEIGHT_N = 20.0 * 9.81
RNG_SEED = 14


def _frames(tx: float, ty: float, roll: float, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """(u, q2): the lifting cable's downward unit vector (ship frame) and the inertial vertical
    in the ship frame (row 2 of R_y(pitch) R_x(roll)), built here with matrices."""
    u = np.array([math.sin(tx), math.cos(tx) * math.sin(ty), -math.cos(tx) * math.cos(ty)])
    rx = np.array(
        [[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]]
    )
    ry = np.array(
        [[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]]
    )
    return u, (ry @ rx)[2]


def _cases(n: int = 200) -> np.ndarray:
    """Swing angles up to 25 deg, deck tilt up to 10 deg (rad)."""
    rng = np.random.default_rng(RNG_SEED)
    ang = np.radians(np.column_stack([rng.uniform(-25, 25, (n, 2)), rng.uniform(-10, 10, (n, 2))]))
    return ang


def test_down_share_is_the_cosine_of_the_cable_from_the_inertial_vertical() -> None:
    for tx, ty, roll, pitch in _cases():
        u, q2 = _frames(tx, ty, roll, pitch)
        assert down_share(tx, ty, roll, pitch) == pytest.approx(-(q2 @ u), abs=1e-12)


def test_rod_limit_is_the_vertical_pull_at_which_the_pull_along_the_cable_meets_the_budget() -> (
    None
):
    """For a net cable force f (ship frame): V = q2·f, P = -u·f. With the budget P and f's
    horizontal part the limit is V when that part pulls along the cable (h·F > 0); when it
    pushes, its relief is not counted (the allocator may realise less of it): below V."""
    rng = np.random.default_rng(RNG_SEED + 1)
    checked = 0
    for tx, ty, roll, pitch in _cases():
        u, q2 = _frames(tx, ty, roll, pitch)
        f = np.array([*rng.uniform(-150, 150, 2), rng.uniform(20, 160)])
        v, p = float(q2 @ f), float(-(u @ f))
        got = rod_lift_limit(p, (float(f[0]), float(f[1])), tx, ty, roll, pitch)
        side = p - v * (-u[2] / q2[2])  # the horizontal part's share of P
        if side > 0.0:
            assert got == pytest.approx(v, rel=1e-9, abs=1e-9)
            checked += 1
        else:
            assert got == pytest.approx(p * q2[2] / -u[2], rel=1e-9, abs=1e-9)
            assert got <= v + 1e-9
    assert checked > 50


def _cfg(**limits: float) -> Controller:
    c = Controller()
    return c.model_copy(update={"limits": c.limits.model_copy(update=limits)})


BASE = AllocationLimits(t_min_n=10.0, t_max_n=260.0, lift_max_n=0.85 * WEIGHT_N, t_pre_n=15.0)


def test_guard_at_rest_keeps_the_pull_margin_and_the_floor_headroom() -> None:
    cfg = _cfg()
    lim = SlackGuard(cfg, WEIGHT_N).limits(BASE, (0.0, 0.0), 0.0, 0.0, 0.0, 0.0)
    assert lim.lift_max_n == pytest.approx(BASE.lift_max_n - cfg.limits.pull_margin_n)
    assert lim.t_min_n == cfg.limits.t_min_n + cfg.limits.floor_headroom_n
    assert lim.t_pre_n >= lim.t_min_n
    assert lim.t_max_n == BASE.t_max_n


def test_guard_cuts_the_lift_limit_when_the_demand_pulls_along_the_lifting_cable() -> None:
    """Swung out 10 deg in x, the demand pulling the payload back (-x) pulls along the lifting
    cable: the limit falls below the pull margin's; pushing outward does not raise it."""
    cfg = _cfg()
    g = SlackGuard(cfg, WEIGHT_N)
    tx = math.radians(10.0)
    rest = BASE.lift_max_n - cfg.limits.pull_margin_n
    back = g.limits(BASE, (-150.0, 0.0), tx, 0.0, 0.0, 0.0).lift_max_n
    out = g.limits(BASE, (150.0, 0.0), tx, 0.0, 0.0, 0.0).lift_max_n
    keep = cfg.limits.lift_floor_fraction + cfg.limits.lift_margin_fraction
    budget = WEIGHT_N * (math.cos(tx) - keep)
    assert back == pytest.approx((budget - 150.0 * math.sin(tx)) / math.cos(tx))
    assert back < rest
    assert out == pytest.approx(min(rest, budget / math.cos(tx)))


@pytest.mark.parametrize(
    ("tx_deg", "ty_deg", "small"),
    [(0.0, 0.0, True), (3.0, 3.9, True), (5.0, 0.0, False), (3.0, 4.1, False), (0.0, -12.0, False)],
)
def test_the_lifting_cable_margin_is_the_small_one_only_below_the_swing_threshold(
    tx_deg: float, ty_deg: float, small: bool
) -> None:
    """Below lift_margin_small_swing_deg (5 deg, the magnitude of both angles: 3/3.9 is 4.92,
    3/4.1 is 5.08) the budget keeps the small margin, at or above it the full one; the cut
    follows the budget it keeps."""
    cfg = _cfg(lift_margin_small_fraction=0.02, lift_margin_fraction=0.06)
    lim = cfg.limits
    tx, ty = math.radians(tx_deg), math.radians(ty_deg)
    want = 0.02 if small else 0.06
    assert lift_margin(lim, tx, ty) == want
    g = SlackGuard(cfg, WEIGHT_N)
    f = (-100.0, 0.0)  # pulls along the lifting cable: the budget binds
    got = g.limits(BASE, f, tx, ty, 0.0, 0.0).lift_max_n
    budget = WEIGHT_N * (down_share(tx, ty, 0.0, 0.0) - lim.lift_floor_fraction - want)
    rest = BASE.lift_max_n - lim.pull_margin_n
    expect = min(rest, rod_lift_limit(budget, f, tx, ty, 0.0, 0.0))
    assert got == pytest.approx(max(expect, MIN_LIFT_FRACTION * WEIGHT_N))


def test_a_nan_swing_takes_the_full_lifting_cable_margin_and_a_zero_threshold_never_the_small():
    lim = _cfg(lift_margin_small_fraction=0.01).limits
    assert lift_margin(lim, math.nan, 0.0) == lim.lift_margin_fraction
    never = _cfg(lift_margin_small_fraction=0.01, lift_margin_small_swing_deg=0.0).limits
    assert lift_margin(never, 0.0, 0.0) == never.lift_margin_fraction


def test_a_small_swing_margin_above_the_full_one_is_refused_naming_both() -> None:
    c = Controller().model_dump()
    c["limits"].update(lift_margin_small_fraction=0.06, lift_margin_fraction=0.05)
    with pytest.raises(ValueError, match="lift_margin_small_fraction <= lift_margin_fraction"):
        Controller.model_validate(c)


def test_guard_never_cuts_below_the_pretension_share_nor_raises_the_limit() -> None:
    g = SlackGuard(_cfg(), WEIGHT_N)
    huge = g.limits(BASE, (-1e5, 0.0), math.radians(20.0), 0.0, 0.0, 0.0)
    assert huge.lift_max_n == pytest.approx(MIN_LIFT_FRACTION * WEIGHT_N)
    nan = g.limits(BASE, (math.nan, 0.0), 0.1, 0.0, 0.0, 0.0)
    assert nan.lift_max_n == pytest.approx(MIN_LIFT_FRACTION * WEIGHT_N)
    low = AllocationLimits(t_min_n=10.0, t_max_n=260.0, lift_max_n=20.0, t_pre_n=15.0)
    assert g.limits(low, (0.0, 0.0), 0.0, 0.0, 0.0, 0.0).lift_max_n <= 20.0


@pytest.mark.parametrize("allocate", [allocate_bracketing, allocate_min_norm])
def test_a_floor_equal_to_the_pretension_still_realises_the_demand(allocate) -> None:
    """The guard's floor t_min + floor_headroom_n may equal t_pre. The balanced pretension's
    smallest cable must be exactly t_pre, not an ulp below t_min (then the allocators gave up
    the whole demand: gamma 0 on 295 of 2400 ticks of ACAT on table4-5deg)."""
    lim = AllocationLimits(t_min_n=15.0, t_max_n=260.0, lift_max_n=150.0, t_pre_n=15.0)
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(300):
        a = rng.uniform(-0.8, 0.8, (2, 3))
        a[:, 2] = -(a[:, 0] + a[:, 1]) * rng.uniform(0.3, 3.0)  # a balanced set exists
        ez = rng.uniform(0.4, 0.9, 3)
        res: AllocationResult = allocate(a, ez, (1.0, 1.0), lim)
        if res.pretension_fallback:
            continue
        assert min(res.pretension_n) >= lim.t_min_n
        assert not res.infeasible


def _shaper(law: str = "acat", **limits: float) -> TargetShaper:
    return TargetShaper(_cfg(**limits), law)


def _fall(shaper: TargetShaper, ticks: int, start: float = 120.0) -> list[float]:
    """Targets of cable 1 falling from *start* to an allocator target at the floor."""
    floor = shaper.cfg.limits.t_min_n + shaper.cfg.limits.floor_headroom_n
    shaper.last = (start, start, start)
    res = AllocationResult((floor,) * 3, 1.0, (0.0, 0.0), (floor,) * 3, False, False, False, False)
    return [shaper.shape(0.0, State.ACTIVE, res, (0.0,) * 3)[0] for _ in range(ticks)]


@pytest.mark.parametrize("law", ["acat", "mpc"])
def test_a_falling_target_slows_down_near_the_floor(law: str) -> None:
    shaper = _shaper(law)
    cfg = shaper.cfg
    lim = cfg.limits
    floor = lim.t_min_n + lim.floor_headroom_n
    rate = cfg.mpc.max_tension_rate_n_s if law == "mpc" else cfg.max_tension_rate_n_s
    slew = rate / cfg.rate_hz
    arrive = lim.arrival_rate_n_s / cfg.rate_hz
    seq = _fall(shaper, 60)
    steps = -np.diff([120.0, *seq])
    assert steps.max() == pytest.approx(slew)  # far above the floor: the slew limit
    assert min(seq) >= floor
    last_big = np.nonzero(steps > 0.5 * slew)[0][-1]
    # the step shrinks with the distance left: it arrives at about the arrival rate
    near = [s for s, t in zip(steps, seq, strict=True) if t < floor + 1.0]
    assert near and max(near) <= arrive + 1.0 * (1.0 - math.exp(-1.0 / (cfg.rate_hz * 0.04)))
    assert seq[-1] == pytest.approx(floor, abs=0.1)
    assert last_big < 15


def test_without_the_approach_or_with_hold_the_target_falls_at_the_slew_limit() -> None:
    for shaper in (_shaper(approach_s=0.0), _shaper("mpc", approach_s=0.0), _shaper("hold")):
        cfg = shaper.cfg
        slew = (
            cfg.mpc.max_tension_rate_n_s if shaper.law == "mpc" else cfg.max_tension_rate_n_s
        ) / cfg.rate_hz
        floor = cfg.limits.t_min_n + cfg.limits.floor_headroom_n
        seq = _fall(shaper, 20)
        n_full = math.floor((120.0 - floor) / slew)
        assert seq[n_full - 1] == pytest.approx(120.0 - n_full * slew)
        assert seq[-1] == pytest.approx(floor)


def test_in_degraded_a_rising_vertical_pull_slows_down_near_the_lift_limit_for_any_law() -> None:
    """DEGRADED (two healthy cables, hold's demand) shapes the targets' rising vertical pull
    onto the lift limit as ACAT does in ACTIVE: without it the true pull passed the limit by
    1.5-3 % on table4-10deg and sea-state-3 (docs/control.md, "Losing a winch")."""
    ez, lift_max = (0.5, 0.5, 0.5), 80.0
    res = AllocationResult((100.0,) * 3, 1.0, (0.0, 0.0), (15.0,) * 3, False, False, False, False)
    pulls = {}
    for state in (State.ACTIVE, State.DEGRADED):
        shaper = _shaper("hold")
        shaper.last = (50.0, 50.0, 50.0)  # vertical pull 75 N, 5 N below the limit
        t = shaper.shape(0.0, state, res, (50.0,) * 3, ez, lift_max)
        pulls[state] = sum(e * x for e, x in zip(ez, t, strict=True))
    cfg = _shaper().cfg
    slew = cfg.max_tension_rate_n_s / cfg.rate_hz
    assert pulls[State.ACTIVE] == pytest.approx(75.0 + 1.5 * slew)  # hold in ACTIVE: slew only
    share = 1.0 - math.exp(-1.0 / (cfg.rate_hz * cfg.limits.approach_s))
    step = cfg.limits.arrival_rate_n_s / cfg.rate_hz
    assert pulls[State.DEGRADED] == pytest.approx(75.0 + 5.0 * share + step)
    assert pulls[State.DEGRADED] < lift_max


def test_degraded_keeps_the_full_lifting_cable_margin_at_a_small_swing() -> None:
    cfg = _cfg(lift_margin_small_fraction=0.0, lift_margin_fraction=0.08)
    g = SlackGuard(cfg, WEIGHT_N)
    tx = math.radians(2.0)  # below the 5 deg threshold: the small margin when not degraded
    f = (-100.0, 0.0)  # pulls along the lifting cable: the budget binds
    healthy = g.limits(BASE, f, tx, 0.0, 0.0, 0.0).lift_max_n
    braked = g.limits(BASE, f, tx, 0.0, 0.0, 0.0, degraded=True).lift_max_n
    budget = WEIGHT_N * (math.cos(tx) - cfg.limits.lift_floor_fraction - 0.08)
    assert braked == pytest.approx(rod_lift_limit(budget, f, tx, 0.0, 0.0, 0.0))
    assert braked < healthy


def test_an_untrusted_swing_estimate_keeps_the_full_lifting_cable_margin() -> None:
    """HOLD (the controller passes swing_trusted=False) does not pick the small margin from a
    swing estimate it does not trust."""
    cfg = _cfg(lift_margin_small_fraction=0.0, lift_margin_fraction=0.08)
    g = SlackGuard(cfg, WEIGHT_N)
    tx, f = math.radians(2.0), (-100.0, 0.0)
    full = g.limits(BASE, f, tx, 0.0, 0.0, 0.0, degraded=True).lift_max_n
    hold = g.limits(BASE, f, tx, 0.0, 0.0, 0.0, swing_trusted=False).lift_max_n
    assert hold == pytest.approx(full)
    assert hold < g.limits(BASE, f, tx, 0.0, 0.0, 0.0).lift_max_n
