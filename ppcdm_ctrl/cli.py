"""The ``ppcdm`` command line: one program, one subcommand per job.

Bad input ends with a clear message on stderr and exit status 2, never a traceback. The
simulator is imported only by the subcommands that need it, so the rig daemon never loads it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ppcdm_ctrl.config_loader import ConfigError, read_yaml

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
DEFAULT_RIG = Path(__file__).resolve().parent.parent / "config" / "rig.yaml"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ppcdm", description="PP-PCDM offshore-crane payload positioning: control and rig."
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    chk = sub.add_parser("check-config", help="validate config files without running")
    chk.add_argument("files", nargs="+", metavar="FILE", help="rig or scenario YAML files")

    sim = sub.add_parser("sim", help="run a scenario offline on the software rig")
    sim.add_argument("scenario", help="standard scenario name (e.g. table4-5deg) or YAML path")
    sim.add_argument("--rig", default=str(DEFAULT_RIG), help="rig file (default: %(default)s)")
    sim.add_argument(
        "--controller",
        default="none",
        choices=_controllers(),
        help="'none' = anti-swing cables detached (the crane without PP-PCDM)",
    )
    sim.add_argument("--duration", type=_positive_float, metavar="S", help="override duration")
    sim.add_argument("--seed", type=_non_negative_int, metavar="N", help="override the seed")
    sim.add_argument("--out", metavar="FILE.csv", help="write one row per physics step")
    sim.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    sim.add_argument("--compare", action="store_true", help="run without and with the controller")
    return p


def _controllers() -> list[str]:
    from ppcdm_ctrl.law_names import LAW_NAMES

    return ["none", *LAW_NAMES]


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def cmd_check_config(files: Sequence[str]) -> int:
    """Validate each file by its ``kind``; report every problem, exit 2 if any."""
    from ppcdm_ctrl.params import load_rig

    bad = 0
    for name in files:
        try:
            data = read_yaml(name)
            if "kind" not in data:
                raise ConfigError(name, ["kind: required key is missing: use 'rig' or 'scenario'"])
            kind = data["kind"]
            if kind == "rig":
                load_rig(name)
            elif kind == "scenario":
                from sim_plant.scenario import load_scenario

                load_scenario(name)
            else:
                raise ConfigError(
                    name, [f"kind: value {kind!r} is not allowed: use 'rig' or 'scenario'"]
                )
            print(f"{name}: ok ({kind})")
        except ConfigError as exc:
            bad += 1
            print(str(exc), file=sys.stderr)
    return EXIT_BAD_INPUT if bad else EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ppcdm`` program."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "check-config":
            return cmd_check_config(args.files)
        if args.command == "sim":
            from ppcdm_ctrl.sim_command import cmd_sim

            return cmd_sim(args)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # pragma: no cover - e.g. piped into head
        return EXIT_OK
    return EXIT_FAILURE  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
