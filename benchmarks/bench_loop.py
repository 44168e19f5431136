"""Wake-up latency of the fixed-rate loop against baselines, in one run.

At 200 Hz and 1 kHz, an empty tick, ``--duration`` seconds each:

* ``FixedRateLoop`` + ``MonotonicClock`` (sleep to 200 µs before the deadline, then spin);
* ``FixedRateLoop`` + ``MonotonicClock(spin_s=0)`` (sleep only, absolute deadlines);
* baseline: naive ``time.sleep(period)`` after the work. It has no deadlines, so its
  "latency" is the interval error (wake − previous wake − period); its lost cycles are the
  drift against the ideal grid (elapsed / period − ticks).

``--rt`` applies the daemon's start-up (docs/daemon.md) before the runs: SCHED_FIFO 80, mlockall,
pin to the last CPU, timer slack 1 ns, ``gc.collect(); gc.freeze(); gc.disable()``.

Run: .venv/bin/python benchmarks/bench_loop.py [--duration 10] [--rt]
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import os
import time

import numpy as np

from ppcdm_ctrl.runtime.clock import MonotonicClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop

LATE_US = 500.0  # wakes over 500 µs counted, as for the cyclictest baseline (docs/measurements.md)


def empty_tick(t_now: float, dt: float) -> bool:
    return True


def realtime_setup() -> str:
    """Best-effort real-time start-up; returns what was applied."""
    done = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
        done.append("SCHED_FIFO 80")
    except (PermissionError, OSError) as exc:
        done.append(f"no SCHED_FIFO ({exc.__class__.__name__})")
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(3) == 0:  # MCL_CURRENT | MCL_FUTURE
        done.append("mlockall")
    cpu = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    done.append(f"pinned to CPU {cpu}")
    if libc.prctl(29, 1, 0, 0, 0) == 0:  # PR_SET_TIMERSLACK, 1 ns
        done.append("timer slack 1 ns")
    gc.collect()
    gc.freeze()
    gc.disable()
    done.append("gc frozen+disabled")
    return ", ".join(done)


def cpu_times() -> np.ndarray:
    """Aggregate /proc/stat CPU ticks: user nice system idle iowait irq softirq steal."""
    with open("/proc/stat") as f:
        return np.array([int(v) for v in f.readline().split()[1:9]], dtype=float)


def machine_load(before: np.ndarray, after: np.ndarray) -> tuple[float, float]:
    """(busy %, steal %) of all CPUs between two cpu_times() readings."""
    d = after - before
    total = max(d.sum(), 1.0)
    return 100.0 * (total - d[3] - d[4] - d[7]) / total, 100.0 * d[7] / total


def run_fixed(period_s: float, duration_s: float, spin_s: float) -> tuple[np.ndarray, int, float]:
    n = round(duration_s / period_s)
    loop = FixedRateLoop(period_s, MonotonicClock(spin_s=spin_s), empty_tick, history=n)
    t0 = time.monotonic()
    loop.run(max_ticks=n)
    elapsed = time.monotonic() - t0
    s = loop.stats()
    return loop.latencies_s(), s.skipped_cycles, s.ticks / elapsed


def run_naive(period_s: float, duration_s: float) -> tuple[np.ndarray, int, float]:
    n_max = round(duration_s / period_s)
    wakes = np.empty(n_max)
    mono = time.monotonic
    t0 = mono()
    end = t0 + duration_s
    n = 0
    while n < n_max:
        t = mono()
        if t >= end:
            break
        wakes[n] = t
        n += 1
        empty_tick(t, period_s)
        time.sleep(period_s)
    elapsed = mono() - t0
    w = wakes[:n]
    interval_err = np.diff(w) - period_s
    lost = max(0, round(elapsed / period_s) - n)
    return interval_err, lost, n / elapsed


def report(name: str, rate_hz: float, run) -> None:
    before = cpu_times()
    lat_s, lost, achieved_hz = run()
    busy, steal = machine_load(before, cpu_times())
    us = lat_s * 1e6
    p50, p99, p999 = np.percentile(us, (50.0, 99.0, 99.9))
    late = int(np.count_nonzero(us > LATE_US))
    print(
        f"  {name:28s} {rate_hz:6.0f} {achieved_hz:9.1f} {p50:8.1f} {p99:8.1f} {p999:8.1f}"
        f" {us.max():9.1f} {late:6d} {lost:7d} {busy:5.0f}% {steal:5.1f}%"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per run")
    ap.add_argument("--rt", action="store_true", help="real-time start-up first")
    args = ap.parse_args()
    setup = realtime_setup() if args.rt else "plain process (no --rt)"
    load1 = os.getloadavg()[0]
    print(f"setup: {setup}; {args.duration:.0f} s per run; load average {load1:.2f}; µs")
    print(
        f"  {'loop':28s} {'Hz':>6s} {'achieved':>9s} {'p50':>8s} {'p99':>8s} {'p99.9':>8s}"
        f" {'max':>9s} {'>500µs':>6s} {'skipped':>7s} {'busy':>6s} {'steal':>6s}"
    )
    d = args.duration
    for rate_hz in (200.0, 1000.0):
        period = 1.0 / rate_hz
        report("FixedRateLoop sleep+spin", rate_hz, lambda p=period: run_fixed(p, d, 200e-6))
        report("FixedRateLoop sleep only", rate_hz, lambda p=period: run_fixed(p, d, 0.0))
        report("naive sleep(period) [base]", rate_hz, lambda p=period: run_naive(p, d))
    print(
        "  (naive: 'p50..max' = interval error, 'skipped' = cycles lost to drift; "
        "FixedRateLoop: wake - deadline, skipped = overrun cycles;\n"
        "   busy/steal: all CPUs during the run, from /proc/stat; steal = taken by the hypervisor)"
    )


if __name__ == "__main__":
    main()
