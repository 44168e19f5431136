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

Run: .venv/bin/python benchmarks/bench_rate_estimate.py [--open table4-5deg,sea-state-2]
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass

import numpy as np
from bench_tick import record_closed_loop

from ppcdm_ctrl.control.controller import MAX_DT_S
from ppcdm_ctrl.control.estimator import EstimatorConfig, FiniteDifferenceRate, SwingEstimator
from ppcdm_ctrl.model.params import Rig, load_rig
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--open", default="table4-5deg,sea-state-2", help="open-loop scenarios")
    ap.add_argument("--closed", default="table4-5deg", help="closed-loop scenarios ('' none)")
    ap.add_argument("--closed-law", default="hold", choices=("hold", "acat"))
    ap.add_argument("--q-scales", default="0.1,1,10,100", help="multiples of the config q")
    ap.add_argument("--cutoffs", default="1,2,5,10", help="finite-difference cutoffs, Hz")
    ap.add_argument("--settle", type=float, default=1.0, help="seconds left out at the start")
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


if __name__ == "__main__":
    main()
