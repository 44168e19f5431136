"""Perfect-hold feasibility (ppcdm_ctrl/tools/bound/feasibility.py) on constructed cases: a still
ship, demands outside the tension box with residuals known by hand, the vertical-pull limit
against an independent LP, an empty limit set, and the sea-state-3 episode the issue names."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from ppcdm_ctrl.tools.bound.feasibility import FEASIBLE_TOL_N, HoldQP, hold_feasibility
from ppcdm_ctrl.tools.bound.world import BoundLimits, World

# three cables: +x, -x and +y, nothing along the deck normal (the box alone binds)
A_PLANE = np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
NO_NORMAL = np.zeros(3)


def box_limits(t_min: float = 10.0, t_max: float = 300.0) -> BoundLimits:
    return BoundLimits(
        t_min_n=t_min,
        t_max_n=t_max,
        lift_max_n=1e6,
        lift_floor_n=0.0,
        t_pre_n=15.0,
        cable_speed_m_s=1.5,
        cable_force_n=360.0,
        winch_mass_kg=3.2,
    )


def test_a_still_ship_is_feasible_everywhere(rig, scenario):
    world = World(rig, scenario("free-swing", duration_s=2.0))
    f = hold_feasibility(world, sample_s=0.05)
    assert f.t_s.size == 41
    assert np.all(np.abs(f.demand_n) < 1e-9)  # nothing to hold against
    assert not f.infeasible.any()
    assert np.all(f.residual_n <= FEASIBLE_TOL_N)
    lim = world.limits
    assert np.all((f.tensions_n >= lim.t_min_n - 1e-9) & (f.tensions_n <= lim.t_max_n + 1e-9))
    assert f.summary()["infeasible_share"] == 0.0


@pytest.mark.parametrize(
    ("force", "residual", "binds"),
    [
        ((0.0, 500.0), 200.0, "t_max"),  # +y beyond cable 3 at t_max = 300 N
        ((0.0, -50.0), 60.0, "t_min"),  # cable 3 cannot push: +10 N at least
        ((400.0, 100.0), 110.0, "t_max"),  # +x: cable 1 at 300 N against cable 2 at 10 N
        ((0.0, 120.0), 0.0, None),  # inside
    ],
)
def test_a_force_outside_the_box_leaves_the_right_residual(force, residual, binds):
    qp = HoldQP(A_PLANE, NO_NORMAL, box_limits())
    c = qp.check(np.array(force), 1000.0, np.zeros(3))
    assert c.residual_n == pytest.approx(residual, abs=1e-4)
    assert c.feasible is (residual == 0.0)
    assert (binds in c.binding) if binds else not (c.binding - {"t_min"})
    assert np.all((c.tensions_n >= 10.0 - 1e-9) & (c.tensions_n <= 300.0 + 1e-9))


def test_the_vertical_pull_limit_caps_the_force_as_an_lp_finds(rig, scenario):
    """On the rig's geometry a pure +y demand falls to cable I (68 deg steep), so the lift
    limit caps it: the residual is the demand less the largest +y force an independent LP
    (scipy's HiGHS) finds within the same limits (the set is symmetric in x)."""
    world = World(rig, scenario("free-swing", duration_s=1.0))
    geo, lim = world.geometry, world.limits
    lift_row = geo.normal  # a level deck: the inertial vertical is the deck normal
    normal_n = rig.weight_n
    lp = linprog(
        -geo.a_matrix[1],
        A_ub=np.vstack((lift_row, geo.normal)),
        b_ub=[lim.lift_max_n, normal_n - lim.lift_floor_n],
        A_eq=geo.a_matrix[:1],
        b_eq=[0.0],
        bounds=[(lim.t_min_n, lim.t_max_n)] * 3,
        method="highs",
    )
    assert lp.status == 0
    fy_max = -lp.fun
    assert 50.0 < fy_max < 80.0  # the measured shortfall region
    qp = HoldQP(geo.a_matrix, geo.normal, lim)
    c = qp.check(np.array([0.0, fy_max + 25.0]), normal_n, lift_row)
    assert c.residual_n == pytest.approx(25.0, abs=1e-3)
    assert "lift" in c.binding
    assert float(lift_row @ c.tensions_n) <= lim.lift_max_n + 1e-6
    inside = qp.check(np.array([0.0, fy_max - 1.0]), normal_n, lift_row)
    assert inside.feasible


def test_no_tension_set_within_the_limits_is_reported_as_empty(rig, scenario):
    world = World(rig, scenario("free-swing", duration_s=1.0))
    geo = world.geometry
    qp = HoldQP(geo.a_matrix, geo.normal, world.limits)
    # the deck-normal share -100 N (the lifting cable would have to push): cables II and III
    # pull a little downwards, but even at t_max they leave it far below the floor
    c = qp.check(np.zeros(2), -100.0, geo.normal)
    assert c.empty and not c.feasible
    assert math.isinf(c.residual_n)


def test_sea_state_3_is_infeasible_where_the_lift_limit_binds(rig, scenario):
    """The issue's sea-state-3 episode (11-13.7 deg roll, about 31.6-33.5 s with seed 1): the
    +y pull falls to cable I and the vertical-pull limit stops it."""
    world = World(rig, scenario("sea-state-3", duration_s=34.0))
    f = hold_feasibility(world, sample_s=0.05)
    s = f.summary(t_from_s=30.0)
    assert s["infeasible_share"] > 0.3
    assert 5.0 < s["residual_max_n"] < 30.0
    assert s["binding_lift_share"] == 1.0
    assert not f.infeasible[f.t_s < 30.0].any()


def test_bad_input_is_refused_with_a_message(rig, scenario):
    with pytest.raises(ValueError, match="2x3"):
        HoldQP(np.zeros((3, 3)), NO_NORMAL, box_limits())
    with pytest.raises(ValueError, match="t_min_n < t_max_n"):
        box_limits(t_min=50.0, t_max=20.0)
    with pytest.raises(ValueError, match="sample_s"):
        hold_feasibility(World(rig, scenario("push", duration_s=1.0)), sample_s=0.0)
    moving = scenario("hoist-and-slew", duration_s=1.0)
    with pytest.raises(ValueError, match=r"crane_motion\.hoist"):
        World(rig, moving)


def test_margins_tighten_every_limit_by_the_configured_amounts(rig):
    lim = rig.controller.limits
    ideal, kept = BoundLimits.from_rig(rig), BoundLimits.from_rig(rig, margins=True)
    assert kept.t_min_n == pytest.approx(ideal.t_min_n + lim.floor_headroom_n)
    assert kept.t_max_n == pytest.approx(ideal.t_max_n - lim.headroom_n)
    assert kept.lift_max_n == pytest.approx(ideal.lift_max_n - lim.pull_margin_n)
    # perfect hold does not swing: the guard's small-swing lifting-cable margin
    share = lim.lift_floor_fraction + lim.lift_margin_small_fraction
    assert lim.lift_margin_small_fraction < lim.lift_margin_fraction
    assert kept.lift_floor_n == pytest.approx(share * rig.weight_n)
    assert kept.lift_floor_n > ideal.lift_floor_n
    off = rig.model_copy(
        update={
            "controller": rig.controller.model_copy(
                update={"limits": lim.model_copy(update={"slack_guard": False})}
            )
        }
    )
    unguarded = BoundLimits.from_rig(off, margins=True)  # only the headroom below t_max
    assert (unguarded.t_min_n, unguarded.lift_max_n) == (ideal.t_min_n, ideal.lift_max_n)
    assert unguarded.t_max_n == kept.t_max_n


@pytest.mark.parametrize("name", ["headroom", "floor", "pull", "lift"])
def test_one_margin_alone_moves_only_its_own_limit(rig, name):
    ideal = BoundLimits.from_rig(rig)
    kept = BoundLimits.from_rig(rig, margins=True)
    alone = BoundLimits.from_rig(rig, margins=[name])
    field = {
        "headroom": "t_max_n",
        "floor": "t_min_n",
        "pull": "lift_max_n",
        "lift": "lift_floor_n",
    }[name]
    for f in ("t_min_n", "t_max_n", "lift_max_n", "lift_floor_n"):
        want = getattr(kept if f == field else ideal, f)
        assert getattr(alone, f) == pytest.approx(want), f
    assert getattr(alone, field) != getattr(ideal, field)
    assert BoundLimits.from_rig(rig, margins=["headroom", "floor", "pull", "lift"]) == kept


@pytest.mark.parametrize("bad", [["slack"], "pull"])
def test_an_unknown_margin_or_a_bare_string_is_refused_naming_the_allowed(rig, bad):
    with pytest.raises(ValueError, match="allowed: headroom, floor, pull, lift"):
        BoundLimits.from_rig(rig, margins=bad)
