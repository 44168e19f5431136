"""The preview bound (ppcdm_ctrl/tools/bound/preview.py): never worse than a real law on a short
scenario, its tensions within the limits (on a rig whose limits bind), and its settings and
world checked."""

from __future__ import annotations

import numpy as np
import pytest

from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.tools.bound.preview import PreviewSettings, balanced_pretension, preview_bound
from ppcdm_ctrl.tools.bound.world import World
from ppcdm_ctrl.tools.offline import run_closed_loop
from sim_plant.metrics import add_reductions, compute_metrics
from sim_plant.run import run_scenario

SHORT = PreviewSettings(horizon_steps=50)  # 1 s ahead: enough for these few seconds
TINY = PreviewSettings(horizon_steps=25)  # 0.5 s ahead: the limits case, where QPs work hardest


def test_the_bound_is_never_worse_than_position_hold(rig, scenario):
    sc = scenario("table4-10deg", duration_s=5.0)
    base = dict(run_scenario(rig, sc).metrics)
    hold = run_closed_loop(rig, sc, "hold")
    law = add_reductions(base, dict(compute_metrics(hold.record, rig.weight_n, True)))
    run = preview_bound(World(rig, sc), SHORT)
    bound = add_reductions(base, dict(run.metrics()))
    assert run.solver_failures == 0
    for eta in ("eta_theta_x", "eta_theta_y", "eta_space"):
        assert bound[eta] >= law[eta], (eta, bound[eta], law[eta])
    assert bound["eta_theta_y"] > 0.95  # and it is not a tie at a poor level


def tight_rig(rig: Rig) -> Rig:
    """*rig* with limits that bind on table4-10deg: t_max 60 N, vertical pull <= 0.25 m g."""
    data = rig.model_dump()
    data["controller"]["limits"].update(t_max_n=60.0, lift_fraction=0.25, headroom_n=5.0)
    return Rig.model_validate(data)


def test_the_bounds_tensions_stay_within_the_limits_where_they_bind(rig, scenario):
    tight = tight_rig(rig)
    world = World(tight, scenario("table4-10deg", duration_s=3.0))
    lim = world.limits
    run = preview_bound(world, TINY)
    m = run.metrics()
    t = run.tensions_n
    assert np.all(t >= lim.t_min_n) and np.all(t <= lim.t_max_n)
    assert m["cable_tension_max_n"] == pytest.approx(lim.t_max_n)  # the box binds ...
    assert m["lift_pull_max_n"] <= lim.lift_max_n  # ... the vertical pull stays within ...
    assert m["lift_pull_max_n"] > 0.95 * lim.lift_max_n  # ... close to its limit
    assert m["lift_tension_min_n"] >= lim.lift_floor_n
    assert m["cable_speed_max_m_s"] <= lim.cable_speed_m_s
    assert m["drive_force_max_n"] <= lim.cable_force_n
    # limited, the bound no longer holds the payload still: the limits cost swing
    free = preview_bound(World(rig, scenario("table4-10deg", duration_s=3.0)), TINY)
    assert m["theta_y_pp_deg"] > 2.0 * free.metrics()["theta_y_pp_deg"]


def test_the_pretension_adds_no_deck_plane_force(rig, scenario):
    geo = World(rig, scenario("push", duration_s=1.0)).geometry
    t = balanced_pretension(geo.a_matrix, 15.0)
    assert t.min() == pytest.approx(15.0)
    assert np.allclose(geo.a_matrix @ t, 0.0, atol=1e-9)


def test_bad_settings_are_refused_with_a_message():
    with pytest.raises(ValueError, match="horizon_steps >= 2"):
        PreviewSettings(horizon_steps=1)
    with pytest.raises(ValueError, match="step_s > 0"):
        PreviewSettings(step_s=0.0)
