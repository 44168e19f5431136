"""The deck-driven pendulum's drive: w2 = T_lift/(m H), b = (cable force/m - deck term)/H; none
when an input is missing; and the controller switching the estimator's model on it."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.cable_geometry import CableGeometry
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.swing_drive import SwingDrive
from ppcdm_ctrl.model.config_loader import load_model
from ppcdm_ctrl.model.params import Rig, load_rig

G = 9.81
RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")
A = ((0.5, -0.3, 0.1), (0.2, 0.4, -0.6))  # x_S, y_S parts of the cables' unit vectors


def geometry() -> CableGeometry:
    return CableGeometry(hold_point_m=(0.0, 1.2, 7.0), a_matrix=A)


def snapshot(roll: float = 0.0, pitch: float = 0.0) -> SensorSnapshot:
    s = SensorSnapshot()
    s.tension_n[:] = (30.0, 20.0, 10.0)
    s.lift_tension_n, s.hoist_m = 150.0, 1.5
    s.roll_rad, s.pitch_rad, s.roll_rate_rad_s, s.pitch_rate_rad_s = roll, pitch, 0.0, 0.0
    return s


def test_drive_of_the_cable_forces_on_a_still_deck() -> None:
    d = SwingDrive(G).update(snapshot(), geometry(), 20.0, 0.005)
    assert d is not None
    m_h = 20.0 * 1.5
    fx = 30.0 * 0.5 - 20.0 * 0.3 + 10.0 * 0.1
    fy = 30.0 * 0.2 + 20.0 * 0.4 - 10.0 * 0.6
    assert d == pytest.approx((150.0 / m_h, fx / m_h, 150.0 / m_h, fy / m_h), abs=1e-12)


def test_a_tilted_deck_drives_the_swing_downhill() -> None:
    """Rolled by φ (still), gravity along the deck gives θy'' = -g sin φ / H; pitched by θp,
    θx'' = +g sin θp / H (the deck's x axis tilts down at its front)."""
    drive = SwingDrive(G)
    free = drive.update(snapshot(), geometry(), 20.0, 0.005)
    rolled = SwingDrive(G).update(snapshot(roll=0.1), geometry(), 20.0, 0.005)
    pitched = SwingDrive(G).update(snapshot(pitch=0.1), geometry(), 20.0, 0.005)
    assert free is not None and rolled is not None and pitched is not None
    assert rolled[3] - free[3] == pytest.approx(-G * math.sin(0.1) / 1.5, rel=1e-9)
    assert rolled[1] == pytest.approx(free[1], abs=1e-12)
    assert pitched[1] - free[1] == pytest.approx(G * math.sin(0.1) / 1.5, rel=1e-9)


@pytest.mark.parametrize("why", ["geometry", "lift", "slack", "hoist", "cable", "roll", "rate"])
def test_no_drive_without_an_input(why: str) -> None:
    s, geo = snapshot(), geometry()
    if why == "geometry":
        geo = None
    elif why == "lift":
        s.lift_tension_n = math.nan
    elif why == "slack":
        s.lift_tension_n = 0.0
    elif why == "hoist":
        s.hoist_m = 0.01
    elif why == "cable":
        s.tension_n[2] = math.nan
    elif why == "roll":
        s.roll_rad = math.nan
    else:
        s.pitch_rate_rad_s = math.nan
    drive = SwingDrive(G)
    assert drive.update(s, geo, 20.0, 0.005) is None
    assert drive.unavailable == 1


def _rig(model: str) -> Rig:
    doc = RIG.model_dump()
    doc["controller"]["estimator"]["model"] = model
    return load_model(Rig, f"model {model}", doc)


def test_the_controller_predicts_with_the_configured_model() -> None:
    """A short closed loop: deck_pendulum feeds the drive every ACTIVE tick (after the first),
    constant_velocity never; the process noise is the model's own."""
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.scenario import load_scenario

    sc = load_scenario("table4-5deg").model_copy(update={"duration_s": 2.0})
    cv = run_closed_loop(_rig("constant_velocity"), sc, "hold").controller
    dp = run_closed_loop(_rig("deck_pendulum"), sc, "hold").controller
    e = RIG.controller.estimator
    assert cv.swing_drive.unavailable == 0  # never asked
    ticks = round(2.0 * RIG.controller.rate_hz) + 1
    assert dp.swing_drive.unavailable < 0.05 * ticks  # start-up only, before the first geometry
    deg2 = (math.pi / 180) ** 2
    assert cv.estimator.config.q_accel_rad2_s3 == pytest.approx(e.q_accel_deg2_s3 * deg2)
    assert dp.estimator.config.q_accel_rad2_s3 == pytest.approx(e.pendulum_q_accel_deg2_s3 * deg2)
    assert cv.supervisor.state.name == dp.supervisor.state.name == "ACTIVE"


def test_apply_tuning_switches_the_model_and_the_mass() -> None:
    ctl = Controller(RIG, "hold")
    ctl.mass.mass_kg = ctl._law_in.mass_kg = 12.0
    doc = RIG.model_dump()
    doc["controller"]["estimator"]["model"] = "deck_pendulum"
    doc["controller"]["estimator"]["mass"]["enabled"] = False
    new = load_model(Rig, "retuned", doc).controller
    ctl.apply_tuning(new)
    deg2 = (math.pi / 180) ** 2
    assert ctl.estimator.config.q_accel_rad2_s3 == pytest.approx(
        new.estimator.pendulum_q_accel_deg2_s3 * deg2
    )
    assert ctl._law_in.mass_kg == RIG.payload.mass_kg  # off: back to the config's mass
    assert ctl.assist.weight_n == RIG.weight_n


def test_the_disturbance_state_is_the_configs_in_rad_and_follows_a_retune() -> None:
    doc = RIG.model_dump()
    doc["controller"]["estimator"]["model"] = "deck_pendulum"
    doc["controller"]["estimator"]["pendulum_disturbance_q_deg2_s5"] = 3.0e5
    rig = load_model(Rig, "disturbance", doc)
    ctl = Controller(rig, "mpc")
    deg2 = (math.pi / 180) ** 2
    assert ctl.estimator.config.disturbance_q_rad2_s5 == pytest.approx(3.0e5 * deg2)
    doc["controller"]["estimator"]["model"] = "constant_velocity"
    doc["controller"]["estimator"]["pendulum_disturbance_q_deg2_s5"] = 0.0
    ctl.apply_tuning(load_model(Rig, "off", doc).controller)
    assert ctl.estimator.config.disturbance_q_rad2_s5 == 0.0


def test_a_disturbance_state_without_the_pendulum_model_is_refused() -> None:
    from ppcdm_ctrl.model.config_loader import ConfigError

    doc = RIG.model_dump()
    doc["controller"]["estimator"]["model"] = "constant_velocity"
    doc["controller"]["estimator"]["pendulum_disturbance_q_deg2_s5"] = 1.0
    with pytest.raises(ConfigError, match=r"pendulum_disturbance_q_deg2_s5.*deck_pendulum"):
        load_model(Rig, "bad", doc)


def test_the_shipped_mpc_overlay_is_the_validated_setting() -> None:
    """config/mpc.yaml: rig.yaml with mpc, the deck-driven estimator with its disturbance
    state and no latency compensation (docs/control.md); nothing else differs."""
    from ppcdm_ctrl.model.reload_rules import changed_keys

    path = Path(__file__).resolve().parents[3] / "config" / "mpc.yaml"
    mpc = load_rig(path)
    assert mpc.controller.law == "mpc"
    e = mpc.controller.estimator
    assert (e.model, e.pendulum_disturbance_q_deg2_s5) == ("deck_pendulum", 3.0e5)
    assert mpc.controller.mpc.latency_s == 0.0
    assert sorted(changed_keys(RIG.model_dump(), mpc.model_dump())) == [
        "controller.estimator.model",
        "controller.estimator.pendulum_disturbance_q_deg2_s5",
        "controller.law",
        "controller.mpc.latency_s",
    ]
