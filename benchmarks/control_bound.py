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
[--no-laws] [--duration S] [--metrics-from S] [--settings JSON]
[--margins [headroom,floor,pull,lift]] (bare: all of them; a list: only those, the others ideal)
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


Job = tuple[str, str, dict]  # scenario, kind, options (duration_s, metrics_from_s, settings)


def run_job(job: Job) -> dict:
    """One scenario x kind ('none', 'feasibility', 'bound', 'bound-push', or a law)."""
    from sim_plant.metrics import compute_metrics
    from sim_plant.scenario import load_scenario

    name, kind, opts = job
    rig = load_rig(RIG_FILE)
    sc = load_scenario(name)
    cut = {k: opts[k] for k in ("duration_s", "metrics_from_s") if opts.get(k) is not None}
    if cut:
        sc = sc.model_validate({**sc.model_dump(), **cut})
    t0 = time.perf_counter()
    out: dict = {"scenario": name, "kind": kind}
    if kind == "none":
        from sim_plant.run import run_scenario

        out["metrics"] = dict(run_scenario(rig, sc).metrics)
    elif kind == "feasibility":
        from ppcdm_ctrl.tools.bound.feasibility import hold_feasibility
        from ppcdm_ctrl.tools.bound.world import World

        f = hold_feasibility(World(rig, sc, opts["margins"]), sample_s=0.01, with_push=True)
        out["summary"] = f.summary(sc.metrics_from_s)
    elif kind.startswith("bound"):
        base, _, weight = kind.partition("/")
        from ppcdm_ctrl.tools.bound.preview import PreviewSettings, preview_bound
        from ppcdm_ctrl.tools.bound.world import World

        changes = {**opts["settings"], "velocity_weight": float(weight)}
        settings = PreviewSettings(**changes, preview_push=base == "bound-push")
        run = preview_bound(World(rig, sc, opts["margins"]), settings)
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


def _cost(job: Job) -> float:
    long = 4.0 if job[0].startswith("sea-state") else 1.0
    kind = job[1].partition("/")[0]
    return long * {"bound": 6.0, "bound-push": 6.0, "none": 0.3, "feasibility": 0.2}.get(kind, 1.0)


def _pct(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{100 * v:.2f}"


def _etas(r: dict | None) -> list[str]:
    if r is None:
        return ["-"] * 3
    return [_pct(r["metrics"].get(e)) for e in ETAS]


def _score(r: dict) -> float:
    """Mean of a run's finite η figures (the push has no x swing)."""
    etas = [r["metrics"].get(e) for e in ETAS]
    good = [v for v in etas if v is not None and math.isfinite(v)]
    return sum(good) / len(good) if good else -math.inf


def _pick_best(results: dict, names: list[str], weights: list[float]) -> list[str]:
    """Store each scenario's best bound run as (name, 'bound') and (name, 'bound-push');
    returns one line per scenario with every run's η."""
    lines = []
    for name in names:
        for base in ("bound", "bound-push"):
            runs = [(w, results.get((name, f"{base}/{w:g}"))) for w in weights]
            runs = [(w, r) for w, r in runs if r is not None]
            if not runs:
                continue
            w, best = max(runs, key=lambda wr: _score(wr[1]))
            results[(name, base)] = {**best, "velocity_weight": w}
            label = name + ("*" if base == "bound-push" else "")
            lines.append(
                f"{label:<13} " + ", ".join(f"{w_:g}: {'/'.join(_etas(r_))}" for w_, r_ in runs)
            )
    return lines


def format_tables(results: dict[tuple[str, str], dict], names: list[str], laws) -> str:
    """The bound's table (η beside the laws') and the limits' table of the bound's runs."""
    lines = []
    head = f"{'scenario':<13} {'infeasible':>10} {'ΔF max/mean N':>13} {'binds':>10}"
    head += f" {'bound ηθx/ηθy/ηS %':>20}"
    for law in laws:
        head += f" {law + ' ηθx/ηθy/ηS %':>20}"
    lines += [head, "-" * len(head)]
    for name in names:
        f = results[(name, "feasibility")]["summary"]
        binds = ",".join(
            k for k in ("lift", "t_max", "floor", "t_min") if f.get(f"binding_{k}_share", 0) > 0.5
        )
        row = f"{name:<13} {100 * f['infeasible_share']:>9.2f}% "
        row += f"{f['residual_max_n']:>6.1f}/{f['residual_mean_infeasible_n']:<6.1f}"
        row += f" {binds or '-':>10} {'/'.join(_etas(results[(name, 'bound')])):>20}"
        for law in laws:
            row += f" {'/'.join(_etas(results.get((name, law)))):>20}"
        lines.append(row)
        if (name, "bound-push") in results:
            row = f"{name + '*':<13} {'':>10} {'':>13} {'':>10} "
            row += f"{'/'.join(_etas(results[(name, 'bound-push')])):>20}"
            lines.append(row)
    lines += ["", "the bound's trajectory (p-p swing angles) and against the limits:"]
    head = (
        f"{'scenario':<13} {'w_rate':>6} {'θx/θy p-p °':>13} {'T min..max N':>14} "
        f"{'T_lift min N':>12} "
        f"{'pull max N':>10} "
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
            pp = f"{m['theta_x_pp_deg']:.3f}/{m['theta_y_pp_deg']:.3f}"
            lines.append(
                f"{label:<13} {r['velocity_weight']:>6g} {pp:>13} "
                f"{m['cable_tension_min_n']:>6.1f}..{m['cable_tension_max_n']:<6.1f} "
                f"{m['lift_tension_min_n']:>12.1f} {m['lift_pull_max_n']:>10.1f} "
                f"{m['cable_speed_max_m_s']:>11.3f} {m['drive_force_max_n']:>9.1f} "
                f"{r['solver_failures']:>8d} {r['solve_s']:>7.1f}"
            )
    return "\n".join(lines)


def _margins(text: str) -> list[str]:
    """The margin names of ``--margins`` (every one for 'all', none for ''), in
    :data:`MARGINS` order; an unknown name exits naming it and the allowed ones."""
    from ppcdm_ctrl.tools.bound.world import MARGINS, margin_set

    if text == "all":
        return list(MARGINS)
    try:
        chosen = margin_set(n for n in text.split(",") if n)
    except ValueError as exc:
        raise SystemExit(f"--margins {text}: {exc}") from None
    return [n for n in MARGINS if n in chosen]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--no-laws", action="store_true", help="skip the hold and acat runs")
    ap.add_argument("--out", metavar="results.json", help="write every run's figures as JSON")
    ap.add_argument("--duration", type=float, metavar="S", help="cut every scenario to S s")
    ap.add_argument("--metrics-from", type=float, metavar="S", help="metrics from S s on")
    ap.add_argument(
        "--rate-weights",
        default="0.01,0.3",
        metavar="W,W",
        help="the bound's rate weights (per (mm/s)²) to run; the best run of each scenario counts",
    )
    ap.add_argument(
        "--settings",
        type=json.loads,
        default={},
        metavar="JSON",
        help="preview-bound settings to change, e.g. '{\"velocity_weight\": 0.1}'",
    )
    ap.add_argument(
        "--margins",
        nargs="?",
        const="all",
        default="",
        metavar="NAMES",
        help="the bound within the margins the controller's targets keep (headroom below "
        "t_max; with the slack guard: floor headroom, pull margin, lifting-cable budget); "
        "NAMES, comma-separated from headroom,floor,pull,lift: only those (the others ideal)",
    )
    args = ap.parse_args()
    margin_names = _margins(args.margins)
    wall0 = time.perf_counter()
    names = [n for n in args.scenarios.split(",") if n]
    laws = () if args.no_laws else LAWS
    rig = load_rig(RIG_FILE)
    from ppcdm_ctrl.tools.bound.preview import PreviewSettings
    from ppcdm_ctrl.tools.bound.world import BoundLimits

    weights = [float(w) for w in args.rate_weights.split(",") if w]
    lim, ps = BoundLimits.from_rig(rig, margin_names), PreviewSettings(**args.settings)
    margins = "no headroom: ideal actuators"
    if margin_names:
        margins = f"the targets' margins: {','.join(margin_names)}"
    print(
        f"rig {RIG_FILE}: T in [{lim.t_min_n:g}, {lim.t_max_n:g}] N ({margins}), cables' "
        f"vertical pull <= {lim.lift_max_n:.1f} N, lifting cable >= "
        f"{lim.lift_floor_n:.2f} N ({lim.lift_floor_n / rig.weight_n:.0%} m g), cable speed "
        f"<= {lim.cable_speed_m_s:g} m/s, "
        f"drive force <= {lim.cable_force_n:g} N (torque limit / drum radius)\n"
        f"preview bound: step {ps.step_s:g} s, horizon {ps.horizon_steps} steps "
        f"({ps.horizon_steps * ps.step_s:g} s), {ps.substeps} RK4 substeps per step, weights "
        f"{ps.position_weight:g}/mm², {'|'.join(f'{w:g}' for w in weights)}/(mm/s)² (the "
        f"better run counts), terminal x"
        f"{ps.terminal_factor:g}, tension {ps.tension_weight:g}/N², step "
        f"{ps.tension_step_weight:g}/N²"
    )
    opts = {
        "duration_s": args.duration,
        "metrics_from_s": args.metrics_from,
        "settings": args.settings,
        "margins": margin_names,
    }
    bounds = [f"bound/{w:g}" for w in weights]
    jobs: list[Job] = [(n, k, opts) for n in names for k in ("none", "feasibility", *bounds, *laws)]
    jobs += [(n, f"bound-push/{w:g}", opts) for n in names if n == "push" for w in weights]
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
    variants = _pick_best(results, names, weights)
    print()
    print(format_tables(results, names, laws))
    print(
        "\ninfeasible = share of the samples (every 10 ms) at which perfect hold (the payload "
        "still relative to the deck) cannot be had within the limits; ΔF = the deck-plane force "
        "then missing (max / mean over those samples); binds = the limits the nearest feasible "
        "tensions sit on in most of them. bound = the preview bound; hold, acat = today's "
        "controller on the direct backend (through the bus: benchmarks/control_quality.py). "
        "push* = the bound that knows the push in advance. '-' = undefined (no x swing in the "
        "push)."
    )
    print("the bound's runs per rate weight (ηθx/ηθy/ηS %; the better counts above):")
    for line in variants:
        print("  " + line)
    for (name, kind), r in sorted(results.items()):
        if r.get("left_active"):
            print(f"note: {name} {kind} left ACTIVE: {r['left_active']}")
    wall = time.perf_counter() - wall0
    print(f"\nwhole run: {len(jobs)} jobs on {args.workers} workers, wall time {wall:.1f} s")
    if args.out:
        runs = [results[j[:2]] for j in jobs]
        doc = {"rig": RIG_FILE, "wall_s": wall, "rate_weights": weights, "runs": runs}
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=1, sort_keys=True, default=float)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
