"""Cost of one control tick (estimate + law + allocate + supervise), beside baselines, in one run.

Target (issue): one tick median under 0.5 ms on this machine; offline closed loop at least 20x
real time at 1 kHz physics and 200 Hz control.

1. Recording: the closed loop is run once per law (``hold``, ``acat``) on ``--scenario``
   (default sea-state-2, 120 s = 24 001 ticks) exactly as ``ppcdm_ctrl.tools.offline`` does it (the
   ``sim-direct`` backend, ``FixedRateLoop`` on a ``SimulatedClock``), and every tick's
   snapshot, ``dt`` and command are kept.
2. Replay: a fresh ``Controller`` is fed the recorded snapshots (copied into one preallocated
   ``SensorSnapshot`` before each call, as the backend fills it in place) and ``tick()`` alone
   is timed with ``perf_counter_ns``: median, p99, p99.9, max. The replay is checked to
   reproduce the recorded commands. Passes: gc frozen + disabled (the rig's start-up, see
   docs/daemon.md) and gc enabled.
3. Allocation per tick, from separate replays (the probes perturb timing): tracemalloc's net
   and transient-peak bytes per call and ``sys.getallocatedblocks()`` deltas. Python 3.11 has
   no allocation counter, so these show what a tick keeps and its largest set of live
   temporaries, not how many short-lived objects it churns through.
4. Baselines, same snapshots, same timer: an empty call (the timer's own cost) and a bare
   ``SwingEstimator.step`` (both axes; None when no new sample, as ``Controller._estimate``).
5. Offline closed loop (``run_closed_loop``) real-time factor for ``--loop-scenarios`` and
   both laws, beside the plant alone through the same backend (drives disabled, no
   controller): their difference is what the loop shell + controller cost. The per-tick
   column is ``run_closed_loop``'s own ``compute_s``: backend.read (which steps the physics up
   to the tick, 5 steps at 1 kHz / 200 Hz) + tick + write + telemetry.

Run: .venv/bin/python benchmarks/bench_tick.py [--scenario sea-state-2] [--rounds 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import math
import os
import sys
import time
import tracemalloc
from dataclasses import dataclass

import numpy as np

from hal.registry import create_backend
from hal.types import SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.estimator import EstimatorConfig, SwingEstimator
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.runtime.clock import SimulatedClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, run_closed_loop
from sim_plant.scenario import Scenario, load_scenario

RIG_FILE = os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml")
TARGET_MEDIAN_US = 500.0
TARGET_LOOP_RT = 20.0
_FIELDS = tuple(f.name for f in dataclasses.fields(SensorSnapshot))
_LIST_FIELDS = frozenset(n for n in _FIELDS if isinstance(getattr(SensorSnapshot(), n), list))


def copy_snapshot(src: SensorSnapshot, dst: SensorSnapshot) -> None:
    """Copy every field of *src* into *dst* in place (lists element-wise)."""
    for name in _FIELDS:
        v = getattr(src, name)
        if name in _LIST_FIELDS:
            getattr(dst, name)[:] = v
        else:
            setattr(dst, name, v)


def clone_snapshot(src: SensorSnapshot) -> SensorSnapshot:
    out = SensorSnapshot()
    copy_snapshot(src, out)
    return out


@dataclass
class Recording:
    """One closed-loop run's per-tick inputs and outputs, plus the plant truth."""

    law: str
    times: list[float]
    dts: list[float]
    snaps: list[SensorSnapshot]
    commands: list[tuple[float, ...]]  # speeds + torques, per tick
    truth: np.ndarray
    wall_s: float


def record_closed_loop(rig: Rig, scenario: Scenario, law: str) -> Recording:
    """Run the closed loop as ``ppcdm_ctrl.tools.offline.run_closed_loop`` does; keep every
    snapshot."""
    backend = create_backend("sim-direct", rig, scenario=scenario)
    backend.configure()
    backend.activate()
    controller = Controller(rig, law, base_z_m=scenario.base_height_m)
    period = 1.0 / rig.controller.rate_hz
    n_ticks = int(scenario.duration_s * rig.controller.rate_hz + 1e-9) + 1
    snap = SensorSnapshot()
    rec = Recording(law, [], [], [], [], np.empty(0), 0.0)

    def tick(now: float, dt: float) -> bool:
        backend.read(now, snap)
        if not rec.times:
            controller.start(now)
        cmd = controller.tick(now, dt, snap)
        backend.write(now, cmd)
        rec.times.append(now)
        rec.dts.append(dt)
        rec.snaps.append(clone_snapshot(snap))
        rec.commands.append((*cmd.cable_speed_m_s, *cmd.torque_n_m))
        return len(rec.times) < n_ticks

    loop = FixedRateLoop(period, SimulatedClock(), tick)
    t0 = time.perf_counter()
    loop.run()
    rec.wall_s = time.perf_counter() - t0
    backend.advance_to(scenario.duration_s)
    rec.truth = backend.record()
    return rec


def replay_timed(rig: Rig, scenario: Scenario, rec: Recording) -> tuple[np.ndarray, list, float]:
    """tick() alone, ns per call; the supervisor state per tick; max |command - recorded|."""
    controller = Controller(rig, rec.law, base_z_m=scenario.base_height_m)
    snap = SensorSnapshot()
    pc = time.perf_counter_ns
    ns = np.empty(len(rec.times), dtype=np.int64)
    states = []
    worst = 0.0
    for i, (now, dt, src) in enumerate(zip(rec.times, rec.dts, rec.snaps, strict=True)):
        copy_snapshot(src, snap)
        if i == 0:
            controller.start(now)
        t0 = pc()
        cmd = controller.tick(now, dt, snap)
        ns[i] = pc() - t0
        states.append(controller.supervisor.state)
        got = (*cmd.cable_speed_m_s, *cmd.torque_n_m)
        worst = max(worst, max(abs(a - b) for a, b in zip(got, rec.commands[i], strict=True)))
    return ns, states, worst


def replay_alloc(
    rig: Rig, scenario: Scenario, rec: Recording, noop: bool = False
) -> dict[str, np.ndarray]:
    """Per-call allocation probes over one replay each (tracemalloc; allocated blocks).

    With *noop* the same harness calls a no-op instead of ``tick()``: what the probe itself
    counts (its own result ints), to read the tick's rows against. One unmeasured replay runs
    first: CPython's per-size tuple free lists (2000 each) fill on first use, which tracemalloc
    sees as ~130 kB of "growth" in whichever pass comes first (measured: a second pass of the
    same replay shows none).
    """
    out: dict[str, np.ndarray] = {}
    n = len(rec.times)
    if not noop:
        replay_timed(rig, scenario, rec)
    # tracemalloc: net bytes kept and transient peak above the starting level, per call
    controller = Controller(rig, rec.law, base_z_m=scenario.base_height_m)
    call = _noop if noop else controller.tick
    snap = SensorSnapshot()
    net = np.empty(n, dtype=np.int64)
    peak = np.empty(n, dtype=np.int64)
    times, dts, snaps = rec.times, rec.dts, rec.snaps
    tracemalloc.start()
    get, reset = tracemalloc.get_traced_memory, tracemalloc.reset_peak
    for i in range(n):
        copy_snapshot(snaps[i], snap)
        if i == 0:
            controller.start(times[0])
        if i == n // 2:
            mid = get()[0]
        before = get()[0]
        reset()
        call(times[i], dts[i], snap)
        cur, pk = get()
        net[i] = cur - before
        peak[i] = pk - before
    out["growth_2nd_half"] = np.array([get()[0] - mid])
    tracemalloc.stop()
    out["net_bytes"], out["peak_bytes"] = net, peak
    # sys.getallocatedblocks(): net pymalloc blocks per call (no tracing)
    controller = Controller(rig, rec.law, base_z_m=scenario.base_height_m)
    call = _noop if noop else controller.tick
    blocks = np.empty(n, dtype=np.int64)
    gab = sys.getallocatedblocks
    for i in range(n):
        copy_snapshot(snaps[i], snap)
        if i == 0:
            controller.start(times[0])
        b0 = gab()
        call(times[i], dts[i], snap)
        blocks[i] = gab() - b0
    out["blocks"] = blocks
    return out


def _noop(now: float, dt: float, snap: SensorSnapshot) -> None:
    return None


def replay_baselines(rig: Rig, rec: Recording) -> dict[str, np.ndarray]:
    """Timer floor and a bare estimator step on the same snapshot sequence."""
    c = rig.controller.estimator
    est = SwingEstimator(
        EstimatorConfig(
            sigma_meas_rad=math.radians(c.sigma_meas_deg),
            q_accel_rad2_s3=c.q_accel_deg2_s3 * (math.pi / 180) ** 2,
            gate_sigma=c.gate_sigma,
        )
    )
    pc = time.perf_counter_ns
    n = len(rec.times)
    empty = np.empty(n, dtype=np.int64)
    step = np.empty(n, dtype=np.int64)
    last_t = math.nan
    for i, (now, dt, s) in enumerate(zip(rec.times, rec.dts, rec.snaps, strict=True)):
        t0 = pc()
        _noop(now, dt, s)
        empty[i] = pc() - t0
        if s.swing_t_s != last_t and math.isfinite(s.swing_t_s):
            last_t = s.swing_t_s
            zx, zy = s.theta_x_rad, s.theta_y_rad
        else:
            zx = zy = None
        t0 = pc()
        est.step(dt, zx, zy)
        step[i] = pc() - t0
    return {"empty call (timer floor)": empty, "SwingEstimator.step (both axes)": step}


def fmt_us(ns: np.ndarray) -> str:
    us = ns / 1e3
    p = np.percentile(us, (50.0, 99.0, 99.9))
    return (
        f"{p[0]:9.1f} {p[1]:9.1f} {p[2]:9.1f} {np.max(us):9.1f} {np.mean(us):9.1f}   (n={us.size})"
    )


HEADER = f"  {'':44s} {'median':>9s} {'p99':>9s} {'p99.9':>9s} {'max':>9s} {'mean':>9s}   µs"


def cpu_times() -> np.ndarray:
    """Aggregate /proc/stat CPU ticks: user nice system idle iowait irq softirq steal."""
    with open("/proc/stat") as f:
        return np.array([int(v) for v in f.readline().split()[1:9]], dtype=float)


def machine_load(before: np.ndarray) -> str:
    """Busy and steal share of all CPUs since *before* (other work on the machine shows here)."""
    d = cpu_times() - before
    total = max(d.sum(), 1.0)
    busy = 100.0 * (total - d[3] - d[4] - d[7]) / total
    return f"all CPUs busy {busy:.0f} %, steal {100.0 * d[7] / total:.0f} % ({os.cpu_count()} CPUs)"


def plant_only(rig: Rig, scenario: Scenario) -> float:
    """Wall time of the plant alone through the sim-direct backend over the whole scenario."""
    backend = create_backend("sim-direct", rig, scenario=scenario)
    backend.configure()
    backend.activate()
    t0 = time.perf_counter()
    backend.advance_to(scenario.duration_s)
    return time.perf_counter() - t0


def bench_closed_loop(rig: Rig, names: list[str]) -> None:
    print(
        "\noffline closed loop (run_closed_loop: 1 kHz physics, "
        f"{rig.controller.rate_hz:g} Hz control), beside the plant alone through the same backend:"
    )
    print(
        f"  {'scenario':14s} {'law':5s} {'sim s':>6s} {'wall s':>7s} {'RT x':>6s}"
        f" {'plant-only wall s':>18s} {'RT x':>6s} {'ctrl+shell share':>17s}"
        f" {'tick+read+write median µs':>26s}  target {TARGET_LOOP_RT:.0f}x"
    )
    load0 = cpu_times()
    for name in names:
        sc = load_scenario(name)
        wall_plant = plant_only(rig, sc)
        for law in ("hold", "acat"):
            run = run_closed_loop(rig, sc, law)
            rt = sc.duration_s / run.wall_s
            share = (run.wall_s - wall_plant) / run.wall_s
            comp = 1e6 * float(np.median(run.ticks[:, TICK_COLUMNS.index("compute_s")]))
            verdict = "met" if rt >= TARGET_LOOP_RT else "NOT met"
            left = [t for t in run.transitions if t.source == State.ACTIVE]
            note = f"  left ACTIVE {len(left)}x" if left else ""
            print(
                f"  {sc.name:14s} {law:5s} {sc.duration_s:6.0f} {run.wall_s:7.2f} {rt:6.1f}"
                f" {wall_plant:18.2f} {sc.duration_s / wall_plant:6.1f} {100 * share:16.0f}%"
                f" {comp:26.1f}  {verdict}{note}"
            )
    print(f"  machine load during these runs: {machine_load(load0)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="sea-state-2", help="scenario recorded and replayed")
    ap.add_argument("--duration", type=float, default=None, help="override its duration (s)")
    ap.add_argument("--rounds", type=int, default=2, help="timed replays per law and gc mode")
    ap.add_argument(
        "--loop-scenarios",
        default="table4-5deg,sea-state-2",
        help="comma-separated scenarios for the closed-loop real-time factor ('' to skip)",
    )
    args = ap.parse_args()
    rig = load_rig(os.path.abspath(RIG_FILE))
    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = sc.model_copy(update={"duration_s": args.duration})
    # warm-up: numba cache load and first calls, outside every timing
    warm = sc.model_copy(update={"duration_s": 0.5})
    for law in ("hold", "acat"):
        run_closed_loop(rig, warm, law)

    recs = {}
    for law in ("hold", "acat"):
        recs[law] = record_closed_loop(rig, sc, law)
        r = recs[law]
        print(
            f"recorded {sc.name} closed loop, law {law}: {len(r.times)} ticks in "
            f"{r.wall_s:.1f} s wall"
        )

    load0 = cpu_times()
    print(f"\ntick() alone, replayed snapshots ({args.rounds} replays per row):")
    print(HEADER)
    results: dict[tuple[str, str], list[np.ndarray]] = {}
    states_by_law: dict[str, np.ndarray] = {}
    worst_by_law: dict[str, float] = {}
    for gc_mode in ("gc frozen+disabled", "gc enabled"):
        for _ in range(args.rounds):
            for law, rec in recs.items():  # interleave so machine-load drift hits both alike
                gc.collect()
                if gc_mode.startswith("gc frozen"):
                    gc.freeze()
                    gc.disable()
                try:
                    ns, states, worst = replay_timed(rig, sc, rec)
                finally:
                    gc.enable()
                    gc.unfreeze()
                results.setdefault((law, gc_mode), []).append(ns)
                states_by_law[law] = np.array([int(x) for x in states])  # deterministic
                worst_by_law[law] = max(worst_by_law.get(law, 0.0), worst)
    for (law, gc_mode), runs in results.items():
        print(f"  {law + ', ' + gc_mode:44s} {fmt_us(np.concatenate(runs))}")
    for law in recs:
        active = states_by_law[law] == int(State.ACTIVE)
        runs = results[(law, "gc frozen+disabled")]
        ns = np.concatenate([r[active] for r in runs])
        print(f"  {law + ', ACTIVE ticks only, gc frozen+disabled':44s} {fmt_us(ns)}")
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        base = replay_baselines(rig, next(iter(recs.values())))
    finally:
        gc.enable()
        gc.unfreeze()
    print(f"  machine load during the replays: {machine_load(load0)}")
    print("  baselines, same snapshots, gc frozen+disabled:")
    for name, ns in base.items():
        print(f"  {'  ' + name:44s} {fmt_us(ns)}")
    est_med = float(np.median(base["SwingEstimator.step (both axes)"])) / 1e3
    for law in recs:
        med = float(np.median(np.concatenate(results[(law, "gc frozen+disabled")]))) / 1e3
        verdict = "met" if med < TARGET_MEDIAN_US else "NOT met"
        print(
            f"  {law}: tick median {med:.1f} µs = {med / est_med:.1f}x a bare estimator step; "
            f"target median < {TARGET_MEDIAN_US:.0f} µs: {verdict}; states over the replay: "
            f"{_state_counts(states_by_law[law])}; replay vs recorded commands max |diff| "
            f"{worst_by_law[law]:.1e}"
        )

    print(
        "\nallocation per tick (separate replays after one warm-up replay, gc enabled; bytes from"
        " tracemalloc, blocks from"
        " sys.getallocatedblocks; 'sum 2nd half' = the per-call net deltas summed over the second"
        " half (steady state), 'traced growth' = traced memory at the end minus at half-way):"
    )
    print(
        f"  {'call':20s} {'net bytes/tick: mean':>21s} {'max':>7s} {'sum':>9s}"
        f" {'sum 2nd half':>12s} {'traced growth 2nd half':>22s}"
        f" {'transient peak bytes: median':>29s} {'p99':>7s} {'max':>7s}"
        f" {'net blocks/tick: mean':>22s} {'min':>5s} {'max':>5s}"
    )
    probes = [(f"{law} tick()", rec, False) for law, rec in recs.items()]
    probes.append(("harness, no-op call", next(iter(recs.values())), True))
    for label, rec, noop in probes:
        a = replay_alloc(rig, sc, rec, noop=noop)
        net, peak, blocks = a["net_bytes"], a["peak_bytes"], a["blocks"]
        print(
            f"  {label:20s} {np.mean(net):21.2f} {np.max(net):7d} {np.sum(net):9d}"
            f" {np.sum(net[net.size // 2 :]):12d} {int(a['growth_2nd_half'][0]):22d}"
            f" {np.median(peak):29.0f} {np.percentile(peak, 99):7.0f} {np.max(peak):7d}"
            f" {np.mean(blocks):22.3f} {np.min(blocks):5d} {np.max(blocks):5d}"
        )

    names = [n for n in args.loop_scenarios.split(",") if n]
    if names:
        bench_closed_loop(rig, names)


def _state_counts(states: np.ndarray) -> dict[str, int]:
    values, counts = np.unique(states, return_counts=True)
    return {State(int(v)).name: int(n) for v, n in zip(values, counts, strict=True)}


if __name__ == "__main__":
    main()
