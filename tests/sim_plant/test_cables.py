"""Anti-swing cables and their winches (sim_plant/cables.py): unilateral cables, drive limits,
the winch as a tension source, and the cables in the plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from ppcdm_ctrl.model.geometry import ArmGeometry, crane_points
from ppcdm_ctrl.model.params import Rig
from sim_plant.cables import CableWinchModel, cable_tension, winch_acceleration
from sim_plant.observe import N_TRUTH, TRUTH_INDEX
from sim_plant.plant import Plant
from sim_plant.scenario import Scenario

RIG = Rig()
MODEL = CableWinchModel.from_params(RIG.cable, RIG.winch)
P = MODEL.vector()
R = MODEL.drum_radius_m
TAU_LIMIT = MODEL.torque_limit_n_m
V_LIMIT = MODEL.speed_limit_m_s
TENSIONS = ["T1_N", "T2_N", "T3_N"]
LENGTHS = ["L1_m", "L2_m", "L3_m"]
FREE = ["l1_m", "l2_m", "l3_m"]
TRUEX = TRUTH_INDEX


def _scenario(**fields) -> Scenario:
    return Scenario.model_validate({"name": "test", **fields})


def _torque_plant(scenario: Scenario) -> Plant:
    return Plant(RIG, scenario, cables_attached=True, drive_mode="torque")


def _run(plant: Plant, n_steps: int, torque: float) -> tuple[np.ndarray, np.ndarray]:
    """Truth record and winch pay-out speeds (state 9..11) with all three torques held."""
    rec = np.empty((n_steps + 1, N_TRUTH))
    speeds = np.empty((n_steps + 1, 3))
    rec[0] = plant.truth()
    speeds[0] = plant.state[9:12]
    for i in range(1, n_steps + 1):
        plant.step((torque, torque, torque))
        rec[i] = plant.truth()
        speeds[i] = plant.state[9:12]
    return rec, speeds


def _cols(rec: np.ndarray, names: list[str]) -> np.ndarray:
    return rec[:, [TRUTH_INDEX[n] for n in names]]


# ------------------------------------------------------------------------ cable law alone


def test_cable_is_a_unilateral_spring_damper() -> None:
    L, l_free = 1.0, 0.999
    # taut, no relative rate: Hooke's law with k = EA / l
    assert math.isclose(cable_tension(P, L, 0.3, l_free, 0.3), MODEL.ea_n * 0.001 / l_free)
    # damping adds while taut
    t_damped = cable_tension(P, L, 0.05, l_free, 0.0)
    assert math.isclose(t_damped, MODEL.ea_n * 0.001 / l_free + MODEL.damping_n_s_m * 0.05)
    # slack: free length at or beyond the geometric length carries exactly nothing
    for slack_l in (1.0, 1.001, 5.0):
        for rate in (-3.0, 0.0, 3.0):
            assert cable_tension(P, L, rate, slack_l, 0.0) == 0.0
    # taut but unloading fast: the damper would push; a cable cannot, so exactly 0
    assert cable_tension(P, L, -10.0, l_free, 0.0) == 0.0
    rng = np.random.default_rng(7)
    for _ in range(2000):
        Lr, lr = rng.uniform(0.2, 2.0, 2)
        assert cable_tension(P, Lr, rng.normal(0, 2), lr, rng.normal(0, 2)) >= 0.0


def test_free_length_for_gives_the_tension() -> None:
    for tension in (0.0, 5.0, 10.0, 250.0):
        l_free = MODEL.free_length_for(0.444, tension)
        assert math.isclose(cable_tension(P, 0.444, 0.0, l_free, 0.0), tension, abs_tol=1e-9)


# -------------------------------------------------------------------------- winch alone


@pytest.mark.parametrize("tension", [5.0, 10.0, 120.0])
def test_held_torque_r_times_t_balances_the_cable(tension: float) -> None:
    assert abs(winch_acceleration(P, tension, 0.0, R * tension)) < 1e-12
    # more tension than the motor holds: the winch pays out; less: it hauls in
    assert winch_acceleration(P, tension + 1.0, 0.0, R * tension) > 0.0
    assert winch_acceleration(P, tension - 1.0, 0.0, R * tension) < 0.0


def _winch_on_fixed_anchor(l0: float, L: float, torque: float, dt: float, n: int):
    """RK4 of one winch whose cable ends at a fixed point (L constant): returns l, l_dot, T."""

    def f(y: np.ndarray) -> np.ndarray:
        t = cable_tension(P, L, 0.0, y[0], y[1])
        return np.array([y[1], winch_acceleration(P, t, y[1], torque)])

    y = np.array([l0, 0.0])
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[0], y[1], cable_tension(P, L, 0.0, y[0], y[1])


def test_winch_holds_a_cable_at_the_tension_of_its_torque() -> None:
    L = 0.444
    l10 = MODEL.free_length_for(L, 10.0)
    l_end, v_end, t_end = _winch_on_fixed_anchor(l10, L, R * 10.0, 1e-4, 10000)
    assert abs(l_end - l10) < 1e-12 and abs(v_end) < 1e-12
    assert math.isclose(t_end, 10.0, abs_tol=1e-9)
    # started at 14 N with the torque of 10 N: it pays out until the cable carries 10 N
    l14 = MODEL.free_length_for(L, 14.0)
    l_end, v_end, t_end = _winch_on_fixed_anchor(l14, L, R * 10.0, 1e-4, 10000)
    assert l_end > l14
    assert abs(t_end - 10.0) < 0.01 and abs(v_end) < 1e-5


@pytest.mark.parametrize("l_dot", [-1.5, -0.2, 0.0, 0.7, 0.95 * V_LIMIT])
@pytest.mark.parametrize("tension", [0.0, 40.0])
def test_torque_beyond_the_limit_acts_as_the_limit_below_the_speed_limit(
    l_dot: float, tension: float
) -> None:
    for sign in (1.0, -1.0):
        at_limit = winch_acceleration(P, tension, l_dot, sign * TAU_LIMIT)
        for factor in (1.5, 10.0, 1000.0):
            beyond = winch_acceleration(P, tension, l_dot, sign * factor * TAU_LIMIT)
            assert beyond == at_limit
        # and the limit is where it says: just inside it the winch responds differently
        inside = winch_acceleration(P, tension, l_dot, sign * 0.9 * TAU_LIMIT)
        assert inside != at_limit


# ------------------------------------------------------------------------- in the plant


def test_paying_out_makes_the_cables_slack_and_tension_exactly_zero() -> None:
    """A pay-out torque: the winches run out, every cable goes slack, T is exactly 0, never < 0."""
    plant = _torque_plant(_scenario(duration_s=2.0, initial={"theta_y_deg": 8.0}))
    rec, _ = _run(plant, 1500, torque=-2.0)
    tensions = _cols(rec, TENSIONS)
    assert np.min(tensions) >= 0.0
    assert np.all(tensions[0] > 5.0)  # they start taut
    end = rec[-100:]
    free, geometric = _cols(end, FREE), _cols(end, LENGTHS)
    assert np.all(free > geometric + 0.1)
    assert np.all(_cols(end, TENSIONS) == 0.0)
    # slack cables leave a free pendulum: the lifting cable carries less than the weight at the
    # extremes and more at the bottom (with the cables pulling this could not be told apart)
    assert np.min(rec[-1000:, TRUEX["T_lift_N"]]) < RIG.weight_n
    assert np.max(rec[-1000:, TRUEX["T_lift_N"]]) > RIG.weight_n


def test_cable_speed_stays_below_the_limit_for_a_modest_pay_out_torque() -> None:
    """Light load (slack cables), small pay-out torque: the drive's speed limiter holds."""
    plant = _torque_plant(_scenario(duration_s=2.0))
    _, speeds = _run(plant, 1000, torque=-1.0)
    assert np.max(speeds) > 0.9 * V_LIMIT  # it would run away without the limiter
    assert np.max(speeds[500:]) <= 1.05 * V_LIMIT


@pytest.mark.parametrize("torque", [-TAU_LIMIT, -1000.0])
def test_cable_speed_never_stays_above_the_limit_under_a_large_pay_out_torque(
    torque: float,
) -> None:
    plant = _torque_plant(_scenario(duration_s=2.0))
    _, speeds = _run(plant, 1000, torque=torque)
    assert np.max(speeds[500:]) <= 1.05 * V_LIMIT


def test_torque_command_beyond_the_limit_behaves_like_the_limit_in_the_plant() -> None:
    a, speeds_a = _run(_torque_plant(_scenario(duration_s=1.0)), 600, torque=-TAU_LIMIT)
    b, speeds_b = _run(_torque_plant(_scenario(duration_s=1.0)), 600, torque=-20.0 * TAU_LIMIT)
    assert np.max(np.abs(speeds_a - speeds_b)) < 1e-9
    assert np.max(np.abs(_cols(a, FREE) - _cols(b, FREE))) < 1e-9


def _static_swing_angle(tension: float) -> tuple[float, float]:
    """Equilibrium (θx, θy) of the hanging payload with each anti-swing cable at *tension*."""
    g = ArmGeometry.from_params(RIG.crane)
    e, *arms = crane_points(g, RIG.crane.slew_rad, RIG.crane.luff_rad, 0.0)
    m, grav, h = RIG.payload.mass_kg, RIG.gravity_m_s2, RIG.payload.hoist_length_m

    def residual(ab: np.ndarray) -> list[float]:
        a, b = ab
        u = np.array([math.sin(a), math.cos(a) * math.sin(b), -math.cos(a) * math.cos(b)])
        u_a = np.array([math.cos(a), -math.sin(a) * math.sin(b), math.sin(a) * math.cos(b)])
        u_b = np.array([0.0, math.cos(b), math.sin(b)])
        x = e + h * u
        force = np.array([0.0, 0.0, -m * grav])
        for n in arms:
            force += tension * (n - x) / np.linalg.norm(n - x)
        return [float(force @ u_a), float(force @ u_b)]

    ab, _, ok, msg = fsolve(residual, [0.0, 0.0], xtol=1e-12, full_output=True)
    assert ok == 1, msg
    assert max(abs(r) for r in residual(ab)) < 1e-9
    return float(ab[0]), float(ab[1])


def test_constant_torques_hold_ten_newtons_on_a_still_ship() -> None:
    """Torques r·10 N: the winches keep ~10 N while the payload settles, then exactly 10 N at
    the static equilibrium of the three 10 N pulls (solved here independently)."""
    plant = _torque_plant(_scenario(duration_s=20.0))
    rec, speeds = _run(plant, 15000, torque=R * 10.0)
    tensions = _cols(rec, TENSIONS)
    assert np.all(tensions > 7.0) and np.all(tensions < 13.0)
    assert np.max(np.abs(tensions[-1] - 10.0)) < 0.01
    assert np.max(np.abs(speeds[-1])) < 1e-3
    tx, ty = _static_swing_angle(10.0)
    assert abs(ty) > 0.01  # the pulls do displace the payload (by about -0.92°)
    assert abs(rec[-1, TRUEX["theta_x_rad"]] - tx) < 1e-4
    assert abs(rec[-1, TRUEX["theta_y_rad"]] - ty) < 1e-4


def test_constant_torques_keep_the_cables_near_ten_newtons_on_a_rolling_ship() -> None:
    """On a 5° rolling/pitching deck the winches follow the payload: tension stays 10 ± 5 N
    (friction 2 N and the drum's inertia), where a held cable of k = EA/l ≈ 45 kN/m would
    swing by hundreds of newtons or go slack."""
    sc = _scenario(duration_s=15.0, ship={"model": "regular", "amplitude_deg": 5.0, "ramp_s": 5.0})
    rec, speeds = _run(_torque_plant(sc), 15000, torque=R * 10.0)
    tensions = _cols(rec, TENSIONS)
    assert np.all(tensions > 5.0) and np.all(tensions < 15.0)
    assert np.max(np.abs(speeds)) > 0.05  # the winches really do move
    assert np.ptp(_cols(rec, LENGTHS), axis=0).min() > 0.01


# ------------------------------------------------------------ velocity mode (CSV drives)


def _velocity_plant() -> Plant:
    return Plant(RIG, _scenario(duration_s=2.0), cables_attached=True, drive_mode="velocity")


def test_velocity_mode_tracks_a_pay_out_speed() -> None:
    _, speeds = _run(_velocity_plant(), 500, torque=0.5)  # the command is a speed here
    assert np.max(np.abs(speeds[200:] - 0.5)) < 1e-6


def test_velocity_mode_hauling_in_stalls_at_the_torque_limit() -> None:
    """Hauling in against the hook: the pull rises to the motor's torque limit, τ_lim / r (the
    drum's inertia, braked by the stiff cable, overshoots it briefly)."""
    rec, speeds = _run(_velocity_plant(), 1000, torque=-0.3)
    tensions = _cols(rec, TENSIONS)
    stall = TAU_LIMIT / R
    assert np.all(tensions[-1] > 0.95 * stall)
    assert np.all(tensions[-1] < 1.01 * stall)
    assert np.max(tensions) < 1.25 * stall
    assert np.max(np.abs(speeds[-1])) < 0.05  # stalled, not tracking -0.3 m/s


def test_velocity_mode_respects_the_speed_limit() -> None:
    _, speeds = _run(_velocity_plant(), 500, torque=5.0)
    assert np.max(speeds[200:]) <= 1.05 * V_LIMIT
