"""Estimator cost and accuracy, side by side in one run.

Cost: µs per step (both axes) of the filterpy backend (two 2-state filters), one filterpy
4-state filter (ungated, for the 2-vs-4-state choice), the scalar backend and the
finite-difference baseline. Accuracy: rate RMS error on a damped pendulum at 200 Hz for
sigma_meas = 0.05°, 0.1°, 0.2°, each method at its best setting of a sweep (q for the Kalman
filter, cutoff for the finite difference) and the Kalman filter also at a fixed q.

Run: .venv/bin/python benchmarks/bench_estimator.py [--steps N] [--seeds N]
"""

from __future__ import annotations

import argparse
import gc
import math
import time
from collections.abc import Callable

import numpy as np
from filterpy.kalman import KalmanFilter

from ppcdm_ctrl.control.estimator import (
    EstimatorConfig,
    FiniteDifferenceRate,
    SwingEstimator,
    process_noise,
)

DT_S = 0.005
FIXED_Q = 1e-3
Q_SWEEP = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2)
FC_SWEEP_HZ = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0)
SETTLE_S = 1.0


def pendulum(duration_s: float, amp_rad: float = math.radians(3.0), length_m: float = 2.0):
    """Damped small-angle pendulum (ζ = 0.02): θ, θ̇ sampled at DT_S."""
    zeta = 0.02
    w0 = math.sqrt(9.81 / length_m)
    wd = w0 * math.sqrt(1.0 - zeta * zeta)
    s = zeta * w0
    t = np.arange(round(duration_s / DT_S)) * DT_S
    env = amp_rad * np.exp(-s * t)
    return env * np.sin(wd * t + 0.3), env * (wd * np.cos(wd * t + 0.3) - s * np.sin(wd * t + 0.3))


class Filterpy4State:
    """One ungated filterpy KalmanFilter over [θx, θ̇x, θy, θ̇y]: cost reference only."""

    def __init__(self, sigma_rad: float, q: float) -> None:
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.H[0, 0] = kf.H[1, 2] = 1.0
        kf.R *= sigma_rad * sigma_rad
        kf.P *= 1e-4
        self.kf, self.q = kf, q
        self.z = np.zeros((2, 1))

    def step(self, dt: float, z_x: float, z_y: float) -> None:
        kf = self.kf
        q00, q01, q11 = process_noise(dt, self.q)
        kf.F[0, 1] = kf.F[2, 3] = dt
        for i in (0, 2):
            kf.Q[i, i], kf.Q[i, i + 1], kf.Q[i + 1, i], kf.Q[i + 1, i + 1] = q00, q01, q01, q11
        kf.predict()
        self.z[0, 0], self.z[1, 0] = z_x, z_y
        kf.update(self.z)


def time_steps(step: Callable[[float, float, float], object], zx, zy, out: list[float]) -> None:
    pc = time.perf_counter_ns
    for a, b in zip(zx, zy, strict=True):
        t0 = pc()
        step(DT_S, a, b)
        out.append(pc() - t0)


def bench_cost(steps: int, rounds: int = 3) -> None:
    sigma = math.radians(0.1)
    theta, _ = pendulum(steps * DT_S)
    rng = np.random.default_rng(0)
    zx = [float(v) for v in theta + rng.normal(0, sigma, theta.size)]
    zy = [float(v) for v in -theta + rng.normal(0, sigma, theta.size)]
    cfg = EstimatorConfig(sigma, FIXED_Q)
    makers: dict[str, Callable[[], object]] = {
        "filterpy backend (2 x 2-state)": lambda: SwingEstimator(cfg, backend="filterpy"),
        "filterpy 4-state, ungated": lambda: Filterpy4State(sigma, FIXED_Q),
        "scalar backend (2 x 2-state)": lambda: SwingEstimator(cfg, backend="scalar"),
        "finite difference + low-pass": lambda: FiniteDifferenceRate(1.0),
    }
    samples: dict[str, list[float]] = {name: [] for name in makers}
    gc.collect()
    gc.freeze()
    for _ in range(rounds):  # interleave rounds so drift in machine load hits all alike
        for name, make in makers.items():
            est = make()
            time_steps(est.step, zx, zy, samples[name])  # type: ignore[attr-defined]
    print(f"cost per step, both axes ({rounds} x {steps} steps, perf_counter_ns around step()):")
    print(f"  {'implementation':32s} {'median µs':>10s} {'p99 µs':>10s}")
    for name, ns in samples.items():
        a = np.array(ns) / 1e3
        print(f"  {name:32s} {np.median(a):10.2f} {np.percentile(a, 99):10.2f}")
    gc.unfreeze()


def rate_rms(est, zx, zy, rate: np.ndarray) -> float:
    r = np.array([est.step(DT_S, a, b).rate_x_rad_s for a, b in zip(zx, zy, strict=True)])
    k = round(SETTLE_S / DT_S)
    return float(np.sqrt(np.mean((r[k:] - rate[k:]) ** 2)))


def bench_accuracy(duration_s: float, seeds: int) -> None:
    theta, rate = pendulum(duration_s)
    amp_rate = float(np.max(np.abs(rate)))
    print(
        f"\nrate RMS error, damped pendulum (3°, L = 2 m, peak rate {amp_rate:.3f} rad/s), "
        f"200 Hz, {duration_s:.0f} s, mean of {seeds} seeds, first {SETTLE_S:.0f} s left out:"
    )
    print(
        f"  {'sigma':>6s} {'KF q=1e-3':>10s} {'KF best':>9s} {'at q':>7s}"
        f" {'FD best':>9s} {'at fc':>6s} {'KF/FD':>6s}   (rad/s)"
    )
    for sigma_deg in (0.05, 0.1, 0.2):
        sigma = math.radians(sigma_deg)
        data = []
        for seed in range(seeds):
            rng = np.random.default_rng(100 + seed)
            zx = [float(v) for v in theta + rng.normal(0, sigma, theta.size)]
            zy = [float(v) for v in -theta + rng.normal(0, sigma, theta.size)]
            data.append((zx, zy))

        def mean_rms(make, data=data) -> float:
            return float(np.mean([rate_rms(make(), zx, zy, rate) for zx, zy in data]))

        kf = {
            q: mean_rms(lambda q=q, s=sigma: SwingEstimator(EstimatorConfig(s, q))) for q in Q_SWEEP
        }
        fd = {fc: mean_rms(lambda fc=fc: FiniteDifferenceRate(fc)) for fc in FC_SWEEP_HZ}
        q_best = min(kf, key=kf.__getitem__)
        fc_best = min(fd, key=fd.__getitem__)
        print(
            f"  {sigma_deg:5.2f}° {kf[FIXED_Q]:10.4f} {kf[q_best]:9.4f} {q_best:7.0e}"
            f" {fd[fc_best]:9.4f} {fc_best:6.2f} {kf[q_best] / fd[fc_best]:6.2f}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10_000, help="timed steps per round")
    ap.add_argument("--seeds", type=int, default=3, help="noise seeds per sigma")
    ap.add_argument("--duration", type=float, default=30.0, help="signal length (s)")
    args = ap.parse_args()
    bench_cost(args.steps)
    bench_accuracy(args.duration, args.seeds)


if __name__ == "__main__":
    main()
