"""Run a scenario offline, as fast as the machine allows, and keep the truth of every step.

``run_scenario`` steps the plant for the scenario's duration with an optional *controller*
callback (called every physics step with the plant; it may return winch torques). With no
controller the anti-swing cables are detached: the crane "without PP-PCDM".
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ppcdm_ctrl.model.params import Rig
from sim_plant.metrics import compute_metrics
from sim_plant.observe import N_TRUTH, TRUTH_COLUMNS, TRUTH_INDEX
from sim_plant.plant import Plant
from sim_plant.scenario import Scenario

StepHook = Callable[[Plant], "np.ndarray | tuple[float, float, float] | None"]
ProgressHook = Callable[[int, int], None]

# CSV columns: name -> (truth column, scale).
CSV_COLUMNS: dict[str, tuple[str, float]] = {
    "t_s": ("t_s", 1.0),
    "roll_deg": ("roll_rad", 180 / math.pi),
    "pitch_deg": ("pitch_rad", 180 / math.pi),
    "theta_x_deg": ("theta_x_rad", 180 / math.pi),
    "theta_y_deg": ("theta_y_rad", 180 / math.pi),
    "theta_x_rate_deg_s": ("theta_x_rate_rad_s", 180 / math.pi),
    "theta_y_rate_deg_s": ("theta_y_rate_rad_s", 180 / math.pi),
    "x_deck_m": ("x_deck_m", 1.0),
    "y_deck_m": ("y_deck_m", 1.0),
    "z_deck_m": ("z_deck_m", 1.0),
    "L1_m": ("L1_m", 1.0),
    "L2_m": ("L2_m", 1.0),
    "L3_m": ("L3_m", 1.0),
    "L1_rate_m_s": ("L1_rate_m_s", 1.0),
    "L2_rate_m_s": ("L2_rate_m_s", 1.0),
    "L3_rate_m_s": ("L3_rate_m_s", 1.0),
    "T1_N": ("T1_N", 1.0),
    "T2_N": ("T2_N", 1.0),
    "T3_N": ("T3_N", 1.0),
    "T_lift_N": ("T_lift_N", 1.0),
    "H_m": ("H_m", 1.0),
    "slew_deg": ("slew_rad", 180 / math.pi),
    "luff_deg": ("luff_rad", 180 / math.pi),
}


@dataclass
class RunResult:
    """The truth record of one run (rows in TRUTH_COLUMNS order) and its metrics."""

    scenario: Scenario
    controller: str
    record: np.ndarray
    metrics: Mapping[str, object]  # compute_metrics' figures, and what the caller adds
    extra: dict[str, object] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        return self.record[:, TRUTH_INDEX[name]]

    def write_csv(self, path: str | Path) -> None:
        """One row per physics step, the columns of CSV_COLUMNS (degrees at this edge)."""
        cols = [self.record[:, TRUTH_INDEX[src]] * scale for src, scale in CSV_COLUMNS.values()]
        table = np.column_stack(cols)
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(CSV_COLUMNS.keys())
            writer.writerows(np.round(table, 9).tolist())


def run_scenario(
    rig: Rig,
    scenario: Scenario,
    controller: StepHook | None = None,
    controller_name: str = "none",
    progress: ProgressHook | None = None,
) -> RunResult:
    """Simulate *scenario* on *rig*; cables attached only when a *controller* is given."""
    plant = Plant(rig, scenario, cables_attached=controller is not None)
    n_steps = round(scenario.duration_s / scenario.physics_dt_s)
    record = np.empty((n_steps + 1, N_TRUTH))
    record[0] = plant.truth()
    report_every = max(1, n_steps // 200)
    for i in range(1, n_steps + 1):
        torques = controller(plant) if controller is not None else None
        plant.step(torques)
        record[i] = plant.truth()
        if progress is not None and i % report_every == 0:
            progress(i, n_steps)
    metrics = compute_metrics(
        record, rig.weight_n, plant.attached, t_from_s=scenario.metrics_from_s
    )
    return RunResult(scenario, controller_name, record, metrics)


__all__ = ["CSV_COLUMNS", "TRUTH_COLUMNS", "RunResult", "run_scenario"]
