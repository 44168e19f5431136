"""Per-call cost of the tension allocators, beside numpy baselines in the same run.

Run: ``.venv/bin/python benchmarks/bench_allocation.py [--calls 20000] [--seed 1]``

Each call is timed on its own with ``time.perf_counter_ns`` (the timer's own cost is printed as
the "empty call" row) over a cycle of 256 geometries (swing angles within ±10°, the rig's arms) and
ACAT-sized demands (|F_d| up to ~250 N, so some calls saturate). The baseline is
``numpy.linalg.lstsq`` of the same 2×3 system A s = F_d, i.e. the cheapest numpy step any
allocator would need; the allocators get A as tuples (the intended fast path) and as an ndarray.
The garbage collector is disabled while timing, as the control loop does after start-up.
"""

from __future__ import annotations

import argparse
import gc
import math
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

from ppcdm_ctrl.control.allocation import AllocationLimits, allocate_bracketing, allocate_min_norm

_F = np.array([0.0, 0.0, 0.42])
_E = _F + 1.2 * np.array([0.0, math.cos(math.pi / 3), math.sin(math.pi / 3)])
_TIPS = (
    _E + np.array([0.0, 0.4, 0.0]),
    _F + np.array([0.16 + 0.5 * math.cos(math.pi / 3), 0.5 * math.sin(math.pi / 3), 0.0]),
    _F + np.array([-(0.16 + 0.5 * math.cos(math.pi / 3)), 0.5 * math.sin(math.pi / 3), 0.0]),
)


def geometry(theta_x: float, theta_y: float, h_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(A, ez) of the unit vectors payload → arm tips for swing angles relative to the deck."""
    u = np.array(
        [
            math.sin(theta_x),
            math.cos(theta_x) * math.sin(theta_y),
            -math.cos(theta_x) * math.cos(theta_y),
        ]
    )
    m = _E + h_m * u
    e = np.array([(n - m) / np.linalg.norm(n - m) for n in _TIPS]).T
    return e[:2].copy(), e[2].copy()


def cases(seed: int, count: int = 256) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Random swung geometries with ACAT demands F_d = −m g k θ̇ (m = 20 kg, k = 2 s)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        A, ez = geometry(*np.radians(rng.uniform(-10.0, 10.0, 2)))
        f_d = -20.0 * 9.81 * 2.0 * rng.normal(0.0, 0.3, 2)
        out.append((A, ez, f_d))
    return out


def time_calls(fn: Callable[[int], object], calls: int) -> list[float]:
    """µs per call, each call timed separately; fn gets the call index."""
    out = [0.0] * calls
    clock = time.perf_counter_ns
    for i in range(calls):
        t0 = clock()
        fn(i)
        out[i] = (clock() - t0) * 1e-3
    return out


def summary(samples: Sequence[float]) -> tuple[float, float]:
    """(median, p99) in µs."""
    q = statistics.quantiles(samples, n=100, method="inclusive")
    return statistics.median(samples), q[98]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    lim = AllocationLimits()
    data = cases(args.seed)
    k = len(data)
    tup = [
        (tuple(map(tuple, A.tolist())), tuple(ez.tolist()), tuple(f.tolist())) for A, ez, f in data
    ]

    def lstsq(i: int) -> object:
        A, _, f = data[i % k]
        return np.linalg.lstsq(A, f, rcond=None)

    def br_tuple(i: int) -> object:
        A, ez, f = tup[i % k]
        return allocate_bracketing(A, ez, f, lim)

    def mn_tuple(i: int) -> object:
        A, ez, f = tup[i % k]
        return allocate_min_norm(A, ez, f, lim)

    def br_array(i: int) -> object:
        A, ez, f = data[i % k]
        return allocate_bracketing(A, ez, f, lim)

    def mn_array(i: int) -> object:
        A, ez, f = data[i % k]
        return allocate_min_norm(A, ez, f, lim)

    def empty(i: int) -> object:
        return data[i % k]

    rows = [
        ("empty call (timer + dispatch)", empty),
        ("baseline numpy.linalg.lstsq 2x3", lstsq),
        ("allocate_bracketing (tuples)", br_tuple),
        ("allocate_min_norm (tuples)", mn_tuple),
        ("allocate_bracketing (ndarray)", br_array),
        ("allocate_min_norm (ndarray)", mn_array),
    ]
    for _, fn in rows:  # warm up
        time_calls(fn, 2000)

    sat = sum(allocate_min_norm(*c, lim).saturated for c in tup)
    print(f"{args.calls} calls each over {k} cases ({sat} of them saturate min-norm)")
    gc.collect()
    gc.disable()
    try:
        results = [(name, summary(time_calls(fn, args.calls))) for name, fn in rows]
    finally:
        gc.enable()
    base_med, base_p99 = results[1][1]
    print(f"{'':34s} {'median µs':>10s} {'p99 µs':>9s} {'med/base':>9s} {'p99/base':>9s}")
    for name, (med, p99) in results:
        print(f"{name:34s} {med:10.2f} {p99:9.2f} {med / base_med:9.2f} {p99 / base_p99:9.2f}")


if __name__ == "__main__":
    main()
