"""Swing-rate estimate against the plant's true rates, beside a low-passed finite difference.

The angle samples are the rig's own sensor model (``plant.sensors["swing_angle"]``: the
configured noise, quantisation, rate and transport delay), read every control period as the
controller reads them; a sample is folded in once, when it is new (``Controller._estimate``).
Estimators:

* ``SwingEstimator`` with the rig's configuration (deg -> rad as ``Controller.__init__``), and
  the same with q scaled by ``--q-scales`` (the smoothing / lag trade-off);
* ``FiniteDifferenceRate`` at the cutoffs ``--cutoffs`` (Hz), plus an unfiltered difference.

Errors are RMS over the run after the first ``--settle`` seconds, in deg/s, per axis, against
the plant's true ``theta_x_rate_rad_s`` / ``theta_y_rate_rad_s`` at two instants: the time the
newest folded sample was taken (what the estimators estimate) and the tick time (what the law
acts on: adds the sensor delay and the sample age).

Sources: open loop (cables detached) for ``--open`` scenarios, and the closed loop with
``--closed-law`` for ``--closed`` scenarios (snapshots recorded by ``bench_tick``).

The process models (``controller.estimator.model``), in the same run: the closed loop's recorded
snapshots are replayed through a whole ``Controller`` once per model (the deck-driven model
needs the controller's cable geometry, load cells and ship sensor), on the same plant trajectory.
Per model: the **lag** (the shift τ of the true rate, in physics steps up to ±150 ms, that
minimises the RMS of estimate(t) - true(t - τ) at the ticks) and the RMS error at the tick
time, in deg/s and as % of the true rate's RMS; the last column is its ratio to the
constant-velocity model's.

Run: .venv/bin/python benchmarks/bench_rate_estimate.py [--open table4-5deg,sea-state-2]
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass

import numpy as np
from bench_tick import copy_snapshot, record_closed_loop

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.controller import MAX_DT_S, Controller
from ppcdm_ctrl.control.estimator import EstimatorConfig, FiniteDifferenceRate, SwingEstimator
from ppcdm_ctrl.model.config_loader import load_model
from ppcdm_ctrl.model.params import Rig, load_rig
from sim_plant.backend import DirectPlantBackend
from sim_plant.observe import TRUTH_INDEX
from sim_plant.plant import Plant
from sim_plant.scenario import Scenario, load_scenario

RIG_FILE = os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml")
DEG = 180.0 / math.pi


@dataclass
class Samples:
    """Per tick: tick time, sample time of the newest reading (nan before one), the reading
    (rad) when new this tick (nan otherwise), and the true rates (rad/s) every physics step."""

    label: str
    t_tick: np.ndarray
    t_sample: np.ndarray
    z_new: np.ndarray  # (n, 2)
    dt_s: float  # physics step of the truth arrays
    true_rate: np.ndarray  # (n_steps + 1, 2)


def open_loop(rig: Rig, sc: Scenario) -> Samples:
    plant = Plant(rig, sc, cables_attached=False)
    n_steps = round(sc.duration_s / sc.physics_dt_s)
    every = round(1.0 / (rig.controller.rate_hz * sc.physics_dt_s))
    ix, iy = TRUTH_INDEX["theta_x_rate_rad_s"], TRUTH_INDEX["theta_y_rate_rad_s"]
    truth = np.empty((n_steps + 1, 2))
    t_tick, t_sample, z_new = [], [], []
    last = math.nan
    sensor = plant.sensors["swing_angle"]
    for i in range(n_steps + 1):
        if i:
            plant.step()
        tr = plant.truth()
        truth[i, 0], truth[i, 1] = tr[ix], tr[iy]
        if i % every:
            continue
        r = sensor.latest()
        t_tick.append(plant.t)
        if r is None:
            t_sample.append(math.nan)
            z_new.append((math.nan, math.nan))
            continue
        t_sample.append(r.t_sample_s)
        if r.t_sample_s != last:
            last = r.t_sample_s
            z_new.append((r.values[0] / DEG, r.values[1] / DEG))
        else:
            z_new.append((math.nan, math.nan))
    return Samples(
        f"{sc.name}, open loop",
        np.array(t_tick),
        np.array(t_sample),
        np.array(z_new),
        sc.physics_dt_s,
        truth,
    )


def closed_loop(rig: Rig, sc: Scenario, law: str) -> Samples:
    rec = record_closed_loop(rig, sc, law)
    ix, iy = TRUTH_INDEX["theta_x_rate_rad_s"], TRUTH_INDEX["theta_y_rate_rad_s"]
    t_sample, z_new = [], []
    last = math.nan
    for s in rec.snaps:
        t_sample.append(s.swing_t_s)
        if s.swing_t_s != last and math.isfinite(s.swing_t_s):
            last = s.swing_t_s
            z_new.append((s.theta_x_rad, s.theta_y_rad))
        else:
            z_new.append((math.nan, math.nan))
    return Samples(
        f"{sc.name}, closed loop ({law})",
        np.array(rec.times),
        np.array(t_sample),
        np.array(z_new),
        sc.physics_dt_s,
        rec.truth[:, [ix, iy]].copy(),
    )


def estimate(est, s: Samples) -> np.ndarray:
    """Rates (rad/s) per tick from an estimator fed as the controller feeds its own."""
    out = np.empty((s.t_tick.size, 2))
    prev = s.t_tick[0] - (s.t_tick[1] - s.t_tick[0])
    for i, (t, z) in enumerate(zip(s.t_tick, s.z_new, strict=True)):
        zx = float(z[0]) if math.isfinite(z[0]) else None
        zy = float(z[1]) if math.isfinite(z[1]) else None
        v = est.step(float(t - prev), zx, zy)
        prev = t
        out[i, 0], out[i, 1] = v.rate_x_rad_s, v.rate_y_rad_s
    return out


def truth_at(s: Samples, t: np.ndarray) -> np.ndarray:
    k = np.clip(np.round(t / s.dt_s).astype(int), 0, s.true_rate.shape[0] - 1)
    return s.true_rate[k]


def rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(a**2, axis=0))


def report(rig: Rig, s: Samples, q_scales: list[float], cutoffs: list[float], settle: float):
    c = rig.controller.estimator
    sigma = math.radians(c.sigma_meas_deg)
    q0 = c.q_accel_deg2_s3 * (math.pi / 180) ** 2
    keep = (s.t_tick >= settle) & np.isfinite(s.t_sample)
    ref_sample = truth_at(s, s.t_sample[keep])
    ref_tick = truth_at(s, s.t_tick[keep])
    scale = rms(ref_sample) * DEG
    n_new = int(np.count_nonzero(np.isfinite(s.z_new[:, 0])))
    print(
        f"\n{s.label}: {s.t_tick.size} ticks, {n_new} new samples, true rate RMS x "
        f"{scale[0]:.2f}, y {scale[1]:.2f} deg/s, peak |rate| "
        f"{np.max(np.abs(ref_sample[:, 0])) * DEG:.1f} / "
        f"{np.max(np.abs(ref_sample[:, 1])) * DEG:.1f} deg/s"
    )
    print(
        f"  {'estimator':42s} {'RMS err @sample x':>18s} {'y':>7s} {'@tick x':>9s} {'y':>7s}"
        f" {'vs KF cfg':>10s}   deg/s; 'vs KF cfg' = |err @sample| / the config Kalman's"
    )
    makers = []
    for f in q_scales:
        cfg = EstimatorConfig(
            sigma_meas_rad=sigma,
            q_accel_rad2_s3=f * q0,
            gate_sigma=c.gate_sigma,
            max_dt_s=MAX_DT_S,
        )
        tag = " (config)" if f == 1.0 else ""
        makers.append(
            (
                f"Kalman, q = {f * c.q_accel_deg2_s3:g} deg^2/s^3{tag}",
                lambda cfg=cfg: SwingEstimator(cfg),
            )
        )
    for fc in cutoffs:
        makers.append(
            (f"finite difference, low-pass {fc:g} Hz", lambda fc=fc: FiniteDifferenceRate(fc))
        )
    makers.append(("finite difference, unfiltered", lambda: FiniteDifferenceRate(1e9)))
    errors = []
    for label, make in makers:
        rate = estimate(make(), s)[keep]
        errors.append((label, rms(rate - ref_sample) * DEG, rms(rate - ref_tick) * DEG))
    base = next((float(np.hypot(*e)) for lab, e, _ in errors if lab.endswith("(config)")), math.nan)
    for label, e_s, e_t in errors:
        ratio = float(np.hypot(*e_s)) / base
        print(
            f"  {label:42s} {e_s[0]:18.3f} {e_s[1]:7.3f} {e_t[0]:9.3f} {e_t[1]:7.3f} {ratio:10.2f}"
        )


# "deck_pendulum+dist": the deck-driven model with config/mpc.yaml's disturbance state
MODELS = ("constant_velocity", "deck_pendulum", "deck_pendulum+dist")
MPC_FILE = os.path.join(os.path.dirname(RIG_FILE), "mpc.yaml")
MAX_LAG_S = 0.15


def with_model(rig: Rig, model: str, mass: bool) -> Rig:
    """*rig* with ``controller.estimator.model`` (and, for ``+dist``, the disturbance state of
    config/mpc.yaml) and ``.mass.enabled`` set."""
    doc = rig.model_dump()
    name, _, dist = model.partition("+")
    doc["controller"]["estimator"]["model"] = name
    if dist:
        q_d = load_rig(MPC_FILE).controller.estimator.pendulum_disturbance_q_deg2_s5
        doc["controller"]["estimator"]["pendulum_disturbance_q_deg2_s5"] = q_d
    doc["controller"]["estimator"]["mass"]["enabled"] = mass
    return load_model(Rig, f"{RIG_FILE} (estimator.model {model})", doc)


def replay_rates(rig: Rig, sc: Scenario, law: str, rec) -> tuple[np.ndarray, float]:
    """The controller's own rate estimate (rad/s, per tick) on the recorded snapshots, and the
    mass estimate at the end (kg)."""
    ctl = Controller(rig, law, base_z_m=sc.base_height_m)
    snap = SensorSnapshot()
    out = np.empty((len(rec.times), 2))
    for i, (now, dt, src) in enumerate(zip(rec.times, rec.dts, rec.snaps, strict=True)):
        copy_snapshot(src, snap)
        if i == 0:
            ctl.start(now)
        ctl.tick(now, dt, snap)
        e = ctl.estimator.estimate
        out[i, 0], out[i, 1] = e.rate_x_rad_s, e.rate_y_rad_s
    return out, ctl.mass.mass_kg


def lag_and_error(t: np.ndarray, rate: np.ndarray, truth: np.ndarray, dt: float):
    """(lag s, RMS error at lag 0 per axis in rad/s): the lag minimises the RMS over both axes
    of rate(t) - truth(t - lag)."""
    k0 = np.round(t / dt).astype(int)
    n = truth.shape[0]
    best = (math.inf, 0)
    for shift in range(-round(MAX_LAG_S / dt), round(MAX_LAG_S / dt) + 1):
        k = np.clip(k0 - shift, 0, n - 1)
        e = float(np.mean((rate - truth[k]) ** 2))
        if e < best[0]:
            best = (e, shift)
    k = np.clip(k0, 0, n - 1)
    return best[1] * dt, rms(rate - truth[k])


class _OpenLoopBackend(DirectPlantBackend):
    """The direct backend on a plant with the cables detached; keeps the true swing rates of
    every physics step."""

    def __init__(self, rig: Rig, sc: Scenario) -> None:
        super().__init__(rig, sc, record=False)
        self.plant = Plant(rig, sc, cables_attached=False, drive_mode="velocity")
        self.rates: list[tuple[float, float]] = []
        self._append()

    def _append(self) -> None:
        if hasattr(self, "rates"):
            tr = self.plant.truth()
            ix, iy = TRUTH_INDEX["theta_x_rate_rad_s"], TRUTH_INDEX["theta_y_rate_rad_s"]
            self.rates.append((tr[ix], tr[iy]))


def open_loop_rates(rig: Rig, sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Cables detached: (tick times, rates per model (model, tick, axis), true rates per physics
    step, mass estimate at the end). The controller's own estimate and cable-model steps
    (``Controller._estimate``, ``_geometry``) run every tick as in ACTIVE, one controller per
    model on the same snapshots."""
    backend = _OpenLoopBackend(rig, sc)
    ctls = [Controller(with_model(rig, m, True), "hold", base_z_m=sc.base_height_m) for m in MODELS]
    period = 1.0 / rig.controller.rate_hz
    n = int(sc.duration_s * rig.controller.rate_hz + 1e-9) + 1
    snap = SensorSnapshot()
    out = np.empty((len(MODELS), n, 2))
    times = np.arange(n) * period
    for i, now in enumerate(times):
        backend.read(float(now), snap)
        for j, ctl in enumerate(ctls):
            est = ctl._estimate(snap, period)
            ctl._geometry(est, snap, period)
            out[j, i, 0], out[j, i, 1] = est.rate_x_rad_s, est.rate_y_rad_s
    return times, out, np.array(backend.rates), ctls[0].mass.mass_kg


def open_loop_models(rig: Rig, sc: Scenario, settle: float) -> None:
    """Both process models on the open-loop swing (what the 30 ms / 17 % were measured on)."""
    t, rates, truth, m_end = open_loop_rates(rig, sc)
    _print_models(
        f"{sc.name}, open loop, mass estimate {m_end:.2f} kg", t, rates, truth, sc, settle
    )


def _print_models(label: str, t, rates, truth, sc: Scenario, settle: float) -> None:
    keep = t >= settle
    k = np.clip(np.round(t[keep] / sc.physics_dt_s).astype(int), 0, truth.shape[0] - 1)
    scale = rms(truth[k])
    print(f"\n{label}; true rate RMS x {scale[0] * DEG:.2f}, y {scale[1] * DEG:.2f} deg/s")
    print(
        f"  {'model':20s} {'lag ms':>7s} {'RMS err @tick x':>16s} {'y':>7s} {'% x':>6s} "
        f"{'% y':>6s} {'vs cv':>6s}"
    )
    base = math.nan
    for model, rate in zip(MODELS, rates, strict=True):
        base = _model_row(model, t[keep], rate[keep], truth, sc.physics_dt_s, scale, base)
        print()


def compare_models(rig: Rig, sc: Scenario, law: str, settle: float, mass: bool) -> None:
    """Both process models on one recorded closed loop (the config's model drives the loop)."""
    rec = record_closed_loop(rig, sc, law)
    ix, iy = TRUTH_INDEX["theta_x_rate_rad_s"], TRUTH_INDEX["theta_y_rate_rad_s"]
    truth = rec.truth[:, [ix, iy]]
    t = np.array(rec.times)
    keep = t >= settle
    k = np.clip(np.round(t[keep] / sc.physics_dt_s).astype(int), 0, truth.shape[0] - 1)
    scale = rms(truth[k])
    print(
        f"\n{sc.name}, closed loop ({law}, run with estimator.model "
        f"{rig.controller.estimator.model}), {t.size} ticks; true rate RMS x {scale[0] * DEG:.2f},"
        f" y {scale[1] * DEG:.2f} deg/s; mass estimate {'on' if mass else 'off'} in the replay"
    )
    print(
        f"  {'model':20s} {'lag ms':>7s} {'RMS err @tick x':>16s} {'y':>7s} {'% x':>6s} "
        f"{'% y':>6s} {'vs cv':>6s} {'mass kg':>8s}"
    )
    base = math.nan
    for model in MODELS:
        rate, m_end = replay_rates(with_model(rig, model, mass), sc, law, rec)
        base = _model_row(model, t[keep], rate[keep], truth, sc.physics_dt_s, scale, base)
        print(f" {m_end:8.2f}")


def _model_row(model, t, rate, truth, dt, scale, base: float) -> float:
    """Print one model's lag and error (no line end); returns the baseline total error (the
    first model's, constant velocity, which the ratio column compares against)."""
    lag, err = lag_and_error(t, rate, truth, dt)
    rel = err / scale
    total = float(np.hypot(*err))
    if model == MODELS[0]:
        base = total
    print(
        f"  {model:20s} {1e3 * lag:7.0f} {err[0] * DEG:16.3f} {err[1] * DEG:7.3f} "
        f"{100 * rel[0]:6.1f} {100 * rel[1]:6.1f} {total / base:6.2f}",
        end="",
    )
    return base


def _shortened(name: str, duration_s: float) -> Scenario:
    """The standard scenario *name*, cut to at most *duration_s*."""
    doc = load_scenario(name).model_dump()
    doc["duration_s"] = min(doc["duration_s"], duration_s)
    doc["metrics_from_s"] = min(doc["metrics_from_s"], 0.5 * doc["duration_s"])
    return load_model(Scenario, f"{name} (--models-duration)", doc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--open", default="table4-5deg,sea-state-2", help="open-loop scenarios")
    ap.add_argument("--closed", default="table4-5deg", help="closed-loop scenarios ('' none)")
    ap.add_argument("--closed-law", default="hold", choices=("hold", "acat"))
    ap.add_argument("--q-scales", default="0.1,1,10,100", help="multiples of the config q")
    ap.add_argument("--cutoffs", default="1,2,5,10", help="finite-difference cutoffs, Hz")
    ap.add_argument("--settle", type=float, default=1.0, help="seconds left out at the start")
    ap.add_argument(
        "--models", default="table4-5deg,sea-state-2", help="closed-loop model comparison ('' none)"
    )
    ap.add_argument(
        "--open-models",
        default="table4-5deg,sea-state-2",
        help="open-loop model comparison ('' none)",
    )
    ap.add_argument("--models-duration", type=float, default=60.0, help="s per comparison run")
    ap.add_argument(
        "--mass", choices=("on", "off", "config"), default="config", help="mass estimate in it"
    )
    args = ap.parse_args()
    rig = load_rig(os.path.abspath(RIG_FILE))
    a, c = rig.sensors.swing_angle, rig.controller.estimator
    print(
        f"swing-angle sensor: noise {a.noise_std:g} deg (1 sigma), resolution {a.resolution:g} "
        f"deg, {a.rate_hz:g} Hz, delay {1e3 * a.delay_s:g} ms; control {rig.controller.rate_hz:g}"
        f" Hz; estimator sigma_meas {c.sigma_meas_deg:g} deg, q {c.q_accel_deg2_s3:g} deg^2/s^3,"
        f" gate {c.gate_sigma:g} sigma"
    )
    q_scales = [float(v) for v in args.q_scales.split(",")]
    cutoffs = [float(v) for v in args.cutoffs.split(",")]
    sources = [open_loop(rig, load_scenario(n)) for n in args.open.split(",") if n]
    sources += [
        closed_loop(rig, load_scenario(n), args.closed_law) for n in args.closed.split(",") if n
    ]
    for s in sources:
        report(rig, s, q_scales, cutoffs, args.settle)
    mass = rig.controller.estimator.mass.enabled if args.mass == "config" else args.mass == "on"
    for name in (n for n in args.open_models.split(",") if n):
        open_loop_models(rig, _shortened(name, args.models_duration), args.settle)
    for name in (n for n in args.models.split(",") if n):
        sc = _shortened(name, args.models_duration)
        compare_models(rig, sc, args.closed_law, args.settle, mass)


if __name__ == "__main__":
    main()
