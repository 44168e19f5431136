"""The ``ppcdm`` command line: one program, one subcommand per job.

Bad input ends with a clear message on stderr and exit status 2, never a traceback. The
simulator is imported only by the subcommands that need it, so the rig daemon never loads it; a
subcommand that needs an extra this install lacks says which in one line, exit 1
(:mod:`ppcdm_ctrl.cli.extras`).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import sys
from collections.abc import Sequence

from ppcdm_ctrl.cli.extras import missing_extra_line
from ppcdm_ctrl.model.config_loader import ConfigError, read_yaml
from ppcdm_ctrl.model.shipped import default_rig_file

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
DEFAULT_RIG = default_rig_file()

# Tuning and analysis subcommands: (name, module, help). Each module offers
# ``configure_parser(parser)`` and ``run(args) -> int`` and imports its heavy libraries
# (Dask, matplotlib, the simulator) inside ``run`` only, so ``ppcdm run`` stays lean.
ANALYSIS_COMMANDS = (
    ("tune", "ppcdm_ctrl.cli.tune_command", "sweep controller settings over scenarios and seeds"),
    ("report", "ppcdm_ctrl.cli.report_command", "figures and an HTML page of recorded or sim runs"),
    (
        "operability",
        "ppcdm_ctrl.cli.operability_command",
        "residual swing over a grid of wave height and period",
    ),
    ("replay", "ppcdm_ctrl.cli.replay_command", "rerun the controller over a recording and diff"),
    ("view", "ppcdm_ctrl.cli.view_command", "the live operator page (local web server)"),
    ("export", "ppcdm_ctrl.cli.export_command", "a recording as MCAP (Foxglove, PlotJuggler)"),
)


# Operator commands to the running daemon (its control socket): (name, help).
OPERATOR_COMMANDS = (
    ("arm", "arm the rig: drives enabled, PRETENSION -> ACTIVE (refused while latched)"),
    ("stop", "safe stop: tensions ramp to the pretension, drives disabled; the daemon stays up"),
    ("reset", "clear a latched fault (refused while its cause persists); then `ppcdm arm`"),
    ("reload", "reload the tuning from the config file; exit 1 if the daemon refuses it"),
)


def package_version() -> str:
    """The installed distribution's version (``pyproject.toml`` ``[project] version``)."""
    try:
        return importlib.metadata.version("ppcdm")
    except importlib.metadata.PackageNotFoundError:  # sources on sys.path, never installed
        return "(not installed: no package metadata)"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ppcdm", description="PP-PCDM offshore-crane payload positioning: control and rig."
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    chk = sub.add_parser("check-config", help="validate config files without running")
    chk.add_argument(
        "files",
        nargs="*",
        metavar="FILE",
        help=f"rig, bus or scenario YAML files (none: the shipped default rig, {DEFAULT_RIG})",
    )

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
    run = sub.add_parser("run", help="the rig daemon: the control loop in real time")
    run.add_argument("--config", required=True, metavar="FILE", help="rig file (e.g. demo.yaml)")

    st = sub.add_parser("status", help="the running daemon's state (local unix socket)")
    st.add_argument("--socket", metavar="PATH", help="status socket (default: from --config)")
    st.add_argument("--config", default=str(DEFAULT_RIG), metavar="FILE", help="rig file")
    st.add_argument("--json", action="store_true", help="print the raw status document")

    for name, text in OPERATOR_COMMANDS:
        op = sub.add_parser(name, help=text, description=text)
        op.add_argument("--socket", metavar="PATH", help="control socket (default: from --config)")
        op.add_argument("--config", default=str(DEFAULT_RIG), metavar="FILE", help="rig file")

    for name, module, text in ANALYSIS_COMMANDS:
        mod = importlib.import_module(module)
        mod.configure_parser(sub.add_parser(name, help=text, description=text))

    from ppcdm_ctrl.cli import bus_command

    bus_command.configure_parser(
        sub.add_parser("bus", help="commissioning: scan, check and monitor the rig's CAN bus")
    )

    # its parser needs only the core; running it needs the simulator (the 'sim' extra)
    from sim_plant.devices.cli import configure_parser

    configure_parser(sub.add_parser("plant", help="the software rig as CANopen devices on a bus"))
    return p


def _controllers() -> list[str]:
    from ppcdm_ctrl.model.params import LAW_NAMES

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
    """Validate each file by its ``kind`` as ``ppcdm run`` / ``ppcdm sim`` would read it (a rig
    file also for what the daemon needs, and the scenario its ``plant`` names); report every
    problem, exit 2 if any."""
    from ppcdm_ctrl.model.params import load_rig
    from ppcdm_ctrl.model.safe_yaml import short

    bad = 0
    for name in files:
        try:
            data = read_yaml(name)
            if "kind" not in data:
                raise ConfigError(
                    name,
                    ["kind: required key is missing: use 'rig', 'overlay', 'bus' or 'scenario'"],
                )
            kind = data["kind"]
            if kind in ("rig", "overlay"):
                rig = load_rig(name)
                _check_plant_scenario(name, rig)
                _check_bus(name, rig)
            elif kind == "bus":
                from hal.canopen.bus_layout import load_bus_layout

                load_bus_layout(name)
            elif kind == "scenario":
                from sim_plant.scenario import load_scenario

                load_scenario(name)
            else:
                raise ConfigError(
                    name,
                    [
                        f"kind: value {short(kind)} is not allowed: "
                        "use 'rig', 'overlay', 'bus' or 'scenario'"
                    ],
                )
            print(f"{name}: ok ({kind})")
        except ConfigError as exc:
            bad += 1
            print(str(exc), file=sys.stderr)
    return EXIT_BAD_INPUT if bad else EXIT_OK


def _check_plant_scenario(name: str, rig) -> None:
    """The scenario a rig's ``plant`` names must load, as ``ppcdm run`` loads it at start.

    :raises ConfigError: naming the rig file, ``plant.scenario`` and the scenario's problem.
    """
    if rig.plant is None:
        return
    try:
        from sim_plant.scenario import load_scenario
    except ImportError:  # pragma: no cover - a rig computer without the simulator
        raise ConfigError(name, ["plant: needs the simulator (sim_plant), not installed"]) from None
    try:
        load_scenario(rig.plant.scenario)
    except ConfigError as exc:
        raise ConfigError(
            name, [f"plant.scenario: {line}" for line in str(exc).splitlines()]
        ) from None


def _check_bus(name: str, rig) -> None:
    """The rig's bus file (``hal.bus_file``, or the shipped scale rig's) must load and compile
    against its EDS files, and give what the rig file asks of it; nothing is sent on a bus.

    :raises ConfigError: naming the bus file and key (its own problems) or the rig file.
    """
    from hal.canopen.bus_layout import rig_bus_layout

    rig_bus_layout(rig, name)


def _compose_plant(rig):
    """The demo's emulated rig beside the daemon when the config has a ``plant``; the simulator
    is imported only then, so the rig daemon never loads it."""
    if rig.plant is None:
        return None
    from ppcdm_ctrl.tools.demo_plant import DemoPlant

    return DemoPlant(rig)


def cmd_status(args: argparse.Namespace) -> int:
    """Print the running daemon's status; exit 1 when no daemon answers."""
    import json

    from ppcdm_ctrl.model.params import load_rig
    from ppcdm_ctrl.runtime.status import format_status, query

    path = args.socket or load_rig(args.config).daemon.status_socket
    try:
        doc = query(path)
    except OSError as exc:
        print(f"no ppcdm daemon answers on {path}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILURE
    print(json.dumps(doc, indent=2) if args.json else format_status(doc))
    return EXIT_OK


def cmd_operator(args: argparse.Namespace) -> int:
    """Send an operator command to the daemon; exit 0 done, 1 refused or no daemon."""
    from ppcdm_ctrl.model.params import load_rig
    from ppcdm_ctrl.runtime.control_socket import request

    rig = None if args.socket else load_rig(args.config)
    path = args.socket if rig is None else rig.daemon.status_socket
    try:
        answer = request(path, args.command)
    except OSError as exc:
        if args.command == "reset" and rig is not None:
            return _reset_offline(rig, path, exc)
        print(f"no ppcdm daemon answers on {path}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILURE
    ok = bool(answer.get("ok"))
    print(f"ppcdm {args.command}: {answer.get('message')}", file=sys.stdout if ok else sys.stderr)
    return EXIT_OK if ok else EXIT_FAILURE


def _reset_offline(rig, path, exc: OSError) -> int:
    """``ppcdm reset`` with no daemon running: clear the latch file directly (a person's act,
    as the online reset; the next start then comes up disarmed without a latch)."""
    import getpass

    from ppcdm_ctrl.runtime.latch import StateDir

    d = rig.daemon
    state = StateDir(d.state_dir if d.state_dir is not None else d.record_dir)
    holder = StateDir.holder_pid(state.path)
    if holder is not None:
        print(
            f"no answer on {path} ({exc.strerror or exc}), but a daemon (pid {holder}) holds "
            f"{state.path}: not touching its latch",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    latch = state.latch()
    if latch is None and state.previous_unclean_exit() is None:
        print(f"ppcdm reset: nothing to reset: no fault latched in {state.path}", file=sys.stderr)
        return EXIT_FAILURE
    state.clear_latch()
    state.mark_clean_exit()
    was = latch.cause if latch is not None else "unclean exit of the previous daemon"
    print(
        f"ppcdm reset: no daemon running; latch in {state.path} cleared by {getpass.getuser()} "
        f"(was: {was})"
    )
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ppcdm`` program."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "check-config":
            return cmd_check_config(args.files or [str(DEFAULT_RIG)])
        if args.command == "sim":
            from ppcdm_ctrl.cli.sim_command import cmd_sim

            return cmd_sim(args)
        if args.command == "run":
            from ppcdm_ctrl.runtime.daemon import main as run_daemon

            return run_daemon(args.config, compose=_compose_plant)
        if args.command == "status":
            return cmd_status(args)
        if args.command in {name for name, _ in OPERATOR_COMMANDS}:
            return cmd_operator(args)
        if hasattr(args, "handler"):
            return args.handler(args)
        if args.command == "plant":
            from sim_plant.devices.cli import run as run_plant

            return run_plant(args)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except ModuleNotFoundError as exc:  # an extra that this install lacks: say which
        line = missing_extra_line(args.command, exc)
        if line is None:
            raise
        print(line, file=sys.stderr)
        return EXIT_FAILURE
    except BrokenPipeError:  # pragma: no cover - e.g. piped into head
        return EXIT_OK
    return EXIT_FAILURE  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
