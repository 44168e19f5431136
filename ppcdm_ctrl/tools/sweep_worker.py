"""One sweep run on a worker: the offline closed loop, reduced to a row of figures.

Runs in a Dask worker process (this machine's or a cluster's): it takes a
:class:`~ppcdm_ctrl.tools.sweep_plan.RunTask`'s plain data and returns plain data, so nothing but
the installed ppcdm package is needed where it runs. A run the plant cannot simulate is a result
too (its ``error`` says why), not a lost run.
"""

from __future__ import annotations

import math
import time
from typing import Any

# The figures every row has (NaN where a run has none), in table order. Objective, constraint
# and Pareto metrics are checked against this list before a sweep starts.
METRIC_COLUMNS: tuple[str, ...] = (
    "theta_x_pp_deg",
    "theta_y_pp_deg",
    "theta_x_rms_deg",
    "theta_y_rms_deg",
    "theta_max_abs_deg",
    "swing_space_cm2",
    "cable_tension_min_n",
    "cable_tension_max_n",
    "slack_events",
    "lift_tension_over_weight_max",
    "lift_tension_min_n",
    "roll_pp_deg",
    "pitch_pp_deg",
    "active_fraction",
    "transitions",
    "safe_end",
    "wall_s",
    "realtime_factor",
)
INFO_COLUMNS: tuple[str, ...] = ("state_end", "cause_end", "error")


def run_task(task) -> dict[str, Any]:
    """Run one task; the row has the task's identity, its parameters and METRIC_COLUMNS."""
    from ppcdm_ctrl.model.params import Rig

    row: dict[str, Any] = {
        "run_id": task.run_id,
        "setting_id": task.setting_id,
        "scenario": task.scenario_name,
        "seed": task.seed,
        "law": task.law,
        **{f"param:{k}": v for k, v in task.params.items()},
        **dict.fromkeys(METRIC_COLUMNS, math.nan),
        **dict.fromkeys(INFO_COLUMNS, ""),
    }
    from sim_plant.plant import PlantError
    from sim_plant.scenario import Scenario

    rig = Rig.model_validate(task.rig)
    scenario = Scenario.model_validate(task.scenario)
    t0 = time.perf_counter()
    try:
        row.update(figures(rig, scenario, task.law))
    except PlantError as exc:
        row["error"] = f"plant: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    row["realtime_factor"] = scenario.duration_s / row["wall_s"]
    return row


def figures(rig, scenario, law: str) -> dict[str, Any]:
    """The closed loop's figures for one run (METRIC_COLUMNS and INFO_COLUMNS keys)."""
    import numpy as np

    from ppcdm_ctrl.control.supervisor import State
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.metrics import compute_metrics
    from sim_plant.observe import TRUTH_INDEX

    run = run_closed_loop(rig, scenario, law)
    m = compute_metrics(run.record, rig.weight_n, True, t_from_s=scenario.metrics_from_s)
    rec = run.record[run.record[:, TRUTH_INDEX["t_s"]] >= scenario.metrics_from_s - 1e-12]
    theta = rec[:, [TRUTH_INDEX["theta_x_rad"], TRUTH_INDEX["theta_y_rad"]]]
    ticks = run.ticks
    states = ticks[ticks[:, 0] >= scenario.metrics_from_s - 1e-12, 1]
    sup = run.controller.supervisor
    return {
        "theta_x_pp_deg": m["theta_x_pp_deg"],
        "theta_y_pp_deg": m["theta_y_pp_deg"],
        "theta_x_rms_deg": m["theta_x_rms_deg"],
        "theta_y_rms_deg": m["theta_y_rms_deg"],
        "theta_max_abs_deg": float(np.degrees(np.max(np.abs(theta)))),
        "swing_space_cm2": m["swing_space_cm2"],
        "cable_tension_min_n": m["cable_tension_min_n"],
        "cable_tension_max_n": m["cable_tension_max_n"],
        "slack_events": int(m["slack_events"]),
        "lift_tension_over_weight_max": m["lift_tension_over_weight_max"],
        "lift_tension_min_n": m["lift_tension_range_n"][0],
        "roll_pp_deg": m["roll_range_deg"][1] - m["roll_range_deg"][0],
        "pitch_pp_deg": m["pitch_range_deg"][1] - m["pitch_range_deg"][0],
        "active_fraction": float(np.mean(states == float(State.ACTIVE))) if len(states) else 0.0,
        "transitions": len(run.transitions),
        "safe_end": sup.state not in (State.SAFE, State.FAULT),
        "state_end": sup.state.name,
        "cause_end": sup.cause,
    }
