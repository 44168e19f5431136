"""Speed of the software rig alone (no controller), beside baselines in the same run.

Target (issue): at a 1 kHz physics step the plant runs at least 50 times faster than real time
on this 2-core machine, i.e. a 120 s sea-state run in under 2.4 s.

What is timed, each ``--repeats`` times (best and median printed):

* ``sim_plant.run.run_scenario(rig, sea-state-2)``: open loop (anti-swing cables detached),
  the full ``--duration`` (default: the scenario's 120 s), truth recorded every step;
* the same with the cables attached, drives in torque mode holding a constant r·T_pre (the
  supervisor's SAFE command), so the cable/winch dynamics run too.

Numba start-up is reported apart: the in-process first call (cache load, or compile when the
cache is cold) and, unless ``--no-cold``, a cold compile in a subprocess with an empty
``NUMBA_CACHE_DIR`` (the repository's cache is not touched).

Beside them, in the same run: where one open-loop step goes (``rk4_step`` alone, ``observe``
alone, kinematics chunks; the remainder is Python glue and the sensor models), and two
baselines as ratios: the floor of one Python -> numba call per step (an empty loop calling a
trivial jitted function) and plain-Python ``rk4_step`` (``.py_func``, with every jitted callee
replaced by its ``.py_func`` too) over ``--py-steps`` steps.

Run: .venv/bin/python benchmarks/bench_plant.py [--repeats 3] [--duration S] [--no-cold]
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types

import numpy as np
from numba import njit

from ppcdm_ctrl.model.params import Rig, load_rig
from sim_plant.observe import observe
from sim_plant.payload import rk4_step
from sim_plant.plant import CHUNK_STEPS, Plant
from sim_plant.run import run_scenario
from sim_plant.scenario import Scenario, load_scenario

RIG_FILE = os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml")
TARGET_RT = 50.0

COLD_SNIPPET = """
import time
t0 = time.perf_counter()
from ppcdm_ctrl.model.params import load_rig
from sim_plant.run import run_scenario
from sim_plant.scenario import load_scenario
t1 = time.perf_counter()
rig = load_rig({rig!r})
sc = load_scenario({scenario!r}).model_copy(update={{"duration_s": 0.05}})
run_scenario(rig, sc)
t2 = time.perf_counter()
run_scenario(rig, sc, controller=lambda p: None)
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def cpu_times() -> np.ndarray:
    """Aggregate /proc/stat CPU ticks: user nice system idle iowait irq softirq steal."""
    with open("/proc/stat") as f:
        return np.array([int(v) for v in f.readline().split()[1:9]], dtype=float)


def machine_load(before: np.ndarray, after: np.ndarray) -> str:
    d = after - before
    total = max(d.sum(), 1.0)
    busy = 100.0 * (total - d[3] - d[4] - d[7]) / total
    return f"all CPUs busy {busy:.0f} %, steal {100.0 * d[7] / total:.0f} %"


def attached_hook(rig: Rig):
    """Step hook: constant pretension torque r*T_pre on all three drives, set once and held."""
    tau = rig.winch.drum_radius_m * rig.controller.limits.t_pre_n
    sent = [False]

    def hook(plant: Plant):
        if sent[0]:
            return None
        sent[0] = True
        return (tau, tau, tau)

    return hook


def time_runs(rig: Rig, sc: Scenario, attached: bool, repeats: int) -> list[float]:
    walls = []
    for _ in range(repeats):
        hook = attached_hook(rig) if attached else None
        gc.collect()
        t0 = time.perf_counter()
        res = run_scenario(rig, sc, controller=hook, controller_name="pretension-torque")
        walls.append(time.perf_counter() - t0)
        if attached and res.metrics.get("slack_events"):
            print(f"    (note: {res.metrics['slack_events']} slack events in the attached run)")
    return walls


def report(label: str, walls: list[float], sc: Scenario) -> None:
    n = round(sc.duration_s / sc.physics_dt_s)
    best, med = min(walls), statistics.median(walls)
    verdict = "met" if sc.duration_s / best >= TARGET_RT else "NOT met"
    print(
        f"  {label:34s} best {best:6.2f} s  median {med:6.2f} s   real-time factor best "
        f"{sc.duration_s / best:5.1f}x  median {sc.duration_s / med:5.1f}x   "
        f"{1e6 * best / n:5.1f} µs/step (best)   target {TARGET_RT:.0f}x: {verdict}"
    )


def pure_python(fn, _memo: dict | None = None):
    """A plain-Python copy of a jitted function whose jitted callees are plain Python too."""
    memo = {} if _memo is None else _memo
    if fn in memo:
        return memo[fn]
    py = fn.py_func
    glb = dict(py.__globals__)
    out = types.FunctionType(py.__code__, glb, py.__name__, py.__defaults__, py.__closure__)
    memo[fn] = out
    for name in py.__code__.co_names:
        val = glb.get(name)
        if hasattr(val, "py_func") and hasattr(val, "signatures"):
            glb[name] = pure_python(val, memo)
    return out


@njit(cache=False)
def _trivial(x):
    return x + 1.0


def per_call_floor(n: int) -> float:
    """µs per iteration of a Python loop calling a trivial jitted function."""
    f = _trivial
    f(0.0)
    x = 0.0
    t0 = time.perf_counter()
    for _ in range(n):
        x = f(x)
    return 1e6 * (time.perf_counter() - t0) / n


def best_us_per_step(fn, steps: int, rounds: int = 7) -> float:
    """µs per step of *fn* (which does *steps* steps): best of *rounds*, as the best total."""
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / steps


def breakdown(rig: Rig, sc: Scenario, py_steps: int, total: float) -> None:
    """Where one open-loop step (*total* µs) goes; plain Python against numba for rk4_step."""
    plant = Plant(rig, sc, cables_attached=False)
    dt = sc.physics_dt_s
    chunk = plant.kinematics.chunk(0.0, CHUNK_STEPS, dt)
    rows, out_rows = chunk.rows, chunk.out_rows
    s0 = plant.state.copy()
    cmd, pp, cp = plant.command, plant.payload_params, plant.cable_params
    base_z = plant.base[2]

    def chunks() -> None:
        for c in range(1, 5):
            plant.kinematics.chunk(c * CHUNK_STEPS * dt, CHUNK_STEPS, dt)

    def rk4s() -> None:
        s = s0
        for k in range(CHUNK_STEPS):
            s = rk4_step(rows, k, s, cmd, pp, cp, dt)

    def observes() -> None:
        for k in range(CHUNK_STEPS):
            observe(k * dt, rows[2 * k], out_rows[k], s0, cmd, pp, cp, base_z)

    t_chunk = best_us_per_step(chunks, 4 * CHUNK_STEPS)
    t_rk4 = best_us_per_step(rk4s, CHUNK_STEPS)
    t_obs = best_us_per_step(observes, CHUNK_STEPS)

    py_rk4 = pure_python(rk4_step)
    n_py = min(py_steps, CHUNK_STEPS)
    s = s0
    t0 = time.perf_counter()
    for k in range(n_py):
        s = py_rk4(rows, k, s, cmd, pp, cp, dt)
    t_py = 1e6 * (time.perf_counter() - t0) / n_py
    s_jit = s0
    for k in range(n_py):
        s_jit = rk4_step(rows, k, s_jit, cmd, pp, cp, dt)
    agree = float(np.max(np.abs(s - s_jit)))
    floor = per_call_floor(100_000)

    rest = total - t_chunk - t_rk4 - t_obs
    print(
        "\nwhere one open-loop step goes (µs per step, each part timed alone, best of 7;"
        f" kinematics in chunks of {CHUNK_STEPS} steps):"
    )
    print(f"  kinematics chunk (per step share)  {t_chunk:7.2f}")
    print(f"  rk4_step (numba), called alone     {t_rk4:7.2f}")
    print(f"  observe (numba), called alone      {t_obs:7.2f}")
    print(f"  remainder: Python glue + sensors   {rest:7.2f}   (= best open-loop total - above)")
    print(f"  total, best open-loop run          {total:7.2f}")
    print("\nbaselines (same run):")
    print(
        f"  empty Python loop calling a trivial jitted function: {floor:6.3f} µs/iter "
        f"(the floor of one Python->numba call per step; open-loop step = {total / floor:5.0f}x)"
    )
    print(
        f"  plain-Python rk4_step (.py_func, callees too), {n_py} steps: {t_py:8.1f} µs/step; "
        f"numba rk4_step {t_rk4:5.2f} µs/step: numba {t_py / t_rk4:5.0f}x faster "
        f"(states agree to {agree:.1e})"
    )
    print(
        f"  a whole 120 s run at the plain-Python rk4_step cost alone: "
        f"{t_py * 120_000 / 1e6:6.1f} s (real-time factor {1e6 / (t_py * 1000):4.2f}x)"
    )


def cold_compile(rig_file: str, scenario: str) -> None:
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        code = COLD_SNIPPET.format(rig=rig_file, scenario=scenario)
        t0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        wall = time.perf_counter() - t0
    imp, detached, attached = (float(v) for v in out.stdout.split())
    print(
        f"  cold (empty NUMBA_CACHE_DIR, subprocess): imports {imp:5.2f} s, first detached run "
        f"{detached:5.2f} s, first attached run {attached:5.2f} s (process total {wall:5.2f} s)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per variant")
    ap.add_argument("--duration", type=float, default=None, help="override duration (s)")
    ap.add_argument("--scenario", default="sea-state-2", help="standard scenario name")
    ap.add_argument("--py-steps", type=int, default=300, help="steps of plain-Python rk4_step")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-compile subprocess")
    args = ap.parse_args()

    rig_file = os.path.abspath(RIG_FILE)
    rig = load_rig(rig_file)
    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = sc.model_copy(update={"duration_s": args.duration})
    n = round(sc.duration_s / sc.physics_dt_s)
    print(
        f"plant alone: {sc.name}, {sc.duration_s:g} s at dt = {1e3 * sc.physics_dt_s:g} ms "
        f"({n} steps), {os.cpu_count()} CPUs, Python {sys.version.split()[0]}"
    )
    print("numba start-up (not in the timed runs):")
    short = sc.model_copy(update={"duration_s": 0.05})
    t0 = time.perf_counter()
    run_scenario(rig, short)
    t1 = time.perf_counter()
    run_scenario(rig, short, controller=attached_hook(rig))
    t2 = time.perf_counter()
    print(
        f"  in-process first call (numba cache load, compile if stale): detached {t1 - t0:5.2f} s,"
        f" attached {t2 - t1:5.2f} s"
    )
    if not args.no_cold:
        cold_compile(rig_file, args.scenario)

    print(f"\ntimed runs ({args.repeats} each, gc on as in run_scenario, truth recorded):")
    load0 = cpu_times()
    walls_open = time_runs(rig, sc, attached=False, repeats=args.repeats)
    report("open loop (cables detached)", walls_open, sc)
    walls_att = time_runs(rig, sc, attached=True, repeats=args.repeats)
    report("cables attached, torque mode", walls_att, sc)
    print(f"  machine load during the timed runs: {machine_load(load0, cpu_times())}")
    breakdown(rig, sc, args.py_steps, 1e6 * min(walls_open) / n)


if __name__ == "__main__":
    main()
