"""Online payload mass: the vertical balance of the four load cells, low-passed and bounded,
frozen when it is not trusted; and the controller's use of it (laws, lift limit, assist, guard)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.cable_geometry import CableGeometry
from ppcdm_ctrl.control.mass_estimator import MassEstimate
from ppcdm_ctrl.model.config_loader import load_model
from ppcdm_ctrl.model.params import MassEstimator, Rig, load_rig

G = 9.81
DT = 0.005
RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")
EZ = (0.4, 0.3, 0.3)  # inertial vertical parts of the anti-swing cables' unit vectors


def geometry() -> CableGeometry:
    return CableGeometry(hold_point_m=(0.0, 1.0, 5.0), ez_inertial=EZ)


def snapshot(mass_kg: float, cables_n: tuple[float, float, float] = (20.0, 30.0, 10.0)):
    """A payload at rest straight below E, deck level: the lifting cable carries the rest."""
    snap = SensorSnapshot()
    snap.tension_n[:] = cables_n
    snap.lift_tension_n = mass_kg * G - sum(t * e for t, e in zip(cables_n, EZ, strict=True))
    snap.hoist_m = 1.5
    snap.roll_rad = snap.pitch_rad = 0.0
    snap.roll_rate_rad_s = snap.pitch_rate_rad_s = 0.0
    return snap


def run(est: MassEstimate, snap: SensorSnapshot, n: int, **kw) -> float:
    theta = kw.get("theta", (0.0, 0.0))
    rate = kw.get("rate", (0.0, 0.0))
    for _ in range(n):
        m = est.update(snap, geometry(), theta, rate, kw.get("roll_acc", 0.0), 0.0, DT)
    return m


def test_converges_to_the_vertical_balance() -> None:
    est = MassEstimate(MassEstimator(time_constant_s=1.0), 20.0, G)
    assert est.mass_kg == 20.0  # starts at the config's mass
    m = run(est, snapshot(13.0), round(10.0 / DT))  # ten time constants
    assert m == pytest.approx(13.0, rel=1e-3)
    assert est.frozen == 0


def test_low_pass_time_constant() -> None:
    est = MassEstimate(MassEstimator(time_constant_s=2.0), 20.0, G)
    m = run(est, snapshot(10.0), round(2.0 / DT))  # one time constant: 1 - 1/e of the step
    assert m == pytest.approx(20.0 - 10.0 * (1 - math.exp(-1.0)), rel=0.01)


def test_swing_centripetal_acceleration_is_taken_out() -> None:
    """A swinging payload pulls harder on the lifting cable, m H θ'²: not more mass."""
    rate = (0.4, 0.0)
    snap = snapshot(15.0)
    snap.lift_tension_n += 15.0 * 1.5 * rate[0] ** 2
    est = MassEstimate(MassEstimator(time_constant_s=0.5), 15.0, G)
    assert run(est, snap, 2000, rate=rate) == pytest.approx(15.0, rel=1e-3)


def test_bounded_to_the_configured_fractions() -> None:
    cfg = MassEstimator(min_fraction=0.5, max_fraction=1.5, time_constant_s=0.2)
    assert run(MassEstimate(cfg, 20.0, G), snapshot(80.0), 2000) == pytest.approx(30.0)
    assert run(MassEstimate(cfg, 20.0, G), snapshot(2.0), 2000) == pytest.approx(10.0)


@pytest.mark.parametrize(
    "why",
    ["nan_lift", "nan_cable", "nan_hoist", "fast_swing", "deck_acc", "hoist_step", "slack_lift"],
)
def test_not_trusted_holds_the_estimate(why: str) -> None:
    cfg = MassEstimator(max_accel_m_s2=0.5, max_rate_deg_s=20.0)
    est = MassEstimate(cfg, 20.0, G)
    run(est, snapshot(20.0), 10)  # warm: the hoist derivatives have a previous sample
    snap, kw = snapshot(12.0), {}
    if why == "nan_lift":
        snap.lift_tension_n = math.nan
    elif why == "nan_cable":
        snap.tension_n[1] = math.inf
    elif why == "nan_hoist":
        snap.hoist_m = math.nan
    elif why == "fast_swing":
        kw["rate"] = (0.0, math.radians(25.0))
    elif why == "deck_acc":
        kw["roll_acc"] = 1.0  # 1 rad/s² at 1 m across the roll axis: 1 m/s² vertical
    elif why == "slack_lift":
        snap.lift_tension_n = -5.0
        snap.tension_n[:] = (0.0, 0.0, 0.0)
    before = est.mass_kg
    if why == "hoist_step":
        snap.hoist_m = 1.6  # 10 cm in one tick: the hoist accelerates
        m = est.update(snap, geometry(), (0.0, 0.0), (0.0, 0.0), 0.0, 0.0, DT)
    else:
        m = run(est, snap, 1, **kw)
    assert m == before and est.frozen == 1


def test_the_controller_uses_the_estimate_where_it_uses_the_mass() -> None:
    """A short closed loop on a payload 0.6 x the config's: the laws, the lift limit, the assist
    and the slack guard all work with the estimate; switched off, with the config's mass."""
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.scenario import load_scenario

    sc = load_scenario("table4-5deg").model_copy(update={"duration_s": 8.0})
    doc = RIG.model_dump()
    doc["payload"]["mass_kg"] *= 0.6
    plant = load_model(Rig, "0.6 x mass", doc)
    ctl = run_closed_loop(RIG, sc, "hold", plant_rig=plant).controller
    true_w = plant.weight_n
    assert ctl.mass.mass_kg == pytest.approx(plant.payload.mass_kg, rel=0.03)
    assert ctl._law_in.mass_kg == ctl.mass.mass_kg
    lim = ctl.cfg.limits
    assert ctl.alloc_limits.lift_max_n == pytest.approx(lim.lift_fraction * true_w, rel=0.04)
    assert ctl.assist.weight_n == ctl.guard.weight_n == pytest.approx(true_w, rel=0.04)

    doc = RIG.model_dump()
    doc["controller"]["estimator"]["mass"]["enabled"] = False
    off = run_closed_loop(load_model(Rig, "mass off", doc), sc, "hold", plant_rig=plant)
    assert off.controller._law_in.mass_kg == RIG.payload.mass_kg
    assert off.controller.assist.weight_n == RIG.weight_n
