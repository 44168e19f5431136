"""Payload physics on the rigid lifting cable (docs/model.md, payload dynamics).

Each test compares the plant against physics derived independently of its code: the pendulum
period (small-angle and exact elliptic), conservation of energy and of the vertical angular
momentum about a fixed pivot, a second formulation of the moving-pivot pendulum (inertial
spherical angles, integrated here with scipy), the lifting-cable tension of a pendulum, and a
hoist move.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import ellipk

from ppcdm_ctrl.model.params import Rig
from sim_plant.kinematics import COLUMNS
from sim_plant.observe import N_TRUTH, TRUTH_INDEX
from sim_plant.payload import N_STATE, applied_forces
from sim_plant.plant import Plant
from sim_plant.scenario import Scenario

G = 9.81
MASS = 20.0
COL = {name: i for i, name in enumerate(COLUMNS)}
# applied_forces writes a work vector whose layout may grow; give it ample room.
WORK_SIZE = 64

# The figures the README quotes, each measured by printing the quantity the test computes
# (the test's code with a print beside its assert, .venv/bin/python -m pytest -s), bounded at
# about 3x the measured value: a change to the integrator or the constraint handling shows,
# while the platform's round-off (numba/LLVM) has room.
PERIOD_REL_TOL = 1e-10  # T against the exact elliptic period: measured <= 3.1e-11
ENERGY_REL_TOL = 3e-10  # energy drift over 60 s (RK4 at 1 ms): measured 1.2e-10
LZ_REL_TOL = 3e-12  # vertical angular momentum over 60 s: measured 9.1e-13
CONSTRAINT_TOL_M = 1e-11  # | |M-E| - H | over 60 s: measured 2.6e-12 m (4x: round-off level)
FORMULATIONS_TOL_RAD = 2e-11  # plant vs spherical-angle integration: measured 6.0e-12 rad


def _scenario(**fields) -> Scenario:
    return Scenario.model_validate({"name": "test", **fields})


def _rig(**payload) -> Rig:
    return Rig.model_validate({"payload": payload}) if payload else Rig()


def _run(plant: Plant, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Truth record and physics state after each of *n_steps* steps (row 0: the start)."""
    rec = np.empty((n_steps + 1, N_TRUTH))
    states = np.empty((n_steps + 1, plant.state.shape[0]))
    rec[0] = plant.truth()
    states[0] = plant.state
    for i in range(1, n_steps + 1):
        plant.step()
        rec[i] = plant.truth()
        states[i] = plant.state
    return rec, states


def _col(rec: np.ndarray, name: str) -> np.ndarray:
    return rec[:, TRUTH_INDEX[name]]


def _period_from_zero_crossings(t: np.ndarray, y: np.ndarray) -> float:
    """Oscillation period from linearly interpolated zero crossings (least-squares fit)."""
    s = np.signbit(y)
    i = np.nonzero(s[1:] != s[:-1])[0]
    tc = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    assert len(tc) >= 6, "too few zero crossings to measure a period"
    half_period = np.polyfit(np.arange(len(tc)), tc, 1)[0]
    return 2.0 * half_period


# ---------------------------------------------------------------- free swing, fixed pivot


@pytest.mark.parametrize("hoist_m", [1.0, 0.5])
@pytest.mark.parametrize("axis", ["theta_y", "theta_x"])
def test_small_angle_period(hoist_m: float, axis: str) -> None:
    """A 1° swing on a still ship has the period 2π√(H/g) (within 0.5 %)."""
    rig = _rig(hoist_length_m=hoist_m)
    sc = _scenario(duration_s=8.0, initial={f"{axis}_deg": 1.0})
    plant = Plant(rig, sc, cables_attached=False)
    rec, _ = _run(plant, 8000)
    period = _period_from_zero_crossings(_col(rec, "t_s"), _col(rec, f"{axis}_rad"))
    expected = 2.0 * math.pi * math.sqrt(hoist_m / G)
    assert abs(period / expected - 1.0) < 0.005
    # the 1° finite-amplitude correction is 1 + θ0²/16 = 1 + 1.9e-5; the plant resolves it:
    # measured |T / T_exact - 1| = 1.5e-11 (H 1 m) and 3.1e-11 (H 0.5 m); bound 3x the larger
    exact = 4.0 * math.sqrt(hoist_m / G) * ellipk(math.sin(math.radians(0.5)) ** 2)
    assert abs(period / exact - 1.0) < PERIOD_REL_TOL


def test_large_amplitude_period_is_the_elliptic_one() -> None:
    """A 30° planar swing: T = 4√(H/g) K(sin²(θ0/2)), 1.7 % longer than the small-angle one."""
    sc = _scenario(duration_s=10.0, initial={"theta_y_deg": 30.0})
    rec, _ = _run(Plant(Rig(), sc, cables_attached=False), 10000)
    period = _period_from_zero_crossings(_col(rec, "t_s"), _col(rec, "theta_y_rad"))
    exact = 4.0 * math.sqrt(1.0 / G) * ellipk(math.sin(math.radians(15.0)) ** 2)
    assert abs(period / exact - 1.0) < PERIOD_REL_TOL  # measured 4.1e-12
    assert period / (2.0 * math.pi * math.sqrt(1.0 / G)) > 1.015
    # the swing stays planar
    assert np.max(np.abs(_col(rec, "theta_x_rad"))) < 1e-12


def test_3d_swing_conserves_energy_angular_momentum_and_length() -> None:
    """Fixed pivot, no damping, 60 s of a 3-D swing with an initial velocity at 1 ms.

    Energy ½m|v|² + m g z and the angular momentum about the vertical through the pivot are
    conserved; | |M−E| − H | stays below CONSTRAINT_TOL_M.
    """
    sc = _scenario(duration_s=60.0, initial={"theta_x_deg": 20.0, "theta_y_deg": 10.0})
    plant = Plant(Rig(), sc, cables_attached=False)
    pivot = plant.kinematics.chunk(0.0, 0, plant.dt).rows[0][COL["Ex"] : COL["Ex"] + 3]
    state = plant.state.copy()
    r = state[0:3] - pivot
    assert abs(np.linalg.norm(r) - 1.0) < 1e-12
    v0 = np.cross(r, [0.3, -0.2, 1.0])  # tangential, so the constraint holds from the start
    state[3:6] = 0.8 * v0 / np.linalg.norm(v0)
    plant.state = state
    rec, states = _run(plant, 60000)

    x, v = states[:, 0:3], states[:, 3:6]
    energy = 0.5 * MASS * np.sum(v * v, axis=1) + MASS * G * x[:, 2]
    # relative to the swing energy above the lowest point (stricter than relative to E(0))
    swing_energy = energy[0] - MASS * G * (pivot[2] - 1.0)
    assert np.max(np.abs(energy - energy[0])) / swing_energy < ENERGY_REL_TOL
    rel = x - pivot
    lz = MASS * (rel[:, 0] * v[:, 1] - rel[:, 1] * v[:, 0])
    assert abs(lz[0]) > 1.0
    assert np.max(np.abs(lz - lz[0])) / abs(lz[0]) < LZ_REL_TOL
    assert np.max(np.abs(_col(rec, "constraint_m")[1:])) < CONSTRAINT_TOL_M
    # a genuinely 3-D swing
    assert np.ptp(_col(rec, "theta_x_rad")) > math.radians(30)
    assert np.ptp(_col(rec, "theta_y_rad")) > math.radians(20)


# ------------------------------------------------------- moving pivot, second formulation


def _spherical_basis(a: float, b: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """u(a, b) = [sin a, cos a sin b, −cos a cos b] and its partial derivatives."""
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    u = np.array([sa, ca * sb, -ca * cb])
    u_a = np.array([ca, -sa * sb, sa * cb])
    u_b = np.array([0.0, ca * cb, ca * sb])
    return u, u_a, u_b


def test_moving_pivot_agrees_with_spherical_angle_formulation() -> None:
    """Regular 5° ship, air damping and a push: Cartesian + constraint vs spherical angles.

    The angles a, b (inertial) obey ä = u_a·f/H − ḃ² sin a cos a and
    b̈ = u_b·f/(H cos² a) + 2 ȧ ḃ tan a with f = F/m − Ë. Both use the same force routine
    (payload.applied_forces) and the same pivot motion (Kinematics); the integrators, state
    variables and constraint handling are independent.
    """
    H = 1.0
    rig = _rig(air_damping_n_s_m=1.5)
    sc = _scenario(
        duration_s=10.0,
        ship={"model": "regular", "amplitude_deg": 5.0, "period_s": 5.0},
        push={"start_s": 3.0, "duration_s": 0.3, "force_x_n": 30.0, "force_y_n": 60.0},
        initial={"theta_x_deg": 3.0, "theta_y_deg": -5.0},
    )
    plant = Plant(rig, sc, cables_attached=False)
    n = 10000
    _, states = _run(plant, n)
    kin, pp, cp = plant.kinematics, plant.payload_params, plant.cable_params
    command = np.zeros(3)
    work = np.empty(WORK_SIZE)
    s = np.zeros(N_STATE)

    def world(t: float) -> np.ndarray:
        return kin.chunk(t, 0, plant.dt).rows[0]

    def rhs(t: float, y: np.ndarray) -> list[float]:
        a, b, ad, bd = y
        row = world(t)
        u, u_a, u_b = _spherical_basis(a, b)
        s[0:3] = row[COL["Ex"] : COL["Ex"] + 3] + H * u
        s[3:6] = row[COL["Edx"] : COL["Edx"] + 3] + H * (u_a * ad + u_b * bd)
        applied_forces(row, s, command, pp, cp, work)
        f = work[0:3] / MASS - row[COL["Eddx"] : COL["Eddx"] + 3]
        add = (u_a @ f) / H - bd * bd * math.sin(a) * math.cos(a)
        bdd = (u_b @ f) / (H * math.cos(a) ** 2) + 2.0 * ad * bd * math.tan(a)
        return [ad, bd, add, bdd]

    # the push and the air drag really are in the force routine's output
    s[0:6] = states[0, 0:6]
    s[3:6] = [0.5, -0.3, 0.2]
    applied_forces(world(3.15), s, command, pp, cp, work)
    assert math.hypot(work[0], work[1]) > 60.0
    applied_forces(world(0.0), s, command, pp, cp, work)
    assert abs(work[0] + 1.5 * 0.5) < 1e-12

    # initial angles and rates from the plant's initial state
    row0 = world(0.0)
    r0 = states[0, 0:3] - row0[0:3]
    w0 = states[0, 3:6] - row0[3:6]
    u0 = r0 / np.linalg.norm(r0)
    a0, b0 = math.asin(u0[0]), math.atan2(u0[1], -u0[2])
    _, u_a, u_b = _spherical_basis(a0, b0)
    y = np.array([a0, b0, (u_a @ w0) / H, (u_b @ w0) / (H * math.cos(a0) ** 2)])

    # integrate piecewise so the push's kinks fall on segment ends
    t = np.arange(n + 1) * plant.dt
    angles = np.empty((n + 1, 2))
    for lo, hi in [(0, 3000), (3000, 3300), (3300, n)]:
        t_eval = np.clip(t[lo : hi + 1], t[lo], t[hi])
        sol = solve_ivp(
            rhs, (t[lo], t[hi]), y, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t_eval
        )
        assert sol.success
        angles[lo : hi + 1] = sol.y[0:2].T
        y = sol.y[:, -1]

    pivots = kin.chunk(0.0, n, plant.dt).rows[::2, COL["Ex"] : COL["Ex"] + 3]
    rel = states[:, 0:3] - pivots
    u = rel / np.linalg.norm(rel, axis=1)[:, None]
    a_plant = np.arcsin(u[:, 0])
    b_plant = np.arctan2(u[:, 1], -u[:, 2])
    assert np.ptp(a_plant) > 0.2 and np.ptp(b_plant) > 0.2  # a real swing, not a hanging mass
    assert np.max(np.abs(a_plant - angles[:, 0])) < FORMULATIONS_TOL_RAD
    assert np.max(np.abs(b_plant - angles[:, 1])) < FORMULATIONS_TOL_RAD


# ----------------------------------------------------------------- lifting-cable tension


def test_lift_tension_of_a_hanging_payload_is_its_weight() -> None:
    for mass in (20.0, 3.5):
        rig = _rig(mass_kg=mass)
        rec, _ = _run(Plant(rig, _scenario(duration_s=1.0), cables_attached=False), 1000)
        assert np.max(np.abs(_col(rec, "T_lift_N") - mass * G)) < 1e-9
        angles = rec[:, [TRUTH_INDEX["theta_x_rad"], TRUTH_INDEX["theta_y_rad"]]]
        assert np.max(np.abs(angles)) < 1e-12


def test_lift_tension_of_a_swing() -> None:
    """From rest at ψ0 from the vertical, T = m g (3 cos ψ − 2 cos ψ0) at every instant.

    So T stays in [m g cos ψ0, m g (3 − 2 cos ψ0)] (docs/model.md) and reaches both ends.
    """
    sc = _scenario(duration_s=6.0, initial={"theta_x_deg": 20.0, "theta_y_deg": 10.0})
    rec, _ = _run(Plant(Rig(), sc, cables_attached=False), 6000)
    tx, ty = _col(rec, "theta_x_rad"), _col(rec, "theta_y_rad")
    cos_psi = np.cos(tx) * np.cos(ty)  # still ship: deck angles are inertial
    cos_psi0 = math.cos(math.radians(20.0)) * math.cos(math.radians(10.0))
    tension = _col(rec, "T_lift_N")
    w = MASS * G
    assert np.max(np.abs(tension - w * (3.0 * cos_psi - 2.0 * cos_psi0))) < 1e-6
    low, high = w * cos_psi0, w * (3.0 - 2.0 * cos_psi0)
    assert np.min(tension) >= low - 1e-6
    assert np.max(tension) <= high + 1e-6
    assert np.min(tension) < low + 0.01 * w
    assert np.max(tension) > high - 0.01 * w


# ------------------------------------------------------------------------------- hoisting


def _cycloid(t: np.ndarray, start: float, duration: float, delta: float):
    tau = np.clip((t - start) / duration, 0.0, 1.0)
    inside = (t > start) & (t < start + duration)
    q = delta * (tau - np.sin(2 * np.pi * tau) / (2 * np.pi))
    qdd = np.where(inside, delta * 2 * np.pi * np.sin(2 * np.pi * tau) / duration**2, 0.0)
    return q, qdd


HOIST = [
    {"start_s": 0.5, "duration_s": 2.0, "delta": 0.3},
    {"start_s": 3.0, "duration_s": 1.5, "delta": -0.5},
]


def _expected_hoist(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h, hdd = np.full_like(t, 1.0), np.zeros_like(t)
    for move in HOIST:
        q, qdd = _cycloid(t, move["start_s"], move["duration_s"], move["delta"])
        h += q
        hdd += qdd
    return h, hdd


def test_hoisting_on_a_still_ship() -> None:
    """Lower 0.3 m then raise 0.5 m: H is cycloidal, the payload hangs plumb at H below E,
    and the lifting cable carries m (g − Ḧ)."""
    sc = _scenario(duration_s=5.0, crane_motion={"hoist": HOIST})
    rec, states = _run(Plant(Rig(), sc, cables_attached=False), 5000)
    t = _col(rec, "t_s")
    h, hdd = _expected_hoist(t)
    assert np.max(np.abs(_col(rec, "H_m") - h)) < 1e-12
    assert math.isclose(np.min(h), 0.8) and math.isclose(np.max(h), 1.3)
    assert np.max(np.abs(_col(rec, "constraint_m"))) < 1e-6
    assert np.max(np.abs(_col(rec, "T_lift_N") - MASS * (G - hdd))) < 1e-6
    angles = rec[:, [TRUTH_INDEX["theta_x_rad"], TRUTH_INDEX["theta_y_rad"]]]
    assert np.max(np.abs(angles)) < 1e-12
    # the inertial height follows: z = z_E − H
    ez = Rig().crane.base_height_m + Rig().crane.boom_length_m * math.sin(math.radians(60))
    assert np.max(np.abs(states[:, 2] - (ez - h))) < 1e-6


def test_hoisting_on_a_rolling_ship_keeps_the_constraint() -> None:
    sc = _scenario(
        duration_s=5.0,
        ship={"model": "regular", "amplitude_deg": 5.0, "period_s": 5.0, "ramp_s": 2.0},
        crane_motion={"hoist": HOIST},
    )
    rec, _ = _run(Plant(Rig(), sc, cables_attached=False), 5000)
    h, _ = _expected_hoist(_col(rec, "t_s"))
    assert np.max(np.abs(_col(rec, "H_m") - h)) < 1e-12
    assert np.max(np.abs(_col(rec, "constraint_m"))) < 1e-6
    assert np.ptp(_col(rec, "theta_y_rad")) > math.radians(1)  # the ship does excite a swing
