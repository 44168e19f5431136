"""``ppcdm tune SWEEP.yaml``: run a tuning sweep and say which settings are best.

Writes into ``--out`` (default ``sweeps/NAME``): ``runs.jsonl`` (the journal: resume reads it),
``results.parquet`` and ``results.csv`` (a row per run, every parameter and figure),
``settings.csv`` (the settings ranked), ``pareto.png`` (residual swing space against peak cable
tension) and ``best.yaml`` (the best acceptable setting as a config overlay that ``ppcdm
check-config``, ``ppcdm sim --rig`` and ``ppcdm run --config`` accept).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

EXIT_INTERRUPTED = 130


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add ``tune``'s arguments; the handler is :func:`run`."""
    p.add_argument("sweep", metavar="SWEEP.yaml", help="sweep file (see config/sweeps/)")
    p.add_argument("--out", metavar="DIR", help="results directory (default: sweeps/NAME)")
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="a running Dask scheduler; default: a local cluster on this machine",
    )
    p.add_argument(
        "--workers", type=int, metavar="N", help="local cluster size (default: one per core)"
    )
    p.add_argument("--fresh", action="store_true", help="discard earlier results, run all again")
    p.add_argument("--top", type=int, default=10, metavar="N", help="settings to print (10)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the sweep; 0 when every run finished, 1 when some were lost, 130 on Ctrl-C."""
    from ppcdm_ctrl.tools.sweep_plan import plan
    from ppcdm_ctrl.tools.sweep_spec import load_sweep, resolved_copy

    check_cluster_options(args)
    sweep, rig_path = load_sweep(args.sweep)
    check_metric_names(sweep, args.sweep)
    tasks = plan(sweep, args.sweep, rig_path)
    out = Path(args.out or Path("sweeps") / sweep.name)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.yaml").write_text(resolved_copy(sweep, args.sweep, rig_path), encoding="utf-8")
    n_settings = len({t.setting_id for t in tasks})
    where = args.scheduler or f"a local Dask cluster of {args.workers or 'one worker per core'}"
    print(
        f"sweep {sweep.name}: {len(tasks)} runs = {n_settings} settings x "
        f"{len(sweep.scenarios)} scenarios x {len(sweep.seeds)} seeds, on {where}"
    )
    journal, ex = execute_sweep(tasks, out, args)
    if ex is None:
        return 1
    return summarise(sweep, rig_path, tasks, journal, out, ex, args.top)


def check_cluster_options(args: argparse.Namespace) -> None:
    """``--workers`` is a local cluster's size: at least 1, and not with ``--scheduler``.

    :raises ConfigError: naming the option.
    """
    from ppcdm_ctrl.model.config_loader import ConfigError

    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", [f"value {args.workers} is not allowed: at least 1"])
    if args.workers is not None and args.scheduler:
        raise ConfigError("--workers", ["a cluster (--scheduler) brings its own workers"])


def execute_sweep(tasks, out: Path, args: argparse.Namespace):
    """Run what *out*'s journal lacks (all, after emptying it, with ``--fresh``) on the cluster
    the options name; ``(journal, execution)``, the execution None when the cluster was refused
    (its workers run other code: said on stderr)."""
    from ppcdm_ctrl.tools.sweep_executor import ClusterMismatchError, execute
    from ppcdm_ctrl.tools.sweep_journal import Journal
    from ppcdm_ctrl.tools.sweep_plan import code_fingerprint

    journal = Journal(out / "runs.jsonl")
    if args.fresh and journal.path.exists():
        journal.path.unlink()
    code = code_fingerprint() if args.scheduler else None  # a cluster may run other code
    try:
        return journal, execute(tasks, journal, args.scheduler, args.workers, expected_code=code)
    except ClusterMismatchError as exc:
        print(f"--scheduler {args.scheduler}: {exc}", file=sys.stderr)
        return journal, None


def check_metric_names(sweep, where) -> None:
    """Objective, constraints and Pareto axes must name figures the runs produce."""
    from ppcdm_ctrl.model.config_loader import ConfigError
    from ppcdm_ctrl.tools.sweep_worker import METRIC_COLUMNS

    named = {"objective.metric": sweep.objective.metric}
    named |= {f"constraints.{k}": k for k in sweep.constraints}
    named |= {"pareto.x": sweep.pareto.x, "pareto.y": sweep.pareto.y}
    bad = [
        f"{key}: {metric!r} is not a run figure; use one of {', '.join(METRIC_COLUMNS)}"
        for key, metric in named.items()
        if metric not in METRIC_COLUMNS
    ]
    if bad:
        raise ConfigError(where, bad)


def summarise(sweep, rig_path, tasks, journal, out: Path, ex, top: int) -> int:
    """Write the tables, the front and the overlay; print the ranking; the exit status."""
    from ppcdm_ctrl.model.params import load_rig
    from ppcdm_ctrl.tools.sweep_results import plot_front, settings_of, write_settings, write_table

    settings, rows = settings_of(tasks, journal.load(), sweep)
    written = write_table(rows, out) if rows else []
    write_settings(settings, sweep, out / "settings.csv")
    written.append(out / "settings.csv")
    if rows:
        plot_front(settings, sweep, out / "pareto.png")
        written.append(out / "pareto.png")
    print(format_ranking(settings, sweep, top))
    best = settings[0] if settings and settings[0].acceptable else None
    missing = len(tasks) - len(rows)
    (out / "best.yaml").unlink(missing_ok=True)  # never leave an earlier sweep's answer behind
    if missing:  # a partial sweep's best is no answer
        print(f"{missing} of {len(tasks)} runs missing: no best.yaml until the sweep is complete")
    elif best is not None:
        from ppcdm_ctrl.model.overlay import write_overlay

        path = out / "best.yaml"
        rig_params = {k: v for k, v in best.params.items() if not k.startswith("scenario.")}
        write_overlay(
            path,
            rig_path,
            rig_params,
            f"ppcdm tune {sweep.name}: best acceptable setting, "
            f"{sweep.objective.aggregate} {sweep.objective.metric} = {best.objective:.6g} "
            f"over {len(best.runs)} runs ({time.strftime('%Y-%m-%d %H:%M')})",
        )
        load_rig(path)  # what we hand on must validate
        written.append(path)
        for key, values in sweep.grid().items():
            if len(values) > 2 and best.params[key] in (min(values), max(values)):
                print(f"note: the best {key} = {best.params[key]} is at the end of its range")
    else:
        print("no acceptable setting: no overlay written (see settings.csv for why)")
    for p in written:
        print(f"wrote {p}")
    if ex.ran:
        print(
            f"throughput: {ex.ran} runs in {ex.elapsed_s:.1f} s = "
            f"{ex.runs_per_minute:.1f} runs/min "
            f"on {ex.workers} workers (cluster start {ex.startup_s:.1f} s; "
            f"{ex.skipped} runs resumed from the journal)"
        )
    elif ex.skipped:
        print(f"all {ex.skipped} runs were already in {journal.path}: nothing to run")
    for line in ex.lost:
        print(f"lost: {line}", file=sys.stderr)
    if ex.interrupted:
        done = ex.skipped + ex.ran
        print(
            f"interrupted: {done} of {len(tasks)} runs are in {journal.path}; "
            "run the same command again to finish the rest",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    if ex.lost:
        print(
            f"{len(ex.lost)} runs lost: run the same command again to retry them", file=sys.stderr
        )
        return 1
    return 0


def format_ranking(settings, sweep, top: int) -> str:
    """The best *top* settings, a line each: parameters, objective, Pareto axes, verdict."""
    if not settings:
        return "no settings"
    keys = list(settings[0].params)
    obj = f"{sweep.objective.aggregate} {sweep.objective.metric}"
    head = [*(k.split(".")[-1] for k in keys), obj, f"max {sweep.pareto.y}", "verdict"]
    lines = []
    for i, s in enumerate(settings[:top], 1):
        verdict = "ok" + (" (Pareto)" if s.on_front else "") if s.acceptable else s.problems[0]
        cells = [
            *(_fmt(s.params[k]) for k in keys),
            _fmt(s.objective),
            _fmt(s.pareto_y),
            verdict,
        ]
        lines.append([str(i), *cells])
    widths = [max(len(r[j]) for r in [["#", *head], *lines]) for j in range(len(head) + 1)]
    rows = [["#", *head], *lines]
    text = [
        "  ".join(
            c.rjust(w) if j < len(head) else c
            for j, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    ]
    n_ok = sum(s.acceptable for s in settings)
    text.append(
        f"{n_ok} of {len(settings)} settings acceptable; best first ({sweep.objective.goal})"
    )
    return "\n".join(text)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)
