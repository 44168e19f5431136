"""``ppcdm export --mcap OUT RECORDING...``: a daemon recording as an MCAP file for Foxglove and
PlotJuggler (the 'foxglove' extra): every tick on ``/ppcdm/tick`` and every transition and
recorded operator event on ``/ppcdm/events``, JSON with a JSON schema
(:mod:`ppcdm_ctrl.tools.view.foxglove_out`). The recording is read as ``ppcdm replay`` reads
it, with the same refusals (exit 2)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add this subcommand's arguments; the handler is :func:`run`."""
    p.add_argument(
        "recordings",
        nargs="+",
        metavar="RECORDING",
        help="recording file(s) of one run (ticks-*.arrows), or a directory holding them",
    )
    p.add_argument("--mcap", required=True, metavar="OUT", help="the MCAP file to write")
    p.add_argument("--run", metavar="ID", help="the run, when the files hold several")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """0 written; 2 a recording that cannot be read, or an OUT that cannot be written."""
    from ppcdm_ctrl.tools.replay import RecordingError
    from ppcdm_ctrl.tools.view.foxglove_out import export_mcap
    from ppcdm_ctrl.tools.view.playback import load_recording

    out = Path(args.mcap)
    if not out.parent.is_dir():
        print(f"ppcdm export: --mcap {out}: no directory {out.parent}", file=sys.stderr)
        return 2
    try:
        recording = load_recording(args.recordings, run=args.run)
    except RecordingError as exc:
        print(f"ppcdm export: {exc}", file=sys.stderr)
        return 2
    for note in recording.notes:
        print(f"ppcdm export: {note}", file=sys.stderr)
    ticks = export_mcap(recording, out)
    print(
        f"ppcdm export: run {recording.run_id}: {ticks} ticks and {len(recording.events)} events "
        f"({recording.duration_s:.1f} s) written to {out}"
    )
    return 0
