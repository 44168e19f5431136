"""``ppcdm replay RECORDING...``: run the controller over a recording's sensor stream with the
recorded config and compare its commands with the recorded ones, tick by tick.

Exit 0: identical (exactly equal, or within ``--tolerance``), one summary line. Exit 1: a diff (how
many ticks differ, the first differing tick column by column, the largest difference per
column, and whether the recording was made by a different controller version). Exit 2: a
recording that cannot be replayed, or a bad ``--set``. The engine is ``ppcdm_ctrl.tools.replay``,
imported by :func:`run` only.
"""

from __future__ import annotations

import argparse
import math
import sys


def _tolerance(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return value


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add this subcommand's arguments; the handler is :func:`run`."""
    p.add_argument(
        "recordings",
        nargs="+",
        metavar="RECORDING",
        help="recording file(s) of one run (ticks-*.arrows), or a directory holding them",
    )
    p.add_argument(
        "--tolerance",
        type=_tolerance,
        default=0.0,
        metavar="X",
        help="absolute tolerance of the comparison (default 0: exactly equal; NaN equals NaN, "
        "and 0.0 equals -0.0)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        dest="overrides",
        metavar="KEY=VALUE",
        help="change a config key before the replay (dotted path, value as YAML), e.g. "
        "controller.hold.stiffness_n_m=700; applies to every config of the run; repeatable",
    )
    p.add_argument(
        "--run",
        metavar="ID",
        help="the run to replay when the files hold several: its id (or a prefix) or 'latest'",
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status (0 identical, 1 different, 2 bad input)."""
    import json

    from ppcdm_ctrl.tools.replay import RecordingError, load_run, parse_overrides, replay
    from ppcdm_ctrl.tools.replay_output import format_result, result_json

    overrides = parse_overrides(args.overrides)  # ConfigError: exit 2 from the CLI
    try:
        recorded = load_run(args.recordings, run=args.run)
        for note in recorded.skipped:
            print(f"ppcdm replay: {note}", file=sys.stderr)
        result = replay(recorded, overrides, tolerance=args.tolerance)
    except RecordingError as exc:
        print(f"ppcdm replay: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result_json(result), indent=2))
    else:
        print(format_result(result))
    return 0 if result.identical else 1
