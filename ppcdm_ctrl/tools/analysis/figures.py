"""The report's PNG figures, in the paper's style: time on x, labelled axes with units, a legend
naming each run.

Built on :class:`matplotlib.figure.Figure` directly, never pyplot: no GUI backend is chosen, no
global figure state is left behind, and saving goes through the Agg canvas, so it works headless
(a rig computer, CI, ssh). Each figure function takes every run, draws what they hold, and
returns a :class:`FigureResult` that says which runs it left out and why; a figure no run can
feed is not drawn at all, and its result says why.

Figures (file names in :data:`FIGURES`): swing angles (Figs. 10-11, 19-22 of the paper), the
payload's deck-plane path with its swing space (Fig. 9), cable lengths, speeds and tensions
(Figs. 12-15), the lifting-cable tension against the payload's weight (Figs. 16-17), and the
ship's roll and pitch (Fig. 8).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse, Rectangle

from ppcdm_ctrl.tools.analysis.run_model import CABLES, DEG, RunData

DPI = 110
RUN_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:brown", "tab:olive")
BASELINE_COLOUR = "0.45"  # the crane without PP-PCDM, grey as in the paper's comparisons
CABLE_COLOURS = ("tab:blue", "tab:orange", "tab:green")
CABLE_NAMES = ("I", "II", "III")
LINESTYLES = ("-", "--", "-.", ":")
_CABLE_INDEX = re.compile(r"\b([A-Za-z]+)[123](_)")  # T1_meas_n -> Ti_meas_n


@dataclass
class FigureResult:
    """One figure of the report: drawn (``file``) or not (``omitted``), and notes on its data."""

    name: str  # the PNG is <name>.png
    title: str
    caption: str = ""
    file: str | None = None
    omitted: str | None = None  # why the figure was not drawn
    left_out: list[str] = field(default_factory=list)  # "run: why", runs not in a drawn figure
    notes: list[str] = field(default_factory=list)  # where the data came from, gaps


def _colours(runs: Sequence[RunData]) -> dict[int, str]:
    out, k = {}, 0
    for i, r in enumerate(runs):
        if r.controller == "none":
            out[i] = BASELINE_COLOUR
        else:
            out[i] = RUN_COLOURS[k % len(RUN_COLOURS)]
            k += 1
    return out


def _gaps(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """Insert NaN where time jumps (dropped ticks, files of a directory) so no line bridges it."""
    if len(t) < 3:
        return (t, *ys)
    dt = np.diff(t)
    limit = max(10.0 * float(np.median(dt)), 0.05)
    cut = np.flatnonzero(dt > limit) + 1
    if not cut.size:
        return (t, *ys)
    return tuple(np.insert(np.asarray(a, dtype=float), cut, np.nan) for a in (t, *ys))


def _omit(result: FigureResult, runs: Sequence[RunData], why: Callable[[RunData], str]):
    result.omitted = "; ".join(f"{r.label}: {why(r)}" for r in runs)
    return None, result


def _left_out(result: FigureResult, runs: Sequence[RunData], have, why: str) -> None:
    for r in runs:
        if r not in have:
            result.left_out.append(f"{r.label}: {why}")


def _sources(result: FigureResult, runs: Sequence[RunData], names: Sequence[str]) -> None:
    """Say where each recording's (not the sim's truth) series came from."""
    for r in runs:
        if r.kind != "recording":
            continue
        seen = dict.fromkeys(
            _CABLE_INDEX.sub(r"\1i\2", r.sources[n]) for n in names if n in r.sources and r.has(n)
        )
        if seen:
            result.notes.append(f"{r.label}: " + "; ".join(seen))


# --- figures -------------------------------------------------------------------------------


def swing_angles(runs: Sequence[RunData]) -> tuple[Figure | None, FigureResult]:
    res = FigureResult(
        "swing_angles",
        "Swing angles",
        "Swing angles θx and θy (eq. 14, relative to the deck) against time, every run "
        "overlaid: with a run without PP-PCDM (controller none) beside a controlled one, "
        "this is the paper's with/without comparison.",
    )
    return _angle_panels(
        res,
        runs,
        ("theta_x_rad", "theta_y_rad"),
        (r"$\theta_x$ [deg]", r"$\theta_y$ [deg]"),
        "Swing angles (eq. 14, relative to the deck)",
        "swing angles",
        height=5.6,
        dash_later=False,
    )


def payload_path(runs: Sequence[RunData]) -> tuple[Figure | None, FigureResult]:
    res = FigureResult(
        "payload_path",
        "Payload path and swing space",
        "The payload's path in the deck plane (x_S along the ship, y_S across it, from the "
        "crane base G), one panel per run with its own scale. Dashed: the bounding box; "
        "dotted: the ellipse inscribed in it, whose area π/4·Δx·Δy is the swing space "
        "(eq. 55).",
    )
    have = [r for r in runs if r.has("x_deck_m", "y_deck_m")]
    if not have:
        return _omit(res, runs, _why_no_path)
    colour = _colours(runs)
    n = len(have)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.2 * cols + 0.6, 4.2 * rows + 0.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, r in zip(axes, have, strict=False):
        c = colour[runs.index(r)]
        x, y = r.series["x_deck_m"] * 100.0, r.series["y_deck_m"] * 100.0
        ok = np.isfinite(x) & np.isfinite(y)
        x0, x1, y0, y1 = x[ok].min(), x[ok].max(), y[ok].min(), y[ok].max()
        ax.plot(x, y, color=c, lw=0.7)
        ax.plot(x[ok][0], y[ok][0], "o", color=c, ms=4, label="start")
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", ec=c, lw=0.9))
        ax.add_patch(
            Ellipse(((x0 + x1) / 2, (y0 + y1) / 2), x1 - x0, y1 - y0, fill=False, ls=":", ec="k")
        )
        space = r.metrics.get("swing_space_cm2")
        text = f"S = {space:.4g} cm²" if isinstance(space, int | float) else "S: -"
        ax.set_title(
            f"{r.label}\n{text}, Δx = {x1 - x0:.3g} cm, Δy = {y1 - y0:.3g} cm", fontsize="medium"
        )
        ax.set_xlabel(r"$x_d$ (along $x_S$) [cm]")
        ax.set_ylabel(r"$y_d$ (along $y_S$) [cm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.margins(0.08)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle("Payload path in the deck plane and swing space")
    _left_out(res, runs, have, _why_no_path_text)
    _sources(res, have, ("x_deck_m",))
    return fig, res


def _why_no_path(r: RunData) -> str:
    if r.kind == "recording":
        return (
            "the recording holds no payload position, and no measured swing angles to derive "
            "it from (eq. 14 with the hoist length)"
        )
    return "the run holds no deck-plane payload position (x_deck_m, y_deck_m)"


_why_no_path_text = "it holds no payload position nor angles to derive it from"


def cables(runs: Sequence[RunData]) -> tuple[Figure | None, FigureResult]:
    res = FigureResult(
        "cables",
        "Cable lengths, speeds and tensions",
        "The three anti-swing cables (I at the boom tip, II at +x, III at −x): length L_i, "
        "speed dL_i/dt (positive: the winch pays out) and tension T_i against time, one column "
        "per run, rows sharing their scale.",
    )
    rows_spec = (
        ("L{}_m", "cable length $L_i$ [m]"),
        ("L{}_rate_m_s", "cable speed $\\dot L_i$ [m/s]"),
        ("T{}_N", "cable tension $T_i$ [N]"),
    )

    def holds(r: RunData, pattern: str) -> bool:
        return any(r.has(pattern.format(i)) for i in CABLES)

    have = [r for r in runs if any(holds(r, p) for p, _ in rows_spec)]
    if not have:
        return _omit(res, runs, lambda r: "holds no cable lengths, speeds or tensions")
    n = len(have)
    fig = Figure(figsize=(min(max(4.6 * n + 1.0, 8.0), 19.0), 8.0), layout="constrained")
    axes = fig.subplots(3, n, sharex="col", sharey="row", squeeze=False)
    for j, r in enumerate(have):
        for k, (pattern, ylabel) in enumerate(rows_spec):
            ax = axes[k, j]
            if not holds(r, pattern):
                ax.text(
                    0.5,
                    0.5,
                    "not in this run",
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                    color="0.4",
                )
                res.notes.append(f"{r.label}: no {ylabel.split(' $')[0]}s")
            for i, name, c in zip(CABLES, CABLE_NAMES, CABLE_COLOURS, strict=True):
                key = pattern.format(i)
                if r.has(key):
                    t, y = _gaps(r.t_s, r.series[key])
                    ax.plot(t, y, color=c, lw=0.9, label=f"cable {name}")
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_ylabel(ylabel)
        axes[0, j].set_title(r.label, fontsize="medium")
        axes[-1, j].set_xlabel("time t [s]")
    handles, labels = [], []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize="small")
    fig.suptitle("Anti-swing cables: lengths, speeds and tensions")
    _left_out(res, runs, have, "it holds no cable lengths, speeds or tensions")
    _sources(res, have, [p.format(i) for p, _ in rows_spec for i in CABLES])
    return fig, res


def lift_tension(runs: Sequence[RunData]) -> tuple[Figure | None, FigureResult]:
    res = FigureResult(
        "lift_tension",
        "Lifting-cable tension",
        "The lifting cable's tension against time, and the payload's weight m·g (dashed). "
        "A tension below the weight means the anti-swing cables carry part of the load "
        "(tension assist); a swinging payload alone keeps it near m·g·cos θ.",
    )
    have = [r for r in runs if r.has("T_lift_N")]
    if not have:
        return _omit(res, runs, lambda r: "holds no lifting-cable tension")
    colour = _colours(runs)
    fig = Figure(figsize=(9.0, 4.2), layout="constrained")
    ax = fig.subplots()
    for i, r in enumerate(runs):
        if r in have:
            t, y = _gaps(r.t_s, r.series["T_lift_N"])
            ax.plot(t, y, color=colour[i], lw=1.0, label=r.label)
    weights = sorted({round(r.weight_n, 3) for r in have if r.weight_n})
    for w in weights:
        ax.axhline(w, color="k", ls="--", lw=1.0, label=f"payload weight m·g = {w:.1f} N")
    if not weights:
        res.notes.append("payload weight unknown: no weight line")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("lifting-cable tension $T$ [N]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    fig.suptitle("Lifting-cable tension against the payload's weight")
    _left_out(res, runs, have, "it holds no lifting-cable tension")
    _sources(res, have, ("T_lift_N",))
    for r in have:
        if r.weight_source and not r.weight_source.endswith(".meta.json"):
            res.notes.append(f"{r.label}: weight from {r.weight_source}")
    return fig, res


def ship_motion(runs: Sequence[RunData]) -> tuple[Figure | None, FigureResult]:
    res = FigureResult(
        "ship_motion",
        "Ship motion",
        "The ship's (or motion platform's) roll and pitch against time. Runs of one "
        "scenario share the same motion and overlap; later runs are drawn dashed.",
    )
    return _angle_panels(
        res,
        runs,
        ("roll_rad", "pitch_rad"),
        (r"roll $\varphi_r$ [deg]", r"pitch $\theta_p$ [deg]"),
        "Ship motion: roll and pitch",
        "roll or pitch",
        height=5.0,
        dash_later=True,
    )


def _angle_panels(
    res: FigureResult,
    runs: Sequence[RunData],
    names: tuple[str, str],
    ylabels: tuple[str, str],
    title: str,
    what: str,
    height: float,
    dash_later: bool,
) -> tuple[Figure | None, FigureResult]:
    """Two angles (series in rad, drawn in degrees) against time, one panel each, every run
    overlaid in its colour; with *dash_later*, runs after the first that has them are dashed."""
    have = [r for r in runs if r.has(names[0]) or r.has(names[1])]
    if not have:
        return _omit(res, runs, lambda r: f"holds no {what}")
    colour = _colours(runs)
    fig = Figure(figsize=(9.0, height), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for k, r in enumerate(have):
        ls = LINESTYLES[min(k, 1)] if dash_later else "-"
        for ax, name in zip(axes, names, strict=True):
            if r.has(name):
                t, y = _gaps(r.t_s, r.series[name] / DEG)
                ax.plot(t, y, color=colour[runs.index(r)], ls=ls, lw=1.0, label=r.label)
    axes[0].set_ylabel(ylabels[0])
    axes[1].set_ylabel(ylabels[1])
    axes[1].set_xlabel("time t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small")
    fig.suptitle(title)
    _left_out(res, runs, have, f"it holds no {what}")
    _sources(res, have, names)
    return fig, res


FIGURES: tuple[Callable[[Sequence[RunData]], tuple[Figure | None, FigureResult]], ...] = (
    swing_angles,
    payload_path,
    cables,
    lift_tension,
    ship_motion,
)


def draw_figures(runs: Sequence[RunData], out_dir: str | Path) -> list[FigureResult]:
    """Draw every figure the runs can feed into *out_dir* as PNG; one result per figure."""
    out = Path(out_dir)
    results = []
    for draw in FIGURES:
        fig, res = draw(list(runs))
        if fig is not None:
            res.file = f"{res.name}.png"
            fig.savefig(out / res.file, dpi=DPI)
        results.append(res)
    return results
