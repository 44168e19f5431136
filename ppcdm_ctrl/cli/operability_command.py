"""``ppcdm operability``: for one controller and its settings, which sea states stay workable.

Runs the offline closed loop over a grid of significant wave height and peak period (a sweep of
the base scenario's ``ship.significant_height_m`` and ``ship.peak_period_s``, on the same Dask
machinery as ``ppcdm tune``, so it resumes and scales out the same way) and writes
``operability.png`` (the heat map), ``operability.csv`` (a row per sea state) and the runs'
table into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_HS_M = "1,2,3,4,5"
DEFAULT_TP_S = "5,7,9,11,13"
SETTLE_KEY = "scenario.metrics_from_s"
SHIP_START_KEY = "scenario.ship.start"


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add ``operability``'s arguments; the handler is :func:`run`."""
    from ppcdm_ctrl.cli.main import DEFAULT_RIG

    p.add_argument("--rig", default=str(DEFAULT_RIG), help="rig or overlay file (%(default)s)")
    p.add_argument("--law", help="control law (default: the rig's controller.law)")
    p.add_argument(
        "--scenario", default="sea-state-2", help="base scenario, a 'waves' ship (%(default)s)"
    )
    p.add_argument("--hs", default=DEFAULT_HS_M, metavar="LIST", help="Hs values, m (%(default)s)")
    p.add_argument("--tp", default=DEFAULT_TP_S, metavar="LIST", help="Tp values, s (%(default)s)")
    p.add_argument("--seeds", default="1", metavar="LIST", help="wave seeds (%(default)s)")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="each run (60)")
    p.add_argument(
        "--ship-start",
        choices=("steady", "rest"),
        default="steady",
        help="the ship on the sea's steady-state motion at t = 0, or upright and still "
        "(a roll transient of ~17 s) (%(default)s)",
    )
    p.add_argument(
        "--settle",
        type=float,
        default=20.0,
        metavar="S",
        help="figures ignore the first S s (the engage and the payload settling; %(default)s)",
    )
    p.add_argument(
        "--metric", default="theta_max_abs_deg", help="residual swing figure (%(default)s)"
    )
    p.add_argument("--limit", type=float, default=1.0, help="workable if <= this (%(default)s)")
    p.add_argument("--out", metavar="DIR", help="results directory (default: operability/LAW)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler")
    p.add_argument("--workers", type=int, metavar="N", help="local cluster size (one per core)")
    p.add_argument("--fresh", action="store_true", help="discard earlier results")
    p.set_defaults(handler=run)


def _numbers(option: str, text: str, kind=float) -> list:
    from ppcdm_ctrl.model.config_loader import ConfigError

    try:
        values = [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(option, [f"{text!r} is not a comma-separated list of numbers"]) from None
    if not values or len(set(values)) != len(values):
        raise ConfigError(option, [f"{text!r}: give distinct values"])
    return sorted(values)


def run(args: argparse.Namespace) -> int:
    """Run the grid, draw the map; 0 when every run finished, else as ``ppcdm tune``."""
    from ppcdm_ctrl.cli.tune_command import check_cluster_options, check_metric_names, execute_sweep
    from ppcdm_ctrl.model.config_loader import ConfigError, load_model
    from ppcdm_ctrl.model.params import load_rig
    from ppcdm_ctrl.tools import operability_map as omap
    from ppcdm_ctrl.tools.sweep_plan import plan
    from ppcdm_ctrl.tools.sweep_results import settings_of, write_table
    from ppcdm_ctrl.tools.sweep_spec import Sweep
    from sim_plant.scenario import load_scenario

    check_cluster_options(args)
    rig_path = Path(args.rig).resolve()
    law = args.law or load_rig(rig_path).controller.law
    if load_scenario(args.scenario).ship.model != "waves":
        raise ConfigError(args.scenario, ["ship.model: the operability map needs a 'waves' ship"])
    hs, tp = _numbers("--hs", args.hs), _numbers("--tp", args.tp)
    spec = {
        "kind": "sweep",
        "name": f"operability-{law}",
        "law": law,
        "rig": str(rig_path),
        "parameters": {
            omap.HS_KEY: hs,
            omap.TP_KEY: tp,
            SETTLE_KEY: [args.settle],
            SHIP_START_KEY: [args.ship_start],
        },
        "scenarios": [args.scenario],
        "seeds": _numbers("--seeds", args.seeds, int),
        "duration_s": args.duration,
        "objective": {"metric": args.metric, "goal": "minimise", "aggregate": "max"},
        "pareto": {"x": args.metric, "y": "cable_tension_max_n"},
    }
    sweep = load_model(Sweep, "ppcdm operability options", spec)
    check_metric_names(sweep, "--metric")
    tasks = plan(sweep, "ppcdm operability", rig_path)
    out = Path(args.out or Path("operability") / law)
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"operability of {law} on {rig_path.name}: {len(hs)} Hs x {len(tp)} Tp x "
        f"{len(sweep.seeds)} seeds = {len(tasks)} runs of {args.duration:g} s ({args.scenario})"
    )
    journal, ex = execute_sweep(tasks, out, args)
    if ex is None:
        return 1
    settings, rows = settings_of(tasks, journal.load(), sweep)
    grid = omap.build_grid(settings, hs, tp, args.metric, args.limit)
    written = write_table(rows, out) if rows else []
    omap.write_table(grid, out / "operability.csv")
    omap.plot(grid, f"{law} on {load_rig(rig_path).name}, {args.scenario}", out / "operability.png")
    print(omap.format_table(grid))
    for path in [*written, out / "operability.csv", out / "operability.png"]:
        print(f"wrote {path}")
    if ex.ran:
        print(
            f"throughput: {ex.ran} runs in {ex.elapsed_s:.1f} s = {ex.runs_per_minute:.1f} runs/min"
        )
    missing = len(tasks) - len(rows)
    if missing:
        print(f"{missing} of {len(tasks)} runs missing: run the same command again to finish")
    for line in ex.lost:
        print(f"lost: {line}", file=sys.stderr)
    if ex.interrupted:
        return 130
    return 1 if ex.lost else 0
