"""Typed, validated tuning sweeps (the ``kind: sweep`` YAML files in ``config/sweeps/``).

A sweep names the parameters to vary (dotted key paths into the rig file, or into the scenario
with a ``scenario.`` prefix) with a list of values or a range, the scenarios and seeds to run
each combination on, what to optimise and which runs count as acceptable::

    kind: sweep
    rig: ../rig.yaml                       # relative to the sweep file
    parameters:
      controller.hold.stiffness_n_m: {from: 300, to: 1500, num: 5}
      controller.hold.damping_n_s_m: [50, 100, 150, 200, 250]
    scenarios: [table4-5deg, sea-state-2]
    seeds: [1, 2]
    duration_s: 30
    objective: {metric: swing_space_cm2, goal: minimise, aggregate: mean}
    constraints:
      cable_tension_max_n: {max: 260}
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from ppcdm_ctrl.model.config_loader import ConfigError, load_model, read_yaml
from ppcdm_ctrl.model.params import Section

Scalar = float | int | bool | str


class LinearRange(Section):
    """``num`` values evenly spaced from ``from`` to ``to`` inclusive."""

    start: float = Field(alias="from", description="first value")
    stop: float = Field(alias="to", description="last value")
    num: int = Field(ge=2, le=1000, description="how many values")
    scale: Literal["linear", "log"] = Field("linear", description="spacing")

    @model_validator(mode="after")
    def _positive_for_log(self) -> LinearRange:
        if self.scale == "log" and not (self.start > 0 and self.stop > 0):
            raise ValueError("a log range needs from > 0 and to > 0")
        return self

    def values(self) -> list[float]:
        if self.scale == "log":
            return [float(v) for v in np.geomspace(self.start, self.stop, self.num)]
        return [float(v) for v in np.linspace(self.start, self.stop, self.num)]


ParameterValues = Annotated[
    list[Scalar] | LinearRange, Field(description="a list of values or a range")
]


class Objective(Section):
    """The metric that ranks the settings, and how runs of one setting are combined."""

    metric: str = Field("swing_space_cm2", min_length=1, description="a metric column")
    goal: Literal["minimise", "maximise"] = Field("minimise", description="direction")
    aggregate: Literal["mean", "max", "min", "median"] = Field(
        "mean", description="over the scenarios and seeds of one setting"
    )


class Bound(Section):
    """Acceptable range of one metric, in every run of a setting."""

    min: float | None = Field(None, description="lowest acceptable value")
    max: float | None = Field(None, description="highest acceptable value")

    @model_validator(mode="after")
    def _some_bound(self) -> Bound:
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min {self.min} > max {self.max}")
        return self


class ParetoAxes(Section):
    """The two metrics whose trade-off the Pareto front shows (both minimised)."""

    x: str = Field("swing_space_cm2", description="residual swing space (mean over runs)")
    y: str = Field("cable_tension_max_n", description="peak cable tension (max over runs)")


class Sweep(Section):
    """One tuning sweep (``kind: sweep``)."""

    kind: Literal["sweep"] = "sweep"
    name: str = Field("sweep", min_length=1, description="label for reports")
    rig: str = Field("../rig.yaml", min_length=1, description="base rig file, relative to here")
    law: str | None = Field(None, description="control law; default: the rig's controller.law")
    parameters: dict[str, ParameterValues] = Field(
        default_factory=dict, description="dotted key -> values (scenario.* for the scenario)"
    )
    scenarios: list[str] = Field(min_length=1, description="scenario names or paths")
    seeds: list[int] = Field(default_factory=lambda: [1], min_length=1, description="wave seeds")
    duration_s: float | None = Field(None, gt=0, le=3600, description="override each scenario's")
    objective: Objective = Field(default_factory=Objective)
    constraints: dict[str, Bound] = Field(default_factory=dict, description="metric -> bounds")
    pareto: ParetoAxes = Field(default_factory=ParetoAxes)

    @model_validator(mode="after")
    def _check(self) -> Sweep:
        for key, values in self.parameters.items():
            if not key or any(not part for part in key.split(".")):
                raise ValueError(f"parameters: {key!r} is not a dotted key path")
            if isinstance(values, list) and not values:
                raise ValueError(f"parameters.{key}: give at least one value")
            if isinstance(values, list) and any(
                isinstance(v, float) and not math.isfinite(v) for v in values
            ):
                raise ValueError(f"parameters.{key}: values must be finite")
        for key, values in self.grid().items():
            if len(set(values)) != len(values):
                raise ValueError(
                    f"parameters.{key}: {values} repeats a value (the same runs twice)"
                )
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds: {self.seeds} repeats a seed")
        if len(set(self.scenarios)) != len(self.scenarios):
            raise ValueError(f"scenarios: {self.scenarios} repeats a scenario")
        return self

    def grid(self) -> dict[str, list[Scalar]]:
        """Every parameter's values, in file order."""
        return {
            key: list[Scalar](v if isinstance(v, list) else v.values())
            for key, v in self.parameters.items()
        }


def scenario_source(name: str, sweep_path: str | Path) -> str:
    """A scenario entry as ``load_scenario`` takes it: a path relative to the sweep file when
    such a file exists there, else the entry as written (a standard name or a path)."""
    candidate = Path(sweep_path).parent / name
    if (
        Path(name).suffix in (".yaml", ".yml")
        and not Path(name).is_absolute()
        and candidate.exists()
    ):
        return str(candidate.resolve())
    return name


def resolved_copy(sweep: Sweep, sweep_path: str | Path, rig_path: Path) -> str:
    """The sweep as YAML with its rig and scenario files as absolute paths: it reproduces the
    sweep from anywhere (the results directory keeps it)."""
    import yaml

    doc = sweep.model_dump(mode="json", by_alias=True)
    doc["rig"] = str(rig_path)
    doc["scenarios"] = [scenario_source(n, sweep_path) for n in sweep.scenarios]
    return f"# ppcdm tune: the sweep of these results, paths resolved ({sweep_path})\n" + (
        yaml.safe_dump(doc, sort_keys=False)
    )


def load_sweep(path: str | Path) -> tuple[Sweep, Path]:
    """The validated sweep and its base rig file's path (resolved against the sweep file).

    :raises ConfigError: on any problem, naming file, key path and value.
    """
    data: dict[str, Any] = read_yaml(path)
    kind = data.get("kind", "sweep")
    if kind != "sweep":
        raise ConfigError(
            path, [f"kind: value {kind!r} is not allowed: a sweep file needs 'sweep'"]
        )
    sweep = load_model(Sweep, path, data)
    return sweep, (Path(path).parent / sweep.rig).resolve()
