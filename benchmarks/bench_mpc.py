"""The predictive law's tick against position hold's, in one run, and two QP solvers on its QPs.

Target (issue 14): the ``mpc`` tick median under 1 ms at 200 Hz, with the solver's warm start.

1. The closed loop is recorded once with ``mpc`` on ``--scenario`` (default sea-state-3, the
   hardest; ``--duration`` s) as ``bench_tick`` does it; then fresh controllers replay the
   snapshots, ``hold`` and ``mpc`` (warm, and cold: no dual start) in turn, ``--rounds``
   times, and ``tick()`` alone is timed (ns). Printed: median, p99, max per law and the
   median ratio mpc / hold of the same run. The mpc replay's fallbacks are printed too.
2. Solvers: the QPs of the mpc replay (every ``--every``-th tick) are rebuilt and solved by
   DAQP (cold and warm from the previous QP's multipliers) and, if installed, OSQP (its
   sparse ADMM, warm from the previous primal/dual; tolerances 1e-5), solve call only:
   median and p99, and the largest difference of the first step's tensions from DAQP's.

Run: .venv/bin/python benchmarks/bench_mpc.py [--scenario sea-state-3] [--duration 30]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import daqp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_tick import HEADER, copy_snapshot, fmt_us, record_closed_loop

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.laws import mpc
from ppcdm_ctrl.model.params import load_rig
from sim_plant.scenario import load_scenario

RIG_FILE = os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml")
TARGET_MEDIAN_US = 1000.0


def replay(rig, scenario, rec, law: str, warm: bool = True, qps: list | None = None, every=1):
    """tick() ns per call of a fresh controller fed the recorded snapshots; its law counts."""
    ctl = Controller(rig, law, base_z_m=scenario.base_height_m)
    st = ctl._law_in.state
    if st is not None:
        st.warm_start = warm
    snap = SensorSnapshot()
    pc = time.perf_counter_ns
    ns = np.empty(len(rec.times), dtype=np.int64)
    real_solve = daqp.solve
    for i, (now, dt, src) in enumerate(zip(rec.times, rec.dts, rec.snaps, strict=True)):
        copy_snapshot(src, snap)
        if i == 0:
            ctl.start(now)
        if qps is not None and i % every == 0:
            mpc.daqp.solve = _capture(real_solve, qps)
        t0 = pc()
        ctl.tick(now, dt, snap)
        ns[i] = pc() - t0
        mpc.daqp.solve = real_solve
    return ns, ctl.law_counts


def _capture(real, sink: list):
    def solve(h, f, a, bu, bl, sense, **kw):
        sink.append((h.copy(), f.copy(), a.copy(), bu.copy(), bl.copy(), sense.copy()))
        return real(h, f, a, bu, bl, sense, **kw)

    return solve


def bench_solvers(qps: list) -> None:
    pc = time.perf_counter_ns
    n = len(qps)
    print(
        f"\nsolvers on {n} of the replay's QPs ({qps[0][0].shape[0]} variables, "
        f"{qps[0][2].shape[0]} general constraints + bounds); solve call only:"
    )
    ref = []
    for label, warm in (("DAQP cold", False), ("DAQP warm", True)):
        ns = np.empty(n, dtype=np.int64)
        lam = None
        for i, (h, f, a, bu, bl, sense) in enumerate(qps):
            kw = {"dual_start": lam} if warm and lam is not None and lam.size == bu.size else {}
            t0 = pc()
            x, _, _flag, info = daqp.solve(h, f, a, bu, bl, sense.copy(), **kw)
            ns[i] = pc() - t0
            lam = info["lam"]
            if not warm:
                ref.append(x[:3].copy())
        print(f"  {label:10s}: {fmt_us(ns)}")
    try:
        import osqp
        from scipy import sparse
    except ImportError:
        print("  OSQP: not installed (pip install osqp) - skipped")
        return
    ns = np.empty(n, dtype=np.int64)
    worst = 0.0
    nv = qps[0][0].shape[0]
    solver = None
    for i, (h, f, a, bu, bl, _sense) in enumerate(qps):
        amat = sparse.csc_matrix(np.vstack((np.eye(nv), a)))
        p = sparse.csc_matrix(np.triu(h))
        t0 = pc()
        if solver is None:
            solver = osqp.OSQP()
            solver.setup(p, f, amat, bl, bu, verbose=False, eps_abs=1e-5, eps_rel=1e-5,
                         warm_starting=True, polishing=False)  # fmt: skip
        else:
            solver.update(q=f, l=bl, u=bu, Px=sparse.triu(p).data, Ax=amat.data)
        res = solver.solve()
        ns[i] = pc() - t0
        worst = max(worst, float(np.max(np.abs(res.x[:3] - ref[i]))))
    print(
        f"  OSQP warm : {fmt_us(ns)}  (update + solve; first step differs from DAQP by "
        f"up to {worst:.3f} N)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="sea-state-3")
    ap.add_argument("--duration", type=float, default=30.0, help="seconds of the scenario")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--every", type=int, default=10, help="keep every n-th QP for the solvers")
    ap.add_argument("--config", default=RIG_FILE, help="rig file or overlay (default rig.yaml)")
    args = ap.parse_args()
    rig = load_rig(args.config)
    print(f"config {args.config}: estimator {rig.controller.estimator.model}")
    sc = load_scenario(args.scenario)
    sc = sc.model_copy(update={"duration_s": args.duration})
    print(f"recording {args.scenario}, {args.duration:g} s, mpc ...", flush=True)
    rec = record_closed_loop(rig, sc, "mpc")
    res: dict[str, list[np.ndarray]] = {"hold": [], "mpc": [], "mpc cold": []}
    counts = {}
    for _ in range(args.rounds):
        for label, law, warm in (("hold", "hold", True), ("mpc", "mpc", True),
                                 ("mpc cold", "mpc", False)):  # fmt: skip
            ns, c = replay(rig, sc, rec, law, warm)
            res[label].append(ns)
            counts[label] = c
    print(f"\ntick() over {len(rec.times)} ticks x {args.rounds} rounds (load {os.getloadavg()}):")
    print(HEADER)
    med = {}
    for label, runs in res.items():
        ns = np.concatenate(runs)
        med[label] = float(np.median(ns))
        extra = f"  law counts (last round) {counts[label]}" if counts[label] else ""
        print(f"  {label:9s}: {fmt_us(ns)}{extra}")
    ratio = med["mpc"] / med["hold"]
    ok = "meets" if med["mpc"] / 1e3 < TARGET_MEDIAN_US else "MISSES"
    print(f"\nmpc / hold median ratio {ratio:.1f}x; mpc median {med['mpc'] / 1e3:.0f} us "
          f"{ok} the {TARGET_MEDIAN_US:.0f} us target")  # fmt: skip
    qps: list = []
    replay(rig, sc, rec, "mpc", True, qps, args.every)
    bench_solvers(qps)


if __name__ == "__main__":
    main()
