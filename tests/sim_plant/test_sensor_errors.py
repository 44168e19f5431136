"""Systematic sensor errors (``scenario.sensor_errors``: scale, bias, drift) in
sim_plant/sensors.py, alone and as the plant wires them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ppcdm_ctrl.model.config_loader import ConfigError, load_model
from ppcdm_ctrl.model.params import Rig, SensorSpec
from sim_plant.observe import TRUTH_INDEX
from sim_plant.plant import Plant
from sim_plant.scenario import Scenario, SensorError
from sim_plant.sensors import SampledSensor

DEG = 180.0 / math.pi
CLEAN = SensorSpec(noise_std=0.0, resolution=0.0, rate_hz=100.0, delay_s=0.0)


def _samples(errors: list[SensorError], truth, n: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Sample times and values of a clean 2-channel swing sensor fed truth(t) every 10 ms."""
    s = SampledSensor("swing_angle", 2, CLEAN, np.random.default_rng(0), errors=errors)
    t_out, v_out = [], []
    for k in range(n):
        t = 0.01 * k
        s.offer(t, truth(t))
        r = s.latest()
        assert r is not None
        t_out.append(r.t_sample_s)
        v_out.append(r.values)
    return np.array(t_out), np.array(v_out)


def test_bias_on_one_channel_only() -> None:
    err = SensorError(sensor="swing_angle", channels=["theta_x"], bias=0.5)
    _, v = _samples([err], lambda t: (math.sin(t), 2.0))
    _, ref = _samples([], lambda t: (math.sin(t), 2.0))
    assert v[:, 0] - ref[:, 0] == pytest.approx(0.5)
    assert v[:, 1] == pytest.approx(ref[:, 1])


def test_scale_and_drift_on_all_channels() -> None:
    err = SensorError(sensor="swing_angle", scale=1.05, drift_per_s=0.2)
    t, v = _samples([err], lambda t: (1.0, -3.0))
    assert v[:, 0] == pytest.approx(1.05 + 0.2 * t)
    assert v[:, 1] == pytest.approx(-3.15 + 0.2 * t)


def test_two_errors_on_a_channel_compose_in_order() -> None:
    """(k1 v + b1) then (k2 · + b2): k1 k2 v + k2 b1 + b2."""
    errs = [
        SensorError(sensor="swing_angle", scale=2.0, bias=1.0),
        SensorError(sensor="swing_angle", scale=3.0, bias=-0.5),
    ]
    _, v = _samples(errs, lambda t: (1.0, 0.0))
    assert v[:, 0] == pytest.approx(3.0 * (2.0 * 1.0 + 1.0) - 0.5)
    assert v[:, 1] == pytest.approx(3.0 * 1.0 - 0.5)


def test_an_error_of_another_sensor_is_ignored() -> None:
    err = SensorError(sensor="load_cell", bias=100.0)
    _, v = _samples([err], lambda t: (1.0, 2.0))
    assert v == pytest.approx(np.tile([1.0, 2.0], (len(v), 1)))


def test_an_unknown_channel_is_refused_naming_the_allowed_ones() -> None:
    doc = {"name": "x", "sensor_errors": [{"sensor": "load_cell", "channels": ["cable_4"]}]}
    with pytest.raises(ConfigError) as exc:
        load_model(Scenario, "bad.yaml", doc)
    text = str(exc.value)
    assert "bad.yaml" in text and "cable_4" in text and "cable_1, cable_2, cable_3, lift" in text


def test_the_plant_applies_a_load_cell_gain_and_a_swing_bias() -> None:
    """On the plant: load cells 5 % high on every channel, the swing sensor 0.5° off in x."""
    rig = Rig()
    quiet = rig.sensors.model_copy(
        update={
            "load_cell": rig.sensors.load_cell.model_copy(
                update={"noise_std": 0.0, "resolution": 0.0}
            ),
            "swing_angle": rig.sensors.swing_angle.model_copy(
                update={"noise_std": 0.0, "resolution": 0.0}
            ),
        }
    )
    rig = rig.model_copy(update={"sensors": quiet})
    sc = Scenario.model_validate(
        {
            "name": "errs",
            "duration_s": 1.0,
            "initial": {"theta_y_deg": 5.0},
            "sensor_errors": [
                {"sensor": "load_cell", "scale": 1.05},
                {"sensor": "swing_angle", "channels": ["theta_x"], "bias": 0.5},
            ],
        }
    )
    plant = Plant(rig, sc)
    for _ in range(200):
        plant.step()
    tr = plant.truth()
    lc = plant.sensors["load_cell"].latest()
    sw = plant.sensors["swing_angle"].latest()
    assert lc is not None and sw is not None
    # the delays are 1-2 ms: compare with the truth at the sample time, which the plant
    # shows a few steps back; the lifting cable changes slowly enough for 0.5 % here
    assert lc.values[3] == pytest.approx(1.05 * tr[TRUTH_INDEX["T_lift_N"]], rel=5e-3)
    assert sw.values[0] == pytest.approx(tr[TRUTH_INDEX["theta_x_rad"]] * DEG + 0.5, abs=1e-3)
    assert sw.values[1] == pytest.approx(tr[TRUTH_INDEX["theta_y_rad"]] * DEG, abs=0.05)
