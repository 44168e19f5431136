"""``ppcdm bus scan | check | monitor``: commissioning the rig's CAN bus.

Read-only on the bus (SDO reads only; no NMT command, no SDO write; SYNC only with
``monitor --sync``), refused while a daemon holds the rig's state directory, and a clear
message with exit 1 on a silent bus. Exit 0 done / passed; 1 a failure (nothing answers, a
MISMATCH or ABSENT in ``check``, the bus cannot be opened, a daemon owns it); 2 bad input. The
work is in :mod:`ppcdm_ctrl.tools.commissioning`, imported by the handlers only.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from ppcdm_ctrl.model.shipped import default_rig_file

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
DEFAULT_RIG = default_rig_file()


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < 1e6:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0 (and < 1e6)")
    return value


def _count(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer >= 1")
    return int(text)


def _bitrate(text: str) -> int:
    if not text.isdigit() or not 10_000 <= int(text) <= 1_000_000:
        raise argparse.ArgumentTypeError(f"{text!r} is not a bitrate 10000..1000000 bit/s")
    return int(text)


def _bus_options(p: argparse.ArgumentParser, config_required: bool) -> None:
    if config_required:
        p.add_argument("--config", required=True, metavar="FILE", help="the rig file")
    else:
        p.add_argument(
            "--config",
            default=str(DEFAULT_RIG),
            metavar="FILE",
            help="rig file: its daemon's lock, and its hal.bus without --bus (default: "
            "%(default)s)",
        )
    p.add_argument(
        "--bus",
        metavar="SPEC",
        help="virtual[:CHANNEL], socketcan:IFACE, udp_multicast:[GROUP]:PORT, or any python-can "
        "INTERFACE:CHANNEL (e.g. pcan:PCAN_USBBUS1); default: the rig file's hal.bus",
    )
    p.add_argument(
        "--bitrate",
        type=_bitrate,
        metavar="BIT_S",
        help="with --bus: the adapter's bitrate (default: the rig file's; SocketCAN: set by "
        "the OS, ignored)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON document (per line)")


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add ``ppcdm bus``'s subcommands; the handler is :func:`run`."""
    sub = p.add_subparsers(dest="bus_command", required=True, metavar="SUBCOMMAND")
    text = "every node on the bus: NMT state, device type and profile, identity, heartbeat"
    scan = sub.add_parser("scan", help=text, description=text)
    _bus_options(scan, config_required=False)
    scan.add_argument(
        "--sdo",
        action="store_true",
        help="also ask node ids 1-127 over SDO (finds nodes whose heartbeat is off)",
    )
    scan.add_argument(
        "--timeout",
        type=_positive,
        default=1.5,
        metavar="S",
        help="listen this long for heartbeats and boot-ups (default: %(default)s)",
    )
    text = "compare the configured rig with what answers: OK / MISMATCH / ABSENT, exit 1 if any"
    chk = sub.add_parser("check", help=text, description=text)
    _bus_options(chk, config_required=True)
    chk.add_argument(
        "--timeout",
        type=_positive,
        default=0.5,
        metavar="S",
        help="listen this long for heartbeats before the reads (default: %(default)s)",
    )
    text = "the rig's PDOs decoded in SI units, one line per SYNC cycle"
    mon = sub.add_parser("monitor", help=text, description=text)
    _bus_options(mon, config_required=True)
    mon.add_argument(
        "--duration", type=_positive, metavar="S", help="stop after S s (default: Ctrl-C)"
    )
    mon.add_argument(
        "--sync",
        type=_positive,
        metavar="HZ",
        help="produce SYNC at HZ: only when no master runs (refused if another node sends "
        "SYNC); the nodes must be OPERATIONAL, and SYNC alone moves no drive",
    )
    mon.add_argument(
        "--timeout",
        type=_positive,
        default=2.0,
        metavar="S",
        help="give up when no SYNC is seen this long (default: %(default)s)",
    )
    mon.add_argument("--every", type=_count, default=1, metavar="N", help="print every N-th cycle")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run ``ppcdm bus SUBCOMMAND``; the exit status."""
    import logging

    import can

    from ppcdm_ctrl.model.params import load_rig
    from ppcdm_ctrl.tools.commissioning import bus_access as ba

    # canopen logs an SDO timeout as an error; the tables say it, once, in their own words
    logging.getLogger("canopen").addHandler(logging.NullHandler())
    rig = load_rig(args.config)  # ConfigError: exit 2 (main), before the bus is opened
    expected = None
    if args.bus_command != "scan":
        from ppcdm_ctrl.tools.commissioning.expected import expected_rig

        expected = expected_rig(rig, args.config)  # the bus file compiled: ConfigError too
    what = f"ppcdm bus {args.bus_command}"
    try:
        if args.bus is None:
            target = ba.target_from_rig(rig)
        else:
            target = ba.parse_bus_spec(args.bus, args.bitrate or rig.hal.bus.bitrate)
    except ValueError as exc:
        print(f"{what}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        ba.refuse_if_daemon_owns(rig, what)
        bus = ba.open_target(target)
        try:
            return _HANDLERS[args.bus_command](args, bus, target.label, expected)
        finally:
            bus.shutdown()
    except ba.CommissioningError as exc:
        print(f"{what}: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except can.CanError as exc:  # the adapter failed while we sent (bus-off, unplugged)
        print(f"{what}: CAN error on {target.label}: {exc}", file=sys.stderr)
        return EXIT_FAILURE


def _scan(args: argparse.Namespace, bus, label: str, expected) -> int:
    import json

    from ppcdm_ctrl.tools.commissioning.scan import format_scan, scan, scan_json

    result = scan(bus, label, args.timeout, probe_all=args.sdo)
    if not result.nodes:
        how = "no SDO answer from ids 1-127" if args.sdo else "--sdo also asks ids 1-127"
        print(
            f"ppcdm bus scan: no CANopen node on {label}: no heartbeat or boot-up within "
            f"{args.timeout:g} s ({how}; {result.frames} frame(s) heard)",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    print(json.dumps(scan_json(result), indent=2) if args.json else format_scan(result))
    return EXIT_OK


def _check(args: argparse.Namespace, bus, label: str, expected) -> int:
    import json

    from ppcdm_ctrl.tools.commissioning.check import check_json, check_rig, format_check

    result = check_rig(bus, label, expected, args.timeout)
    print(json.dumps(check_json(result), indent=2) if args.json else format_check(result))
    return EXIT_OK if result.passed else EXIT_FAILURE


def _monitor(args: argparse.Namespace, bus, label: str, expected) -> int:
    import json

    from ppcdm_ctrl.tools.commissioning.monitor import CycleFormat, Monitor

    fmt: list[CycleFormat] = []

    def emit(cycle) -> None:
        if args.json:
            print(json.dumps(cycle.json()), flush=True)
            return
        if not fmt:
            fmt.append(CycleFormat(expected, monitor.decoders))
        print(fmt[0](cycle), flush=True)

    monitor = Monitor(bus, label, expected, emit, args.sync, args.timeout, args.every)
    with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C: the end of a monitor run
        monitor.run(args.duration)
    if monitor.dropped:
        print(
            f"ppcdm bus monitor: {monitor.dropped} frame(s) dropped (output too slow)",
            file=sys.stderr,
        )
    return EXIT_OK


_HANDLERS = {"scan": _scan, "check": _check, "monitor": _monitor}
