"""``ppcdm sim``: run a scenario offline on the software rig and print its metrics.

Imports the simulator lazily (only this command needs it). Prints a short table, or one JSON
object with ``--json``; ``--compare`` runs the crane without PP-PCDM first and adds the
reductions (eqs. 53-55). ``--out X.csv`` writes one row per physics step and a sidecar
``X.meta.json`` (scenario, controller, seed, weight, metrics); with ``--compare`` the run without
PP-PCDM goes to ``X-none.csv`` (and its sidecar), named by ``"baseline"`` in ``X.meta.json``.
``ppcdm report X.csv`` reads them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import SupportsFloat

from tqdm import tqdm

from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.sim_output import finite_json, write_outputs


def _with_overrides(scenario, duration: float | None, seed: int | None):
    """The scenario with CLI overrides applied, validated again like the file itself.

    :raises ConfigError: naming the option, when an override breaks the scenario's rules.
    """
    from ppcdm_ctrl.model.config_loader import load_model
    from sim_plant.scenario import Scenario

    data = scenario.model_dump()
    if duration is not None:
        data["duration_s"] = duration
    if seed is not None:
        data["seed"] = seed
    return load_model(Scenario, f"{scenario.name} with --duration/--seed", data)


def _run(rig, scenario, controller: str, show_progress: bool):
    """One run: open loop (cables detached) for 'none', else the closed loop with that law."""
    from sim_plant.metrics import compute_metrics
    from sim_plant.run import RunResult, run_scenario

    n = round(scenario.duration_s / scenario.physics_dt_s)
    with tqdm(
        total=n,
        desc=f"{scenario.name} [{controller}]",
        unit="step",
        unit_scale=True,
        disable=not show_progress or None,
        leave=False,
        file=sys.stderr,
    ) as bar:

        def progress(i: int, total: int) -> None:
            bar.update(round(i / total * n) - bar.n)

        if controller == "none":
            return run_scenario(rig, scenario, None, controller, progress)
        from ppcdm_ctrl.tools.offline import run_closed_loop

        run = run_closed_loop(rig, scenario, controller, progress)
    figures = compute_metrics(run.record, rig.weight_n, True, t_from_s=scenario.metrics_from_s)
    metrics: dict[str, object] = dict(figures)  # and the closed loop's own
    metrics["controller_counts"] = dict(run.controller.counts)
    if run.controller.law_counts:
        metrics["law_counts"] = run.controller.law_counts  # e.g. mpc solves and fallbacks
    metrics["supervisor_state_end"] = run.controller.supervisor.state.name
    metrics["transitions"] = [
        f"{t.t_s:.3f} s {t.source.name}->{t.target.name}: {t.cause}" for t in run.transitions
    ]
    metrics["realtime_factor"] = scenario.duration_s / run.wall_s
    return RunResult(scenario, controller, run.record, metrics)


def format_table(rows: dict[str, dict[str, object]]) -> str:
    """A short fixed-width table of the key metrics, one column per run."""
    keys = [
        ("theta_x_range_deg", "theta_x range [deg]"),
        ("theta_y_range_deg", "theta_y range [deg]"),
        ("theta_x_rms_deg", "theta_x RMS [deg]"),
        ("theta_y_rms_deg", "theta_y RMS [deg]"),
        ("swing_space_cm2", "swing space [cm^2]"),
        ("lift_tension_range_n", "lifting cable T [N]"),
        ("cable_tension_min_n", "min cable T [N]"),
        ("cable_tension_max_n", "max cable T [N]"),
        ("slack_events", "slack events"),
        ("lift_slack_events", "lift slack events"),
        ("eta_theta_x", "eta theta_x [%]"),
        ("eta_theta_y", "eta theta_y [%]"),
        ("eta_space", "eta space [%]"),
    ]
    names = list(rows)
    width = max(20, *(len(n) + 2 for n in names))
    lines = [f"{'':22}" + "".join(f"{n:>{width}}" for n in names)]
    for key, label in keys:
        if not any(key in r for r in rows.values()):
            continue
        cells = []
        for n in names:
            v = rows[n].get(key)
            if v is None:
                cells.append("-")
            elif isinstance(v, list):
                cells.append(f"[{v[0]:.2f}, {v[1]:.2f}]")
            elif not isinstance(v, SupportsFloat):
                raise TypeError(f"metric {key!r} of run {n!r}: {v!r} is no number")
            elif key.startswith("eta_"):
                cells.append(f"{100 * float(v):.2f}")
            elif isinstance(v, bool | int):
                cells.append(str(v))
            else:
                cells.append(f"{float(v):.2f}")
        lines.append(f"{label:22}" + "".join(f"{c:>{width}}" for c in cells))
    return "\n".join(lines)


def _slack_summary(m: dict[str, object]) -> str:
    """One line on the lifting cable's slack events: how many, how long, the first onsets."""
    times = m.get("lift_slack_times_s")
    onsets = [float(t) for t in times] if isinstance(times, list) else []
    n = m.get("lift_slack_events")
    total = m.get("lift_slack_s")
    more = " ..." if isinstance(n, int) and n > 5 else ""
    at = ", ".join(f"{t:.3f}" for t in onsets[:5]) + more
    secs = float(total) if isinstance(total, SupportsFloat) else float("nan")
    return f"the lifting cable went slack {n} times, {secs:.3f} s in all (at {at} s)"


def cmd_sim(args: argparse.Namespace) -> int:
    """Run ``ppcdm sim``; returns the exit status."""
    from sim_plant.metrics import add_reductions
    from sim_plant.plant import PlantError
    from sim_plant.scenario import load_scenario

    rig = load_rig(args.rig)
    scenario = _with_overrides(load_scenario(args.scenario), args.duration, args.seed)
    if args.out:
        try:  # fail before a long run, not after it
            with open(args.out, "w", encoding="utf-8"):
                pass
        except OSError as exc:
            print(f"--out {args.out}: cannot write: {exc.strerror}", file=sys.stderr)
            return 2
    show = not args.json
    runs = {}
    try:
        if args.compare or args.controller == "none":
            runs["none"] = _run(rig, scenario, "none", show)
        if args.controller != "none":
            runs[args.controller] = _run(rig, scenario, args.controller, show)
    except PlantError as exc:
        print(f"{scenario.name}: cannot simulate: {exc}", file=sys.stderr)
        return 1
    metrics = {name: dict(r.metrics) for name, r in runs.items()}
    if args.compare and args.controller != "none":
        add_reductions(metrics["none"], metrics[args.controller])
    written = []
    if args.out:
        written = write_outputs(args.out, rig, scenario, runs, metrics, args.controller)
    if args.json:
        doc = {
            "scenario": scenario.name,
            "controller": args.controller,
            "metrics": finite_json(metrics[args.controller]),
        }
        if args.compare and args.controller != "none":
            doc["baseline"] = finite_json(metrics["none"])
        print(json.dumps(doc, sort_keys=True))
    else:
        print(f"scenario {scenario.name}: {scenario.duration_s:g} s, seed {scenario.seed}")
        print(format_table(metrics))
        for name, m in metrics.items():
            for line in m.get("transitions", []):
                print(f"[{name}] {line}")
        for name, m in metrics.items():
            if m.get("lifting_cable_slack"):
                print(f"[{name}] SLACK: {_slack_summary(m)}")
        for path in written:
            print(f"wrote {args.out if path == Path(args.out) else path}")
    return 0
