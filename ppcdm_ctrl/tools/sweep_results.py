"""A sweep's results: the table of runs, the ranked settings, and the Pareto front.

A *setting* is one parameter combination; its runs are the scenarios and seeds it ran on. A
setting is acceptable when every run finished, ended outside SAFE/FAULT, never let a cable go
slack and met every constraint of the sweep; acceptable settings rank first, by the objective
aggregated over their runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, SupportsFloat

import numpy as np

from ppcdm_ctrl.tools.sweep_plan import RunTask
from ppcdm_ctrl.tools.sweep_spec import Sweep

AGGREGATES: dict[str, Callable[[Sequence[float]], SupportsFloat]] = {
    "mean": np.mean,
    "max": np.max,
    "min": np.min,
    "median": np.median,
}


@dataclass
class Setting:
    """One parameter combination and what its runs showed."""

    setting_id: str
    params: dict[str, Any]
    runs: list[dict[str, Any]]
    objective: float = math.nan
    pareto_x: float = math.nan  # mean over the runs
    pareto_y: float = math.nan  # max over the runs
    problems: list[str] = field(default_factory=list)
    on_front: bool = False
    expected: int = 0  # runs the sweep has for this setting (scenarios x seeds)

    @property
    def complete(self) -> bool:
        return len(self.runs) >= self.expected

    @property
    def acceptable(self) -> bool:
        return not self.problems


def _value(row: dict[str, Any], key: str) -> float:
    v = row.get(key)
    return math.nan if v is None or isinstance(v, str) else float(v)


def settings_of(tasks: Sequence[RunTask], rows: dict[str, dict[str, Any]], sweep: Sweep):
    """Group the finished rows of *tasks* by setting and judge each setting.

    Returns ``(settings ranked best first, the rows of this sweep in task order)``.
    """
    groups: dict[str, Setting] = {}
    ordered: list[dict[str, Any]] = []
    expected: dict[str, int] = {}
    for task in tasks:
        expected[task.setting_id] = expected.get(task.setting_id, 0) + 1
        s = groups.setdefault(task.setting_id, Setting(task.setting_id, task.params, []))
        row = rows.get(task.run_id)
        if row is not None:
            s.runs.append(row)
            ordered.append(row)
    agg = AGGREGATES[sweep.objective.aggregate]
    for s in groups.values():
        s.expected = expected[s.setting_id]
        _judge(s, s.expected, sweep)
        values = [_value(r, sweep.objective.metric) for r in s.runs]
        if values and all(math.isfinite(v) for v in values):
            s.objective = float(agg(values))
        xs = [_value(r, sweep.pareto.x) for r in s.runs]
        ys = [_value(r, sweep.pareto.y) for r in s.runs]
        if xs and all(map(math.isfinite, xs + ys)):
            s.pareto_x, s.pareto_y = float(np.mean(xs)), float(np.max(ys))
    mark_front(list(groups.values()))
    sign = 1.0 if sweep.objective.goal == "minimise" else -1.0

    def order(s: Setting) -> tuple[int, float]:
        obj = s.objective if math.isfinite(s.objective) else math.inf * sign
        return (0 if s.acceptable else 1, sign * obj)

    return sorted(groups.values(), key=order), ordered


def _judge(s: Setting, expected: int, sweep: Sweep) -> None:
    if len(s.runs) < expected:
        s.problems.append(f"{expected - len(s.runs)} of {expected} runs missing")
    for r in s.runs:
        where = f"{r['scenario']} seed {r['seed']}"
        if r.get("error"):
            s.problems.append(f"{where}: {r['error']}")
            continue
        if not r.get("safe_end"):
            s.problems.append(f"{where}: ended {r.get('state_end')} ({r.get('cause_end')})")
        if _value(r, "slack_events") > 0:
            s.problems.append(f"{where}: {int(_value(r, 'slack_events'))} slack events")
        for metric, bound in sweep.constraints.items():
            v = _value(r, metric)
            if not math.isfinite(v):
                s.problems.append(f"{where}: {metric} undefined")
            elif bound.min is not None and v < bound.min:
                s.problems.append(f"{where}: {metric} {v:.4g} < {bound.min:g}")
            elif bound.max is not None and v > bound.max:
                s.problems.append(f"{where}: {metric} {v:.4g} > {bound.max:g}")


def mark_front(settings: list[Setting]) -> None:
    """Mark the acceptable settings no other acceptable setting beats on both Pareto axes."""
    pts = [s for s in settings if s.acceptable and math.isfinite(s.pareto_x)]
    for s in pts:
        s.on_front = not any(
            o is not s
            and o.pareto_x <= s.pareto_x
            and o.pareto_y <= s.pareto_y
            and (o.pareto_x < s.pareto_x or o.pareto_y < s.pareto_y)
            for o in pts
        )


def write_table(rows: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """The runs as one table: Parquet (typed, for pandas/polars/DuckDB) and CSV (for anyone)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from ppcdm_ctrl.tools.sweep_worker import INFO_COLUMNS, METRIC_COLUMNS

    first = ["run_id", "setting_id", "scenario", "seed", "law"]
    params = sorted({k for r in rows for k in r if k.startswith("param:")})
    known = [*first, *params, *METRIC_COLUMNS, *INFO_COLUMNS]
    rest = sorted({k for r in rows for k in r} - set(known))
    columns = [k for k in known if any(k in r for r in rows)] + rest
    arrays = [_column([r.get(k) for r in rows], pa) for k in columns]
    table = pa.Table.from_arrays(arrays, names=columns)
    paths = [out / "results.parquet", out / "results.csv"]
    pq.write_table(table, paths[0])
    pacsv.write_csv(table, paths[1])
    return paths


def _column(values: list[Any], pa):
    """One typed column, whatever order its values come in; a missing or NaN figure is null.

    (Typed from the first row, a column whose first run erred would take the wrong type.)
    """

    def missing(v: Any) -> bool:
        return v is None or (isinstance(v, float) and math.isnan(v))

    present = [v for v in values if not missing(v)]
    if present and all(isinstance(v, bool) for v in present):
        kind = pa.bool_()
    elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        kind = pa.int64()
    elif present and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        kind = pa.float64()
    else:
        kind = pa.string()
        values = [v if missing(v) or isinstance(v, str) else str(v) for v in values]
    return pa.array([None if missing(v) else v for v in values], type=kind)


def write_settings(settings: Sequence[Setting], sweep: Sweep, path: Path) -> None:
    """The ranked settings (one row each) as CSV: rank, parameters, objective, Pareto axes."""
    import csv

    keys = list(settings[0].params) if settings else []
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "rank",
                "setting_id",
                *keys,
                f"objective_{sweep.objective.aggregate}_{sweep.objective.metric}",
                f"mean_{sweep.pareto.x}",
                f"max_{sweep.pareto.y}",
                "acceptable",
                "pareto_front",
                "runs",
                "problems",
            ]
        )
        for i, s in enumerate(settings, 1):
            w.writerow(
                [
                    i,
                    s.setting_id,
                    *(s.params[k] for k in keys),
                    s.objective,
                    s.pareto_x,
                    s.pareto_y,
                    s.acceptable,
                    s.on_front,
                    len(s.runs),
                    "; ".join(s.problems),
                ]
            )


def plot_front(settings: Sequence[Setting], sweep: Sweep, path: Path) -> None:
    """Every setting on the two Pareto axes, the front joined, the best ringed (PNG)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5.0), layout="constrained")
    ax = fig.add_subplot()
    ok = [s for s in settings if s.acceptable and math.isfinite(s.pareto_x)]
    bad = [s for s in settings if not s.acceptable and math.isfinite(s.pareto_x)]
    front = sorted((s for s in ok if s.on_front), key=lambda s: s.pareto_x)
    if bad:
        ax.scatter(
            [s.pareto_x for s in bad],
            [s.pareto_y for s in bad],
            marker="x",
            color="0.6",
            label="not acceptable",
        )
    ax.scatter([s.pareto_x for s in ok], [s.pareto_y for s in ok], color="C0", label="acceptable")
    if front:
        ax.plot(
            [s.pareto_x for s in front],
            [s.pareto_y for s in front],
            "-o",
            color="C3",
            label="Pareto front",
        )
    best = settings[0] if settings and settings[0].acceptable else None
    if best is not None and math.isfinite(best.pareto_x):
        ax.scatter(
            [best.pareto_x],
            [best.pareto_y],
            s=220,
            facecolors="none",
            edgecolors="k",
            label="best by objective",
        )
    ax.set_xlabel(f"mean {sweep.pareto.x} over runs")
    ax.set_ylabel(f"max {sweep.pareto.y} over runs")
    ax.set_title(f"{sweep.name}: residual swing against peak cable tension")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=110)
