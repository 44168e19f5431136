"""Sweep throughput: runs per minute of ``ppcdm tune``'s machinery on this machine.

Runs the first ``--runs`` runs of a sweep file (default: config/sweeps/hold-gains.yaml, all 200)
two ways in the same process and prints both and their ratio:

* baseline: the worker function called serially in this process (no Dask);
* Dask: a local cluster of ``--workers`` worker processes, exactly as ``ppcdm tune`` runs it
  (journal written, results collected), cluster start-up timed apart.

The ratio is the parallel speed-up the cluster gives over one core; on a 2-core machine the
ceiling is 2. Run: .venv/bin/python benchmarks/bench_sweep.py [--runs N] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ppcdm_ctrl.tools.sweep_executor import execute
from ppcdm_ctrl.tools.sweep_journal import Journal
from ppcdm_ctrl.tools.sweep_plan import plan
from ppcdm_ctrl.tools.sweep_spec import load_sweep
from ppcdm_ctrl.tools.sweep_worker import run_task

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default=str(REPO / "config" / "sweeps" / "hold-gains.yaml"))
    ap.add_argument("--runs", type=int, default=200, help="first N runs of the sweep")
    ap.add_argument("--serial-runs", type=int, default=20, help="runs for the serial baseline")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    sweep, rig_path = load_sweep(args.sweep)
    tasks = plan(sweep, args.sweep, rig_path)[: args.runs]
    simulated = sum(t.scenario["duration_s"] for t in tasks)
    print(f"{len(tasks)} runs of {sweep.name}, {simulated:.0f} s simulated in all")

    run_task(tasks[0])  # numba's cache load, imports: not part of the serial figure
    serial = tasks[: args.serial_runs]
    t0 = time.perf_counter()
    for t in serial:
        run_task(t)
    serial_s = time.perf_counter() - t0
    serial_rate = 60.0 * len(serial) / serial_s
    print(
        f"serial, in process:      {len(serial)} runs in {serial_s:.1f} s = "
        f"{serial_rate:.1f} runs/min"
    )

    with tempfile.TemporaryDirectory() as tmp:
        ex = execute(tasks, Journal(Path(tmp) / "runs.jsonl"), None, args.workers, True)
    print(
        f"Dask, {ex.workers} local workers:  {ex.ran} runs in {ex.elapsed_s:.1f} s = "
        f"{ex.runs_per_minute:.1f} runs/min (cluster start {ex.startup_s:.1f} s)"
    )
    print(f"speed-up over serial: {ex.runs_per_minute / serial_rate:.2f}x")
    if ex.lost:
        print(f"lost runs: {len(ex.lost)}: {ex.lost[0]}")


if __name__ == "__main__":
    main()
