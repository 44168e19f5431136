"""``ppcdm report RUN... --out DIR``: paper-style figures and one HTML page of recorded or sim runs.

A RUN is a CSV written by ``ppcdm sim --out`` (its ``.meta.json`` sidecar gives the controller,
weight and metrics, and names the baseline run without PP-PCDM, which is then added), a daemon
recording (``ticks-*.arrows``) or a directory of recordings (read in name order, concatenated).
Writes DIR/*.png and DIR/index.html and prints the paths written. Works headless.

Only argparse at import time: the CLI imports this module to build its parser; matplotlib,
pyarrow and Jinja2 are imported by :func:`run`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add this subcommand's arguments; the handler is :func:`run`."""
    p.add_argument(
        "runs",
        nargs="+",
        metavar="RUN",
        help="a 'ppcdm sim --out' CSV, a .arrows recording, or a directory of recordings",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="where index.html and PNGs go")
    p.add_argument(
        "--rig",
        metavar="FILE",
        help="rig file for recordings without their config (default: config/rig.yaml)",
    )
    p.add_argument("--title", metavar="TEXT", help="the page's title")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status.

    :raises ConfigError: (exit 2 via the CLI) for a missing, unreadable, empty or unknown run.
    """
    from ppcdm_ctrl.cli.main import DEFAULT_RIG
    from ppcdm_ctrl.tools.analysis.figures import draw_figures
    from ppcdm_ctrl.tools.analysis.html_page import write_page
    from ppcdm_ctrl.tools.analysis.run_data import RigSource, load_runs

    out = Path(args.out)
    runs = load_runs(args.runs, RigSource(args.rig or DEFAULT_RIG))
    for r in runs:
        print(
            f"read {r.path}: {r.label}, {len(r.t_s)} samples, {r.t_s[-1]:.3f} s",
            file=sys.stderr,
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"--out {out}: cannot create the directory: {exc.strerror}", file=sys.stderr)
        return 2
    title = args.title or "ppcdm report: " + ", ".join(r.label for r in runs)
    try:
        figures = draw_figures(runs, out)
        page = write_page(out, title, runs, figures)
    except OSError as exc:
        print(f"--out {out}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for f in figures:
        if f.file:
            print(out / f.file)
        else:
            print(f"not drawn: {f.name}: {f.omitted}", file=sys.stderr)
    print(page)
    return 0
