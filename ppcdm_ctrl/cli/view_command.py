"""``ppcdm view``: the live operator page on a local web server (the ``view`` extra).

Its parser needs only the core; ``run`` imports the web server (aiohttp), so a core install
says which extra it lacks in one line."""

from __future__ import annotations

import argparse
import ipaddress

DEFAULT_LISTEN = "127.0.0.1:8050"
DEFAULT_FOXGLOVE = "127.0.0.1:8765"


def listen_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` for IPv6) as (host, port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"{text!r}: give HOST:PORT, e.g. {DEFAULT_LISTEN}")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        number = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: port {port!r} is not a number") from None
    if not 1 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: port {number} is not in 1..65535")
    if host != "localhost":
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r}: host {host!r} is not an IP address (or localhost)"
            ) from None
    return host, number


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "recordings",
        nargs="*",
        metavar="RECORDING",
        help="play a recording instead of following the daemon: file(s) of one run "
        "(ticks-*.arrows) or a directory holding them, read as `ppcdm replay` reads them",
    )
    p.add_argument(
        "--run", metavar="ID", help="with RECORDING: the run to play (an id, a prefix, 'latest')"
    )
    p.add_argument("--socket", metavar="PATH", help="the daemon's socket (default: from --config)")
    from ppcdm_ctrl.model.shipped import default_rig_file

    p.add_argument("--config", default=str(default_rig_file()), metavar="FILE", help="rig file")
    p.add_argument(
        "--listen",
        type=listen_address,
        default=listen_address(DEFAULT_LISTEN),
        metavar="HOST:PORT",
        help=f"where the page is served (default: {DEFAULT_LISTEN}, loopback only)",
    )
    p.add_argument(
        "--read-only", action="store_true", help="no operator commands (a control-room screen)"
    )
    p.add_argument(
        "--foxglove",
        action="store_true",
        help="also publish the stream through foxglove-sdk's WebSocket server (the 'foxglove' "
        "extra), for Foxglove and PlotJuggler",
    )
    p.add_argument(
        "--foxglove-listen",
        type=listen_address,
        default=listen_address(DEFAULT_FOXGLOVE),
        metavar="HOST:PORT",
        help=f"where the Foxglove server listens (default: {DEFAULT_FOXGLOVE})",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Exit 0 when stopped, 1 when it cannot serve, 2 for a recording ``ppcdm replay`` would
    refuse too."""
    import sys

    from ppcdm_ctrl.tools.view.app import run_view

    host, port = args.listen
    if args.recordings:
        from ppcdm_ctrl.tools.replay import RecordingError
        from ppcdm_ctrl.tools.view.playback import load_recording

        if args.socket:
            print("ppcdm view: give RECORDING or --socket, not both", file=sys.stderr)
            return 2
        if args.foxglove:
            print(
                "ppcdm view: --foxglove follows the daemon; for a recording: "
                "ppcdm export --mcap OUT RECORDING",
                file=sys.stderr,
            )
            return 2
        try:
            recording = load_recording(args.recordings, run=args.run)
        except RecordingError as exc:
            print(f"ppcdm view: {exc}", file=sys.stderr)
            return 2
        return run_view("", host, port, True, recording)
    if args.run:
        print("ppcdm view: --run is for a RECORDING", file=sys.stderr)
        return 2
    if args.socket:
        path = args.socket
    else:
        from ppcdm_ctrl.model.params import load_rig

        path = load_rig(args.config).daemon.status_socket
    fox = args.foxglove_listen if args.foxglove else None
    return run_view(str(path), host, port, args.read_only, foxglove=fox)
