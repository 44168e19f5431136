"""The operability ("workability") map: residual swing over significant wave height and period.

One cell per (Hs, Tp): the worst residual swing over its seeds, and whether the sea state is
workable: every run acceptable (no lost run, no SAFE/FAULT end, no slack cable) and the swing
within the limit. The map is drawn as a heat map and written as a table.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HS_KEY = "scenario.ship.significant_height_m"
G = 9.81
# Hs over the deep-water peak wavelength above which a sea is steeper than real seas get (about
# 1/16-1/20 in severe storms): such cells are marked, their verdicts are of a sea that is not.
STEEP = 1.0 / 14.0
TP_KEY = "scenario.ship.peak_period_s"


@dataclass
class OperabilityGrid:
    """Worst-case figures per cell, rows = wave heights, columns = periods."""

    hs_m: list[float]
    tp_s: list[float]
    metric: str
    limit: float
    value: np.ndarray  # worst metric over the cell's runs (NaN: no figure)
    acceptable: np.ndarray  # bool: every run of the cell finished safely
    ran: np.ndarray  # bool: every run of the cell is there (False: interrupted, lost)
    why: list[list[str]]  # first problem of a cell that is not acceptable

    @property
    def steepness(self) -> np.ndarray:
        """Hs / λp, λp = g Tp² / 2π (deep water), per cell."""
        hs = np.asarray(self.hs_m)[:, None]
        tp = np.asarray(self.tp_s)[None, :]
        return hs / (G * tp**2 / (2 * math.pi))

    @property
    def operable(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return self.acceptable & (self.value <= self.limit)


def build_grid(settings, hs_m: list[float], tp_s: list[float], metric: str, limit: float):
    """Fill the grid from ranked sweep settings (``ppcdm_ctrl.tools.sweep_results.Setting``)."""
    value = np.full((len(hs_m), len(tp_s)), math.nan)
    ok = np.zeros((len(hs_m), len(tp_s)), dtype=bool)
    ran = np.zeros((len(hs_m), len(tp_s)), dtype=bool)
    why = [["" for _ in tp_s] for _ in hs_m]
    for s in settings:
        i, j = hs_m.index(s.params[HS_KEY]), tp_s.index(s.params[TP_KEY])
        figures = [r.get(metric) for r in s.runs]
        if figures and all(isinstance(v, int | float) and math.isfinite(v) for v in figures):
            value[i, j] = max(figures)
        ok[i, j] = s.acceptable
        ran[i, j] = s.complete
        why[i][j] = s.problems[0] if s.problems else ""
    return OperabilityGrid(hs_m, tp_s, metric, limit, value, ok, ran, why)


def write_table(grid: OperabilityGrid, path: Path) -> None:
    """One row per cell: Hs, Tp, the worst figure, acceptable, operable, why not."""
    op = grid.operable
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        metric = f"worst_{grid.metric}"
        w.writerow(["hs_m", "tp_s", "steepness", metric, "acceptable", "operable", "why_not"])
        steep = grid.steepness
        for i, hs in enumerate(grid.hs_m):
            for j, tp in enumerate(grid.tp_s):
                v = grid.value[i, j]
                reason = grid.why[i][j] or (
                    "" if op[i, j] else f"{grid.metric} {v:.3g} > {grid.limit:g}"
                )
                ok = bool(grid.acceptable[i, j])
                w.writerow([hs, tp, round(steep[i, j], 5), v, ok, bool(op[i, j]), reason])


def format_table(grid: OperabilityGrid) -> str:
    """Rows Hs, columns Tp; each cell the worst figure, 'ok' or 'NO' (or 'FAIL': not safe)."""
    head = "Hs \\ Tp [s]" + "".join(f"{tp:>14g}" for tp in grid.tp_s)
    lines = [f"worst {grid.metric} per sea state; operable if <= {grid.limit:g}", head]
    op = grid.operable
    for i, hs in enumerate(grid.hs_m):
        cells = []
        for j in range(len(grid.tp_s)):
            v = grid.value[i, j]
            if not grid.ran[i, j]:
                mark = "--"
            else:
                mark = "ok" if op[i, j] else ("NO" if grid.acceptable[i, j] else "FAIL")
            cells.append(f"{v:9.3g} {mark:>4}")
        lines.append(f"{hs:>8g} m  " + "".join(cells))
    n = int(op.sum())
    lines.append(f"{n} of {op.size} sea states operable (FAIL: a run ended unsafe, see table)")
    if not grid.ran.all():
        lines.append(f"--: {int((~grid.ran).sum())} sea states not (fully) run: no verdict yet")
    return "\n".join(lines)


def plot(grid: OperabilityGrid, title: str, path: Path) -> None:
    """The heat map: colour = worst residual swing, its value in each cell, failures boxed red."""
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1.2 * len(grid.tp_s) + 3.0, 0.8 * len(grid.hs_m) + 2.2))
    fig.set_layout_engine("constrained")
    ax = fig.add_subplot()
    finite = grid.value[np.isfinite(grid.value) & (grid.value > 0)]
    wide = finite.size and finite.max() / finite.min() > 20  # else small swings look alike
    norm = LogNorm(finite.min(), finite.max()) if wide else Normalize()
    im = ax.imshow(
        np.ma.masked_invalid(grid.value), origin="lower", cmap="viridis", aspect="auto", norm=norm
    )
    op = grid.operable
    steep = grid.steepness
    for i in range(len(grid.hs_m)):
        for j in range(len(grid.tp_s)):
            v = grid.value[i, j]
            text = "n/a" if not math.isfinite(v) else f"{v:.2g}"
            if not grid.ran[i, j]:
                text += "\nnot run"
            elif not grid.acceptable[i, j]:
                text += "\nunsafe"
            elif not op[i, j]:
                text += "\n> limit"
            if steep[i, j] > STEEP:
                text += f"\nsteep 1/{1 / steep[i, j]:.0f}"
            dark = bool(math.isfinite(v) and v > 0 and norm(v) < 0.6)
            ax.text(
                j,
                i,
                text,
                ha="center",
                va="center",
                fontsize=8,
                color="w" if dark or not op[i, j] else "k",
                bbox=None if op[i, j] else {"facecolor": "crimson", "alpha": 0.55, "pad": 1.5},
            )
    ax.set_xticks(range(len(grid.tp_s)), [f"{t:g}" for t in grid.tp_s])
    ax.set_yticks(range(len(grid.hs_m)), [f"{h:g}" for h in grid.hs_m])
    ax.set_xlabel("peak wave period Tp [s]")
    ax.set_ylabel("significant wave height Hs [m]")
    ax.set_title(
        f"{title}\noperable (plain cells): worst {grid.metric} <= {grid.limit:g}; "
        f"steep: Hs/λp > 1/{1 / STEEP:.0f}, beyond real seas"
    )
    fig.colorbar(im, ax=ax, label=f"worst {grid.metric}")
    fig.savefig(path, dpi=110)
