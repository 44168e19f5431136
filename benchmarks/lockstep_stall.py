"""A lockstep bus run with a wall-clock stall in one plant step, against the same run without it.

What a loaded machine does to a lockstep run through the bus (ppcdm_ctrl/tools/hil.py,
``clocking="sync"``), made repeatable: at plant time ``--at`` one physics step stalls for
``--stall`` seconds of wall time, either in the rig's thread only (``--kind thread``: a sleep, the
other threads run on) or in the whole process (``--kind process``: a C call that keeps the GIL,
so no thread runs Python, as when the process gets no CPU). Printed: the end state, the
supervisor's transitions after ACTIVE, and whether the truth record equals the unstalled run's
(largest swing-angle difference). Lockstep runs are deterministic, so any difference is the
stall's.

Run: .venv/bin/python benchmarks/lockstep_stall.py [--kind process] [--stall 1.05]
(on another tree: PYTHONPATH=/that/tree, from that tree, to compare before and after).
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import time

import numpy as np

from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.hil import run_hil
from sim_plant import plant as plant_module
from sim_plant.observe import TRUTH_INDEX
from sim_plant.scenario import Scenario, load_scenario

RIG_FILE = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml"))


def _stall(kind: str, seconds: float) -> None:
    if kind == "thread":
        time.sleep(seconds)
    else:  # ctypes.PyDLL keeps the GIL through the call
        ctypes.PyDLL(None).poll(None, 0, round(1000 * seconds))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", choices=("thread", "process"), default="process")
    ap.add_argument("--stall", type=float, default=1.05, help="seconds of wall time")
    ap.add_argument("--at", type=float, default=2.0, help="plant time of the stall, s")
    ap.add_argument("--scenario", default="table4-5deg")
    ap.add_argument("--duration", type=float, default=4.0, help="scenario length, s")
    ap.add_argument("--law", default="hold")
    args = ap.parse_args()
    rig = load_rig(RIG_FILE)
    data = load_scenario(args.scenario).model_dump()
    data.update(duration_s=args.duration)
    scenario = Scenario.model_validate(data)
    reference = run_hil(rig, scenario, args.law)

    step = plant_module.Plant.step
    stalled: list[float] = []

    def stalling_step(self, *a, **k):
        if not stalled and self.t >= args.at:
            t0 = time.monotonic()
            _stall(args.kind, args.stall)
            stalled.append(time.monotonic() - t0)
        return step(self, *a, **k)

    plant_module.Plant.step = stalling_step  # type: ignore[method-assign]
    keep: dict = {}
    run = run_hil(rig, scenario, args.law, keep=keep)
    plant_module.Plant.step = step  # type: ignore[method-assign]
    n = min(len(run.record), len(reference.record))
    col = [TRUTH_INDEX["theta_x_rad"], TRUTH_INDEX["theta_y_rad"]]
    diff = np.abs(run.record[:n, col] - reference.record[:n, col]).max()
    clock = keep.get("clock")
    after = [f"{t.t_s:.3f} s {t.target.name}: {t.cause}" for t in run.transitions[2:]]
    print(
        f"{args.scenario} {args.law}, {args.kind} stall {1e3 * stalled[0]:.0f} ms at plant "
        f"{args.at:g} s: end {run.controller.supervisor.state.name}; after ACTIVE: "
        f"{'; '.join(after) or 'nothing'}; lockstep timeouts "
        f"{getattr(clock, 'timeouts', 'n/a')}; truth equal to the unstalled run's: "
        f"{np.array_equal(run.record, reference.record)} (max |dθ| {math.degrees(diff):.2e}°)"
    )


if __name__ == "__main__":
    main()
