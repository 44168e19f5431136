"""``ppcdm plant``: the software rig as CANopen devices on a bus, in real time.

    ppcdm plant --config config/rig.yaml --scenario table4-5deg --bus socketcan:vcan0 [--rate HZ]

The devices are those of the rig file's bus file (``hal.bus_file``, relative to the rig file;
without it the shipped scale rig's), with their node ids, EDS, PDOs and scaling. Runs
:class:`~sim_plant.devices.emulated_rig.EmulatedRig` with ``clocking="realtime"`` until
SIGINT / SIGTERM or the scenario's end (or, with ``--until-stdin-closes``, the end of standard
input: the parent that started it has closed the pipe or died), with a one-line status on
stderr every few seconds and a line for every change of a drive's CiA 402 state (with its
monotonic wall time, comparable between processes on one host, and the plant time).
``--bus virtual[:CHANNEL]`` (python-can's in-process bus: useful only
when the controller runs in the same process), ``socketcan:IFACE``, or
``udp_multicast:GROUP`` / ``udp_multicast:[GROUP]:PORT`` (python-can's CAN-over-UDP between
processes on this host without kernel CAN; GROUP an interface-local IPv6 group such as
``ff11::7070:6364``, PORT 1-65535, default 43113). ``--realtime-priority N``: once the nodes
are up, every thread at SCHED_FIFO N (the start-up stays at the normal policy). ``--rate`` is
the controller's SYNC rate (default: the rig file's ``controller.rate_hz``), for the status
line. Exit 0; bad input: message, 2; the bus cannot be opened: message, 1.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import NotRequired, TypedDict

from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import UDP_MULTICAST_PORT, host_local_group
from ppcdm_ctrl.model.shipped import default_rig_file

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
DEFAULT_RIG = default_rig_file()
DEFAULT_VIRTUAL_CHANNEL = "ppcdm"
STATUS_PERIOD_S = 5.0


def configure_parser(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``ppcdm plant``'s options to *p* (for a subparser of the main CLI)."""
    p.add_argument("--config", default=str(DEFAULT_RIG), metavar="FILE", help="rig file")
    p.add_argument("--scenario", required=True, metavar="NAME", help="scenario name or YAML")
    p.add_argument(
        "--bus",
        default="socketcan:vcan0",
        metavar="BUS",
        help="virtual[:CHANNEL], socketcan:IFACE, udp_multicast:GROUP or "
        "udp_multicast:[GROUP]:PORT (default: %(default)s)",
    )
    p.add_argument("--rate", type=_rate, metavar="HZ", help="SYNC rate (default: the rig's)")
    p.add_argument(
        "--clocking",
        choices=("realtime", "sync", "sync-wall"),
        default="realtime",
        help="physics paced by the wall clock; advanced one control period per SYNC; or "
        "advanced by the wall time between SYNCs",
    )
    p.add_argument("--record", metavar="FILE.npy", help="save the plant's truth at the end")
    p.add_argument(
        "--status-period",
        type=_rate,
        default=STATUS_PERIOD_S,
        metavar="S",
        help="seconds between status lines (default: %(default)s)",
    )
    p.add_argument(
        "--realtime-priority",
        type=_priority,
        metavar="N",
        help="once the nodes are up, run every thread at SCHED_FIFO priority N (1-99)",
    )
    p.add_argument(
        "--until-stdin-closes",
        action="store_true",
        help="also stop when standard input ends (a parent holding the pipe closed it or died)",
    )
    return p


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _priority(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 99:
        raise argparse.ArgumentTypeError(f"{text!r} is not a SCHED_FIFO priority 1-99")
    return int(text)


def go_realtime(priority: int) -> str:
    """Every thread of this process (and so those it starts) at SCHED_FIFO *priority*; '' when
    done, else why not (the plant then runs at the normal policy)."""
    try:
        for tid in os.listdir("/proc/self/task"):
            with contextlib.suppress(ProcessLookupError):  # a thread that has just ended
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return f"--realtime-priority {priority}: {exc.strerror or exc}; at the normal policy"
    return ""


class BusArgs(TypedDict):
    """python-can ``Bus`` keyword arguments for the plant's bus."""

    interface: str
    channel: str
    port: NotRequired[int]  # udp_multicast only


def parse_bus(spec: str) -> BusArgs:
    """``virtual[:CHANNEL]``, ``socketcan:IFACE``, ``udp_multicast:GROUP`` or
    ``udp_multicast:[GROUP]:PORT`` -> python-can ``Bus`` arguments.

    :raises ValueError: any other form, a group that is not interface-local, a bad port.
    """
    kind, _, channel = spec.partition(":")
    if kind == "virtual":
        return {"interface": "virtual", "channel": channel or DEFAULT_VIRTUAL_CHANNEL}
    if kind == "socketcan" and channel:
        return {"interface": "socketcan", "channel": channel}
    if kind == "udp_multicast" and channel:
        group, port = channel, UDP_MULTICAST_PORT
        if channel.startswith("["):
            group, sep, rest = channel[1:].partition("]:")
            if not sep or not rest.isdigit() or not 1 <= int(rest) <= 65535:
                raise ValueError(f"--bus: {spec!r}: write udp_multicast:[GROUP]:PORT, PORT 1-65535")
            port = int(rest)
        try:
            host_local_group(group)
        except ValueError as exc:
            raise ValueError(f"--bus: {spec!r}: {exc}") from None
        return {"interface": "udp_multicast", "channel": group, "port": port}
    raise ValueError(
        f"--bus: {spec!r} is not virtual[:CHANNEL], socketcan:IFACE, udp_multicast:GROUP or "
        "udp_multicast:[GROUP]:PORT"
    )


def _stop_at_stdin_end(stop: threading.Event) -> None:
    """Set *stop* once standard input has ended (read in a daemon thread)."""

    def wait() -> None:
        with contextlib.suppress(OSError, ValueError):
            while sys.stdin.buffer.read(4096):
                pass
        stop.set()

    threading.Thread(target=wait, name="plant-stdin", daemon=True).start()


def _drive_transitions(rig, printed: dict[int, int]) -> list[str]:
    """Lines for the drives' state changes and the supervision's stall restarts not printed yet
    (*printed*: node -> count, 0 for the restarts)."""
    lines = []
    with rig.lock:
        new = rig.stall_restarts[printed.get(0, 0) :]
        printed[0] = printed.get(0, 0) + len(new)
        for wall, gap in new:
            lines.append(
                f"ppcdm plant: supervision restarted at monotonic {wall:.6f} s (the process "
                f"stalled {1000 * gap:.0f} ms)"
            )
        for d in rig.drives:
            new = d.transitions[printed.get(d.id, 0) :]
            printed[d.id] = printed.get(d.id, 0) + len(new)
            for wall, t, state, why in new:
                lines.append(
                    f"ppcdm plant: drive {d.id} -> {state} at monotonic {wall:.6f} s, "
                    f"plant t={t:.4f} s ({why})"
                )
    return lines


def _status(rig, expected_hz: float, last: dict, now: float) -> str:
    s = rig.stats()
    dt = now - last.get("wall", now)
    rate = (s["syncs"] - last.get("syncs", 0)) / dt if dt > 0 else 0.0
    last.update(wall=now, syncs=s["syncs"])
    nmt = " ".join(f"{nid}:{node.nmt.state[:4]}" for nid, node in rig.nodes.items())
    drives = " ".join(f"{d.id}:{d.state}" for d in rig.drives)
    return (
        f"plant t={s['t_s']:.1f}s sync={s['syncs']} ({rate:.0f}/s of {expected_hz:g}) "
        f"tpdo={s['tpdos_sent']} skipped={s['tpdos_skipped']} rpdo={s['rpdos_received']} "
        f"bad={s['rpdos_bad']} dropped={s['frames_dropped']} late={s['late_episodes']} "
        f"(max {1000 * s['max_lag_s']:.1f} ms) nmt[{nmt}] drives[{drives}]"
    )


def run(args: argparse.Namespace) -> int:
    """Run ``ppcdm plant`` with parsed arguments."""
    import can
    import canopen

    from hal.canopen.bus_layout import load_bus_layout
    from hal.canopen.udp_bus import open_udp_multicast
    from ppcdm_ctrl.model.bus_schema import bus_file_of
    from ppcdm_ctrl.model.params import load_rig
    from sim_plant.devices.emulated_rig import NOTIFIER_CYCLE_S, EmulatedRig
    from sim_plant.plant import PlantError
    from sim_plant.scenario import load_scenario

    try:
        rig = load_rig(args.config)
        # the rig file's bus file (hal.bus_file, relative to the rig file), compiled with its EDS
        layout = load_bus_layout(bus_file_of(args.config, rig.hal.bus_file))
        scenario = load_scenario(args.scenario)
        bus_args = parse_bus(args.bus)
    except (ConfigError, ValueError) as exc:
        print(f"ppcdm plant: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    rate = args.rate or rig.controller.rate_hz
    bus: can.BusABC
    try:
        if bus_args["interface"] == "udp_multicast":
            bus = open_udp_multicast(bus_args["channel"], bus_args["port"])
        else:
            bus = can.Bus(receive_own_messages=False, **bus_args)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        where = f"{bus_args['interface']}:{bus_args['channel']}"
        print(f"ppcdm plant: cannot open CAN bus {where}: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    network = canopen.Network(bus)
    network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
    stop = threading.Event()
    previous = {}
    try:
        network.connect()
        try:
            emulated = EmulatedRig(
                network, rig, scenario, 1.0 / rate, clocking=args.clocking, layout=layout
            )
        except (PlantError, ValueError) as exc:
            print(f"ppcdm plant: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        # With --until-stdin-closes the parent (the demo daemon) owns our life: its pipe closing
        # ends us. A Ctrl-C in its terminal or systemd's stop signals the whole process group /
        # cgroup, and the rig must keep running through the daemon's safe stop (measured under
        # systemd: the plant stopped on the SIGTERM, the load cells went stale mid-ramp, SAFE).
        on_signal = signal.SIG_IGN if args.until_stdin_closes else (lambda *_: stop.set())
        for sig in (signal.SIGINT, signal.SIGTERM):
            # not in the main thread, signal() refuses: then only the scenario's end stops us
            with contextlib.suppress(ValueError):
                previous[sig] = signal.signal(sig, on_signal)
        if args.until_stdin_closes:
            _stop_at_stdin_end(stop)
        if args.realtime_priority is not None:
            why_not = go_realtime(args.realtime_priority)
            if why_not:
                print(f"ppcdm plant: {why_not}", file=sys.stderr)
        print(
            f"ppcdm plant: {scenario.name} ({scenario.duration_s:g} s) on {args.bus}, "
            f"nodes {sorted(emulated.nodes)}",
            file=sys.stderr,
        )
        last: dict = {}
        _status(emulated, rate, last, time.monotonic())
        if args.clocking == "realtime":
            emulated.start()
        next_status = time.monotonic() + args.status_period
        printed: dict[int, int] = {}
        while not stop.is_set() and not emulated.finished.is_set():
            stop.wait(0.05)
            for line in _drive_transitions(emulated, printed):
                print(line, file=sys.stderr, flush=True)
            now = time.monotonic()
            if now >= next_status:
                print(_status(emulated, rate, last, now), file=sys.stderr, flush=True)
                next_status = now + args.status_period
        for line in _drive_transitions(emulated, printed):
            print(line, file=sys.stderr, flush=True)
        why = "scenario ended" if emulated.finished.is_set() else "stopped"
        print(f"{_status(emulated, rate, last, time.monotonic())} ({why})", file=sys.stderr)
        emulated.close()
        if args.record:
            import numpy as np

            np.save(args.record, emulated.record())
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if network.notifier is not None:
            network.notifier.stop(1.0)
        bus.shutdown()
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """``ppcdm plant [options]``; *argv* without the program and subcommand names."""
    parser = configure_parser(
        argparse.ArgumentParser(
            prog="ppcdm plant", description="The software rig as CANopen devices, in real time."
        )
    )
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return run(args)


if __name__ == "__main__":
    raise SystemExit(main())
