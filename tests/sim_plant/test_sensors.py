"""Sensors (sim_plant/sensors.py): noise, quantisation, sample rate, transport delay, faults and
determinism, alone and as the plant wires them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ppcdm_ctrl.model.params import Rig, SensorSpec
from sim_plant.observe import TRUTH_INDEX
from sim_plant.plant import Plant
from sim_plant.scenario import Fault, Scenario
from sim_plant.sensors import SampledSensor

DT = 1e-3
DEG = 180.0 / math.pi


def _scenario(**fields) -> Scenario:
    return Scenario.model_validate({"name": "test", "duration_s": 5.0, **fields})


def _feed(sensor: SampledSensor, truth, n_steps: int) -> list[tuple[float, float, tuple]]:
    """Offer truth(t) at t = k·DT; return (t_now, t_sample, values) of each new reading."""
    out: list[tuple[float, float, tuple]] = []
    last = None
    for k in range(n_steps + 1):
        t = k * DT
        sensor.offer(t, truth(t))
        r = sensor.latest()
        if r is not None and r.t_sample_s != last:
            out.append((t, r.t_sample_s, r.values))
            last = r.t_sample_s
    return out


def _plant_readings(plant: Plant, name: str, n_steps: int) -> list[tuple[float, float, tuple]]:
    """New readings of one plant sensor (and the plant time they arrived) over *n_steps*."""
    out: list[tuple[float, float, tuple]] = []
    last = None
    for k in range(n_steps + 1):
        if k:
            plant.step()
        r = plant.sensors[name].latest()
        if r is not None and r.t_sample_s != last:
            out.append((plant.t, r.t_sample_s, r.values))
            last = r.t_sample_s
    return out


def _values(readings) -> np.ndarray:
    return np.array([r[2] for r in readings])


def _times(readings) -> np.ndarray:
    return np.array([r[1] for r in readings])


# ------------------------------------------------------------------ a sensor on its own


def test_noise_is_white_gaussian_with_the_datasheet_sigma() -> None:
    spec = SensorSpec(noise_std=0.05, resolution=0.0, rate_hz=1000.0, delay_s=0.0)
    sensor = SampledSensor("swing_angle", 2, spec, np.random.default_rng(3))
    truth = (1.25, -0.5)
    err = _values(_feed(sensor, lambda t: truth, 40000)) - np.array(truth)
    assert len(err) > 39990
    std = err.std(axis=0)
    assert np.all(np.abs(std / 0.05 - 1.0) < 0.02)  # 1σ of the estimate: 0.35 %
    assert np.all(np.abs(err.mean(axis=0)) < 4 * 0.05 / math.sqrt(len(err)))
    # white and independent: no lag-1 or cross-channel correlation
    assert abs(np.corrcoef(err[1:, 0], err[:-1, 0])[0, 1]) < 0.02
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 0.02
    # Gaussian: about 4.55 % beyond 2σ
    beyond = np.mean(np.abs(err) > 2 * 0.05)
    assert abs(beyond - 0.0455) < 0.005


def test_quantisation_rounds_to_the_nearest_step() -> None:
    q = 0.05
    spec = SensorSpec(noise_std=0.0, resolution=q, rate_hz=1000.0, delay_s=0.0)
    sensor = SampledSensor("load_cell", 1, spec, np.random.default_rng(0))
    readings = _feed(sensor, lambda t: (-1.0 + 0.7 * t,), 3000)
    v = _values(readings)[:, 0]
    truth = -1.0 + 0.7 * _times(readings)
    steps = v / q
    assert np.max(np.abs(steps - np.round(steps))) < 1e-9
    assert np.max(np.abs(v - truth)) <= q / 2 + 1e-12
    assert len(np.unique(np.round(steps))) == 43  # -1.0 .. 1.1 in steps of 0.05
    # noise and quantisation: σ² + q²/12
    spec = SensorSpec(noise_std=0.3, resolution=q, rate_hz=1000.0, delay_s=0.0)
    sensor = SampledSensor("load_cell", 1, spec, np.random.default_rng(1))
    err = _values(_feed(sensor, lambda t: (196.2,), 40000))[:, 0] - 196.2
    assert abs(err.std() / math.sqrt(0.3**2 + q**2 / 12) - 1.0) < 0.02


@pytest.mark.parametrize("rate_hz", [1000.0, 500.0, 200.0, 100.0, 300.0, 75.0])
def test_sample_rate(rate_hz: float) -> None:
    spec = SensorSpec(noise_std=0.0, resolution=0.0, rate_hz=rate_hz, delay_s=0.0)
    sensor = SampledSensor("crane_encoder", 1, spec, np.random.default_rng(0))
    times = _times(_feed(sensor, lambda t: (t,), 3000))
    in_first_second = times[times < 1.0 - 1e-9]
    assert abs(len(in_first_second) - rate_hz) <= 1
    # sample k is taken at the first physics step at or after k / rate: no drift, no skips
    k = np.arange(len(times))
    expected = np.ceil(k / rate_hz / DT - 1e-6) * DT
    assert np.allclose(times, expected, rtol=0, atol=1e-9)
    assert times[-1] > 3.0 - 1.0 / rate_hz - DT


def test_sample_schedule_does_not_drift_over_a_long_run() -> None:
    spec = SensorSpec(noise_std=0.0, resolution=0.0, rate_hz=1000.0, delay_s=0.0)
    sensor = SampledSensor("winch_encoder", 1, spec, np.random.default_rng(0))
    n = 20000
    for k in range(n + 1):
        sensor.offer(k * DT, (0.0,))
    assert sensor.samples_taken == n + 1


def test_delay_is_a_pure_transport_delay() -> None:
    spec = SensorSpec(noise_std=0.0, resolution=0.0, rate_hz=100.0, delay_s=0.013)
    sensor = SampledSensor("ship_motion", 1, spec, np.random.default_rng(0))
    readings = _feed(sensor, lambda t: (math.sin(3 * t),), 1000)
    for t_now, t_sample, values in readings:
        assert t_now - t_sample == pytest.approx(0.013, abs=1e-9)
        assert values[0] == math.sin(3 * t_sample)  # the value of when it was taken
    assert readings[0][1] == 0.0


# ----------------------------------------------------------------- as the plant wires them


def test_plant_sensor_rates_and_delays() -> None:
    rig = Rig()
    plant = Plant(rig, _scenario(initial={"theta_y_deg": 5.0}), cables_attached=False)
    specs = {
        "swing_angle": rig.sensors.swing_angle,
        "load_cell": rig.sensors.load_cell,
        "ship_motion": rig.sensors.ship_motion,
        "crane_encoder": rig.sensors.crane_encoder,
    }
    seen: dict[str, list[tuple[float, float]]] = {name: [] for name in plant.sensors}
    last: dict[str, float | None] = dict.fromkeys(plant.sensors)
    for k in range(1101):
        if k:
            plant.step()
        for name, sensor in plant.sensors.items():
            r = sensor.latest()
            if r is not None and r.t_sample_s != last[name]:
                seen[name].append((plant.t, r.t_sample_s))
                last[name] = r.t_sample_s
    for name, spec in specs.items():
        arr = np.array(seen[name])
        assert np.count_nonzero(arr[:, 1] < 1.0 - 1e-9) == round(spec.rate_hz), name
        assert np.allclose(arr[:, 0] - arr[:, 1], spec.delay_s, atol=1e-9), name
    winch = np.array(seen["winch_encoder"])
    assert np.count_nonzero(winch[:, 1] < 1.0 - 1e-9) == round(rig.sensors.winch_encoder_rate_hz)


def test_plant_readings_are_the_truth_at_the_sample_time() -> None:
    """With noise and quantisation off, a delayed swing-angle reading is the true angle (deg) of
    its sample time; the load cells read the cable and lifting-cable tensions."""
    exact = {"noise_std": 0.0, "resolution": 0.0}
    rig = Rig.model_validate(
        {
            "sensors": {
                "swing_angle": {**exact, "rate_hz": 200.0, "delay_s": 0.002},
                "load_cell": {**exact, "rate_hz": 500.0, "delay_s": 0.001},
            }
        }
    )
    plant = Plant(rig, _scenario(initial={"theta_x_deg": 4.0, "theta_y_deg": 7.0}))
    truth_at: dict[float, np.ndarray] = {}
    angles, loads = [], []
    last_a = last_l = None
    for k in range(1001):
        if k:
            plant.step()
        truth_at[round(plant.t, 9)] = plant.truth().copy()
        a, lc = plant.sensors["swing_angle"].latest(), plant.sensors["load_cell"].latest()
        if a is not None and a.t_sample_s != last_a:
            angles.append(a)
            last_a = a.t_sample_s
        if lc is not None and lc.t_sample_s != last_l:
            loads.append(lc)
            last_l = lc.t_sample_s
    ix = TRUTH_INDEX
    for r in angles:
        tr = truth_at[round(r.t_sample_s, 9)]
        assert r.values == pytest.approx(
            (tr[ix["theta_x_rad"]] * DEG, tr[ix["theta_y_rad"]] * DEG), abs=1e-12
        )
    for r in loads:
        tr = truth_at[round(r.t_sample_s, 9)]
        cols = [ix["T1_N"], ix["T2_N"], ix["T3_N"], ix["T_lift_N"]]
        assert r.values == pytest.approx(tuple(tr[cols]), abs=1e-12)
    assert np.ptp([r.values[1] for r in angles]) > 5.0


# -------------------------------------------------------------------------------- faults


def _fault_twins(fault: dict, n_steps: int = 1500):
    """Swing-angle readings of the same run without and with *fault* (same seed)."""
    base = {"initial": {"theta_y_deg": 5.0}}
    clean = Plant(Rig(), _scenario(**base), cables_attached=False)
    faulty = Plant(Rig(), _scenario(**base, faults=[fault]), cables_attached=False)
    return (
        _plant_readings(clean, "swing_angle", n_steps),
        _plant_readings(faulty, "swing_angle", n_steps),
    )


def test_fault_dropout() -> None:
    start, duration = 0.5, 0.2
    fault = {"sensor": "swing_angle", "kind": "dropout", "start_s": start, "duration_s": duration}
    clean, faulty = _fault_twins(fault)
    ts = _times(faulty)
    assert not np.any((ts >= start - 1e-9) & (ts < start + duration - 1e-9))
    before = ts[ts < start]
    assert before[-1] == pytest.approx(start - 0.005)
    after = ts[ts >= start + duration - 1e-9]
    assert after[0] == pytest.approx(start + duration)  # resumes at once, on the 200 Hz grid
    assert np.allclose(np.diff(after), 0.005)
    assert len(ts) == len(clean) - round(duration * 200)
    # before the dropout the readings are those of the healthy sensor
    n_before = len(before)
    assert [r[2] for r in faulty[:n_before]] == [r[2] for r in clean[:n_before]]
    # and the plant time stays ahead: the latest reading just grows stale during the window
    arrivals = np.array([r[0] for r in faulty])
    assert np.max(np.diff(arrivals)) == pytest.approx(duration + 0.005)


def test_fault_freeze() -> None:
    start, duration = 0.5, 0.2
    fault = {"sensor": "swing_angle", "kind": "freeze", "start_s": start, "duration_s": duration}
    clean, faulty = _fault_twins(fault)
    assert len(faulty) == len(clean)
    ts = _times(faulty)
    assert np.array_equal(ts, _times(clean))  # fresh timestamps throughout
    window = (ts >= start - 1e-9) & (ts < start + duration - 1e-9)
    assert np.count_nonzero(window) == round(duration * 200)
    v_f, v_c = _values(faulty), _values(clean)
    frozen = v_f[window]
    last_good = v_f[np.nonzero(window)[0][0] - 1]
    assert np.all(frozen == last_good)
    # the healthy sensor did change meanwhile (the payload swings through 5° here)
    assert np.ptp(v_c[window][:, 1]) > 1.0
    assert np.array_equal(v_f[~window], v_c[~window])


def test_fault_spike() -> None:
    fault = {"sensor": "swing_angle", "kind": "spike", "start_s": 0.5, "magnitude": 3.0}
    clean, faulty = _fault_twins(fault)
    assert np.array_equal(_times(faulty), _times(clean))
    diff = _values(faulty) - _values(clean)
    hit = np.nonzero(np.any(diff != 0.0, axis=1))[0]
    assert len(hit) == 1
    assert _times(faulty)[hit[0]] == pytest.approx(0.5)  # the first sample at or after start
    assert np.allclose(diff[hit[0]], 3.0, atol=1e-12)


def test_fault_on_another_sensor_leaves_this_one_alone() -> None:
    fault = {"sensor": "load_cell", "kind": "dropout", "start_s": 0.2, "duration_s": 1.0}
    clean, faulty = _fault_twins(fault, n_steps=800)
    assert [r[1:] for r in clean] == [r[1:] for r in faulty]


def test_fault_model_of_sampled_sensor_directly() -> None:
    """The same fault rules on a bare sensor: a dropout drops exactly the samples in the window."""
    spec = SensorSpec(noise_std=0.0, resolution=0.0, rate_hz=100.0, delay_s=0.0)
    faults = [Fault(sensor="ship_motion", kind="dropout", start_s=0.3, duration_s=0.1)]
    sensor = SampledSensor("ship_motion", 1, spec, np.random.default_rng(0), faults)
    ts = _times(_feed(sensor, lambda t: (t,), 1000))
    expected = [k / 100 for k in range(101) if not 0.3 - 1e-9 <= k / 100 < 0.4 - 1e-9]
    assert np.allclose(ts, expected)


# --------------------------------------------------------------------------- determinism


def _noise_run(seed: int) -> list[tuple[float, float, tuple]]:
    plant = Plant(Rig(), _scenario(seed=seed), cables_attached=False)
    return _plant_readings(plant, "swing_angle", 600) + _plant_readings(plant, "load_cell", 200)


def test_same_seed_same_readings_other_seed_other_noise() -> None:
    a, b, c = _noise_run(1), _noise_run(1), _noise_run(2)
    assert a == b
    assert [r[1] for r in a] == [r[1] for r in c]  # same sample times
    va, vc = _values(a[:100]), _values(c[:100])
    # the still ship's truth is identical (0°), so the difference is all noise
    assert np.mean(va != vc) > 0.5
    assert abs(np.std(va - vc) / (math.sqrt(2) * 0.05) - 1) < 0.25
