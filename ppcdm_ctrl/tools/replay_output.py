"""What ``ppcdm replay`` prints of a :class:`~ppcdm_ctrl.tools.replay.ReplayResult`: the human
summary (one line when identical, a diff table otherwise) and the same as one JSON object.

Kept apart from :mod:`ppcdm_ctrl.tools.replay`, which loads a recording, replays it and compares;
this module only words what that found.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hal.types import DriveMode
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.recording.format import (
    META_SOURCE,
    META_VERSION,
    controller_source_hash,
    package_version,
)
from ppcdm_ctrl.tools.replay import ReplayResult, abs_diff


def _value(column: str, x: float) -> str:
    """A compared value as text; a state or drive mode code with its name."""
    names = {"state": State, "mode": DriveMode}.get(column)
    if names is not None and math.isfinite(x) and x == int(x):
        try:
            return f"{x:.0f} ({names(int(x)).name})"
        except ValueError:
            pass
    return repr(float(x))


def _short(h: str | None) -> str:
    return (h or "unknown")[:12]


def _comparison(r: ReplayResult) -> str:
    return "exact" if r.tolerance == 0.0 else f"|diff| <= {r.tolerance:g}"


def _version_line(r: ReplayResult) -> str:
    m = r.run.meta
    rec_v, rec_h = m.get(META_VERSION, "unknown"), m.get(META_SOURCE)
    if r.same_source:
        return (
            f"recorded with ppcdm {rec_v}, controller source {_short(rec_h)}: the same as this one"
        )
    return (
        f"recorded with ppcdm {rec_v}, controller source {_short(rec_h)}; this is ppcdm "
        f"{package_version()}, controller source {_short(controller_source_hash())}: a "
        "DIFFERENT controller version"
    )


def format_result(r: ReplayResult) -> str:
    """The human summary: one line when identical, a diff otherwise."""
    run = r.run
    files = f"{len(run.files)} file" + ("s" if len(run.files) != 1 else "")
    sets = "; " + ", ".join(f"--set {k}={v}" for k, v in r.overrides.items()) if r.overrides else ""
    tunings = f", {r.tunings_applied} tuning reload(s) applied" if r.tunings_applied else ""
    warnings = "".join(f"\nwarning: {w}" for w in r.torn)
    if r.identical:
        return (
            f"replay: identical: {r.n_ticks} ticks ({r.duration_s:.3f} s) of run {run.run_id} "
            f"({files}{tunings}), {len(r.columns)} columns {_comparison(r)}{sets}; "
            f"{_version_line(r)}{warnings}"
        )
    fd = r.first
    assert fd is not None  # a replay with differing ticks has its first difference
    state = fd.recorded[r.columns.index("state")]
    lines = [
        f"replay: DIFFERENT: {r.n_differing} of {r.n_ticks} ticks differ ({_comparison(r)}), "
        f"run {run.run_id} ({files}, {r.duration_s:.3f} s{tunings}){sets}",
        f"first difference: row {fd.row} (tick {fd.tick}), t = {fd.t_s:.4f} s after the first "
        f"tick, recorded state {_value('state', state)}",
    ]
    width = max(len(c) for c in r.columns)
    lines.append(f"  {'column':<{width}}  {'recorded':>24}  {'replayed':>24}  |diff|")
    a, b = np.array(fd.recorded), np.array(fd.replayed)
    d = abs_diff(a, b)
    for j, c in enumerate(r.columns):
        if fd.differs[j]:
            lines.append(
                f"  {c:<{width}}  {_value(c, a[j]):>24}  {_value(c, b[j]):>24}  {d[j]:.3g}"
            )
    lines.append("per column (columns that differ):")
    lines.append(f"  {'column':<{width}}  {'ticks':>6}  {'max |diff|':>10}  at row  first row")
    for c in r.columns:
        cd = r.diffs[c]
        if cd.ticks:
            lines.append(
                f"  {c:<{width}}  {cd.ticks:>6}  {cd.max_abs_diff:>10.3g}  {cd.max_row:>6}  "
                f"{cd.first_row:>9}"
            )
    lines.append(_version_line(r))
    return "\n".join(lines) + warnings


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def result_json(r: ReplayResult) -> dict[str, Any]:
    """The result as one JSON-ready object (non-finite numbers as null)."""
    run = r.run
    first = None
    fd = r.first
    if fd is not None:
        a, b = np.array(fd.recorded), np.array(fd.replayed)
        d = abs_diff(a, b)
        first = {
            "row": fd.row,
            "tick": fd.tick,
            "t_s": _num(fd.t_s),
            "columns": {
                c: {"recorded": _num(a[j]), "replayed": _num(b[j]), "abs_diff": _num(d[j])}
                for j, c in enumerate(r.columns)
                if fd.differs[j]
            },
        }
    m = run.meta
    return {
        "identical": r.identical,
        "ticks": r.n_ticks,
        "ticks_differing": r.n_differing,
        "tolerance": r.tolerance,
        "duration_s": _num(r.duration_s),
        "run_id": run.run_id,
        "files": [str(f) for f in run.files],
        "overrides": r.overrides,
        "tunings_applied": r.tunings_applied,
        "torn": r.torn,
        "first_difference": first,
        "columns": {
            c: {
                "ticks_differing": cd.ticks,
                "max_abs_diff": _num(cd.max_abs_diff),
                "max_row": cd.max_row,
                "first_row": cd.first_row,
            }
            for c, cd in r.diffs.items()
        },
        "version": {
            "recorded": m.get(META_VERSION),
            "recorded_source_sha256": m.get(META_SOURCE),
            "this": package_version(),
            "this_source_sha256": controller_source_hash(),
            "same_source": r.same_source,
        },
        "replayed_transitions": [
            {"t_s": _num(tt), "from": a, "to": b, "cause": c} for tt, a, b, c in r.transitions
        ],
    }
