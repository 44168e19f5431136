"""Per-call cost of the tension loop with and without its predictor, in one run, as a ratio.

Run: ``.venv/bin/python benchmarks/bench_tension_loop.py [--calls 20000]``

The loop of ``config/rig.yaml`` (torque mode) is called as the tick calls it, on a cycle of 256
inputs: targets stepping around a slow sine (20-120 N), load cells 1 N off them, cable length
rates up to 0.1 m/s, lengths 0.5-1.5 m, a 5 ms tick, trusted. Each call is timed on its own with
``time.perf_counter_ns``; the "empty call" row is the timer's own cost. The garbage collector is
disabled while timing, as the control loop does after start-up.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import statistics
import time

from hal.types import DriveCommand
from ppcdm_ctrl.control.tension_loop import TensionLoop
from ppcdm_ctrl.model.params import load_rig

RIG_FILE = os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml")
CYCLE = 256
DT_S = 0.005


def _inputs() -> list[tuple[tuple, tuple, tuple, tuple]]:
    out = []
    for k in range(CYCLE):
        ph = 2 * math.pi * k / CYCLE
        target = tuple(70 + 50 * math.sin(ph + i) + (k % 7) for i in range(3))
        measured = tuple(t + 1.0 for t in target)
        rates = tuple(0.1 * math.cos(ph + i) for i in range(3))
        lengths = tuple(1.0 + 0.5 * math.sin(ph / 2 + i) for i in range(3))
        out.append((target, rates, measured, lengths))
    return out


def _time(loop: TensionLoop, calls: int) -> list[int]:
    cmd, inputs, ns = DriveCommand(), _inputs(), []
    clock = time.perf_counter_ns
    for n in range(calls):
        target, rates, measured, lengths = inputs[n % CYCLE]
        t0 = clock()
        loop.run(target, rates, measured, DT_S, cmd, True, lengths)
        ns.append(clock() - t0)
    return ns


def _empty(calls: int) -> list[int]:
    clock, ns = time.perf_counter_ns, []
    for _ in range(calls):
        t0 = clock()
        ns.append(clock() - t0)
    return ns


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000, help="timed calls per variant")
    args = ap.parse_args()
    rig = load_rig(RIG_FILE)
    cfg = rig.controller
    variants = {}
    for name, on in (("predictor off", False), ("predictor on", True)):
        tl = cfg.tension_loop.model_copy(update={"predictive": on, "mode": "torque"})
        variants[name] = TensionLoop(
            cfg.model_copy(update={"tension_loop": tl}), rig.winch, rig.cable
        )
    gc.disable()
    try:
        rows = {"empty call": _empty(args.calls)}
        for name, loop in variants.items():
            _time(loop, CYCLE)  # warm up
            rows[name] = _time(loop, args.calls)
    finally:
        gc.enable()
    base = statistics.median(rows["predictor off"])
    print(f"tension loop, {args.calls} calls per variant, {DT_S * 1e3:g} ms tick, torque mode")
    print(f"{'variant':16s} {'p50 us':>8s} {'p99 us':>8s} {'max us':>8s} {'p50 / off':>10s}")
    for name, ns in rows.items():
        s = sorted(ns)
        p50, p99 = statistics.median(s), s[int(0.99 * (len(s) - 1))]
        print(f"{name:16s} {p50 / 1e3:8.2f} {p99 / 1e3:8.2f} {s[-1] / 1e3:8.1f} {p50 / base:10.2f}")


if __name__ == "__main__":
    main()
