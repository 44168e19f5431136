"""The control bound per standard scenario: what any controller could achieve within the limits.

For each scenario (Table 4 5° and 10°, sea states 1-3, the push of Fig. 25):

* **perfect hold**: the share of time at which holding the payload still relative to the deck
  is infeasible within the limits (tensions in [t_min, t_max], the cables' vertical pull within
  the allocation's limit, the lifting cable at or above 10 % of m g), the largest and the mean
  missing force, and which limits bind then (``ppcdm_ctrl.tools.bound.feasibility``);
* **the preview bound**: an ideal-actuator controller with the ship's motion known ahead and
  the true state fed back (``ppcdm_ctrl.tools.bound.preview``), its η figures against the crane
  without PP-PCDM and the figures of its trajectory against the limits;
* beside them, ``hold`` and ``acat`` from a run of today's controller in the same invocation
  (the offline closed loop on the direct backend, ``config/rig.yaml`` as it is: sensor noise
  and delay, the drives' limits; ``--no-laws`` skips them). η as ``sim_plant.metrics``
  computes it (peak-to-peak angles, π/4 Δx Δy swing space, against the uncontrolled run).

The push is not previewed (no controller knows it in advance); ``push*`` is the bound that
knows it, for comparison. Runs are spread over ``--workers`` processes (default 2).

Run: nice -n 10 .venv/bin/python benchmarks/control_bound.py [--scenarios a,b] [--out x.json]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time

from ppcdm_ctrl.model.params import load_rig

RIG_FILE = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml"))
SCENARIOS = ("table4-5deg", "table4-10deg", "sea-state-1", "sea-state-2", "sea-state-3", "push")
LAWS = ("hold", "acat")
ETAS = ("eta_theta_x", "eta_theta_y", "eta_space")


def run_job(job: tuple[str, str]) -> dict:
    """One scenario x kind ('none', 'feasibility', 'bound', 'bound-push', or a law)."""
    from sim_plant.metrics import compute_metrics
    from sim_plant.scenario import load_scenario

    name, kind = job
    rig = load_rig(RIG_FILE)
    sc = load_scenario(name)
    t0 = time.perf_counter()
    out: dict = {"scenario": name, "kind": kind}
    if kind == "none":
        from sim_plant.run import run_scenario

        out["metrics"] = dict(run_scenario(rig, sc).metrics)
    elif kind == "feasibility":
        from ppcdm_ctrl.tools.bound.feasibility import hold_feasibility
        from ppcdm_ctrl.tools.bound.world import World

        f = hold_feasibility(World(rig, sc), sample_s=0.01, with_push=True)
        out["summary"] = f.summary(sc.metrics_from_s)
    elif kind.startswith("bound"):
        from ppcdm_ctrl.tools.bound.preview import PreviewSettings, preview_bound
        from ppcdm_ctrl.tools.bound.world import World

        settings = PreviewSettings(preview_push=kind == "bound-push")
        run = preview_bound(World(rig, sc), settings)
        out["metrics"] = run.metrics(sc.metrics_from_s)
        out["solver_failures"] = run.solver_failures
        out["solve_s"] = run.solve_s
        out["settings"] = {k: getattr(settings, k) for k in settings.__dataclass_fields__}
    else:
        from ppcdm_ctrl.tools.offline import run_closed_loop

        run = run_closed_loop(rig, sc, kind)
        m = dict(compute_metrics(run.record, rig.weight_n, True, t_from_s=sc.metrics_from_s))
        out["metrics"] = m
        out["left_active"] = [
            [t.t_s, t.target.name, t.cause] for t in run.transitions if t.source.name == "ACTIVE"
        ]
    out["wall_s"] = time.perf_counter() - t0
    return out


def _cost(job: tuple[str, str]) -> float:
    long = 4.0 if job[0].startswith("sea-state") else 1.0
    return long * {"bound": 6.0, "bound-push": 6.0, "none": 0.3, "feasibility": 0.2}.get(
        job[1], 1.0
    )


def _pct(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{100 * v:.1f}"


def _etas(r: dict | None) -> list[str]:
    if r is None:
        return ["-"] * 3
    return [_pct(r["metrics"].get(e)) for e in ETAS]


def format_tables(results: dict[tuple[str, str], dict], names: list[str], laws) -> str:
    """The bound's table (η beside the laws') and the limits' table of the bound's runs."""
    lines = []
    head = f"{'scenario':<13} {'hold infeasible':>15} {'ΔF max/mean N':>13} {'binds':>12}"
    head += f" {'bound ηθx/ηθy/ηS %':>19}"
    for law in laws:
        head += f" {law + ' ηθx/ηθy/ηS %':>19}"
    lines += [head, "-" * len(head)]
    for name in names:
        f = results[(name, "feasibility")]["summary"]
        binds = ",".join(
            k for k in ("lift", "t_max", "floor", "t_min") if f.get(f"binding_{k}_share", 0) > 0.5
        )
        row = f"{name:<13} {100 * f['infeasible_share']:>14.2f}% "
        row += f"{f['residual_max_n']:>6.1f}/{f['residual_mean_infeasible_n']:<6.1f}"
        row += f" {binds or '-':>12} {'/'.join(_etas(results[(name, 'bound')])):>19}"
        for law in laws:
            row += f" {'/'.join(_etas(results.get((name, law)))):>19}"
        lines.append(row)
        if (name, "bound-push") in results:
            row = f"{name + '*':<13} {'':>15} {'':>13} {'':>12} "
            row += f"{'/'.join(_etas(results[(name, 'bound-push')])):>19}"
            lines.append(row)
    lines += ["", "the bound's trajectory against the limits:"]
    head = (
        f"{'scenario':<13} {'T min..max N':>14} {'T_lift min N':>12} {'pull max N':>10} "
        f"{'|L̇| max m/s':>11} {'τ/r max N':>9} {'QP fails':>8} {'solve s':>7}"
    )
    lines += [head, "-" * len(head)]
    for name in names:
        for kind in ("bound", "bound-push"):
            r = results.get((name, kind))
            if r is None:
                continue
            m = r["metrics"]
            label = name + ("*" if kind == "bound-push" else "")
            lines.append(
                f"{label:<13} {m['cable_tension_min_n']:>6.1f}..{m['cable_tension_max_n']:<6.1f} "
                f"{m['lift_tension_min_n']:>12.1f} {m['lift_pull_max_n']:>10.1f} "
                f"{m['cable_speed_max_m_s']:>11.3f} {m['drive_force_max_n']:>9.1f} "
                f"{r['solver_failures']:>8d} {r['solve_s']:>7.1f}"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--no-laws", action="store_true", help="skip the hold and acat runs")
    ap.add_argument("--out", metavar="results.json", help="write every run's figures as JSON")
    args = ap.parse_args()
    wall0 = time.perf_counter()
    names = [n for n in args.scenarios.split(",") if n]
    laws = () if args.no_laws else LAWS
    rig = load_rig(RIG_FILE)
    from ppcdm_ctrl.tools.bound.preview import PreviewSettings
    from ppcdm_ctrl.tools.bound.world import BoundLimits

    lim, ps = BoundLimits.from_rig(rig), PreviewSettings()
    print(
        f"rig {RIG_FILE}: T in [{lim.t_min_n:g}, {lim.t_max_n:g}] N (no headroom: ideal "
        f"actuators), cables' vertical pull <= {lim.lift_max_n:.1f} N, lifting cable >= "
        f"{lim.lift_floor_n:.2f} N (10 % m g), cable speed <= {lim.cable_speed_m_s:g} m/s, "
        f"drive force <= {lim.cable_force_n:g} N (torque limit / drum radius)\n"
        f"preview bound: step {ps.step_s:g} s, horizon {ps.horizon_steps} steps "
        f"({ps.horizon_steps * ps.step_s:g} s), {ps.substeps} RK4 substeps per step"
    )
    jobs = [(n, k) for n in names for k in ("none", "feasibility", "bound", *laws)]
    jobs += [(n, "bound-push") for n in names if n == "push"]
    results: dict[tuple[str, str], dict] = {}
    with mp.get_context("spawn").Pool(args.workers) as pool:
        for r in pool.imap_unordered(run_job, sorted(jobs, key=_cost, reverse=True)):
            results[(r["scenario"], r["kind"])] = r
            print(
                f"  done {r['scenario']} / {r['kind']} in {r['wall_s']:.1f} s "
                f"({len(results)}/{len(jobs)}, {time.perf_counter() - wall0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    from sim_plant.metrics import add_reductions

    for (name, kind), r in results.items():
        if kind not in ("none", "feasibility"):
            add_reductions(results[(name, "none")]["metrics"], r["metrics"])
    print()
    print(format_tables(results, names, laws))
    print(
        "\nhold infeasible = share of the samples (every 10 ms) at which perfect hold cannot be "
        "had within the limits; ΔF = the missing deck-plane force then (max / mean over those "
        "samples); binds = limits the nearest feasible tensions sit on in most of them. push* = "
        "the bound that knows the push in advance. '-' = undefined (no x swing in the push)."
    )
    for (name, kind), r in sorted(results.items()):
        if r.get("left_active"):
            print(f"note: {name} {kind} left ACTIVE: {r['left_active']}")
    wall = time.perf_counter() - wall0
    print(f"\nwhole run: {len(jobs)} jobs on {args.workers} workers, wall time {wall:.1f} s")
    if args.out:
        doc = {"rig": RIG_FILE, "wall_s": wall, "runs": [results[j] for j in jobs]}
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=1, sort_keys=True, default=float)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
