"""The bound's ideal-actuator pendulum (ppcdm_ctrl/tools/bound/pendulum.py) is the software rig's
payload: with no cable tension it swings as the rig's crane without PP-PCDM does."""

from __future__ import annotations

import numpy as np

from ppcdm_ctrl.tools.bound.pendulum import IdealPendulum
from ppcdm_ctrl.tools.bound.world import World
from sim_plant.observe import TRUTH_INDEX
from sim_plant.run import run_scenario


def test_without_tension_it_swings_as_the_rig_without_cables(rig, scenario):
    sc = scenario("table4-10deg", duration_s=3.0)
    truth = run_scenario(rig, sc).record  # 1 ms steps, cables detached
    pend = IdealPendulum(World(rig, sc), 0.005)
    x, v = pend.initial_state()
    zero = np.zeros(3)
    got = []
    for k in range(pend.n_steps):
        x, v = pend.step(k, x, v, zero)
        o = pend.observe(k + 1, x, v, zero)
        got.append((o.theta_x_rad, o.theta_y_rad, o.lift_tension_n))
    ours = np.array(got)
    rows = truth[5::5][: len(ours)]  # the same instants
    assert np.max(np.abs(rows[:, TRUTH_INDEX["theta_x_rad"]])) > 0.1  # a real swing
    assert np.allclose(ours[:, 0], rows[:, TRUTH_INDEX["theta_x_rad"]], atol=1e-5)
    assert np.allclose(ours[:, 1], rows[:, TRUTH_INDEX["theta_y_rad"]], atol=1e-5)
    assert np.allclose(ours[:, 2], rows[:, TRUTH_INDEX["T_lift_N"]], atol=1e-2)
