"""How close the cables come to slack: true tensions per law and scenario (offline closed loop).

For every law and scenario, over the ticks from the first ACTIVE tick to the end (the plant's
truth at every physics step in that window): the lowest true lifting-cable tension as a share
of the payload's static weight m g (DNV-RP-H103's slack-sling criterion asks >= 10 %), the
lowest and highest true anti-swing tension, and the highest true vertical pull of the three
anti-swing cables (sum of e_z,i * T_i with the cable directions from the true swing angles,
hoist, crane joints and deck tilt) as a share of the allocation's configured vertical-pull
limit ``lift_fraction`` * m g (<= 100 %: the limit holds for the true tensions), and η (the
swing reduction against the crane without the cables, as ``control_bound.py`` gives it for the
laws), so a margin's safety and its cost come from one run. And the tension
loop's tracking error: true anti-swing tension minus the target the controller sent for it (the
last tick before that physics step), per cable RMS and the worst |error|, over the same window's
ACTIVE ticks.

With ``--drive-loss K@T`` (cable K = 1..3 lost at T s) the run injects a drive fault on the
direct backend (the drive's brake holds its drum) and reports, from T + 1 s on, the swing RMS
and the tensions: the measurement behind docs/control.md "Losing a winch".

Run: nice -n 10 .venv/bin/python benchmarks/slack_margins.py [--laws acat,hold]
[--scenarios a,b] [--drive-loss 2@10] [--mode safe|degraded] [--transport direct|bus]
[--duration S] [--set controller.key=json ...] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys

import numpy as np

from ppcdm_ctrl.model.params import Rig, load_rig

RIG_FILE = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml"))
SCENARIOS = ("table4-5deg", "table4-10deg", "sea-state-1", "sea-state-2", "sea-state-3", "push")
LAWS = ("acat", "hold")


def _rig(mode: str, settings: tuple[str, ...] = ()) -> Rig:
    """config/rig.yaml with ``controller.supervisor.on_drive_loss`` = *mode* (when given) and
    each ``dotted.key=json`` of *settings* applied, validated again."""
    rig = load_rig(RIG_FILE)
    data = rig.model_dump()
    if mode:
        data["controller"]["supervisor"]["on_drive_loss"] = mode
    for item in settings:
        key, _, value = item.partition("=")
        *path, last = key.split(".")
        node = data
        for k in path:
            node = node[k]
        if last not in node:
            raise SystemExit(f"--set {item}: no key {key!r} in the rig")
        node[last] = json.loads(value)
    return Rig.model_validate(data)


def measure(job: tuple[str, str, str, int, float, str, float, tuple[str, ...]]) -> dict:
    """One run: the figures of the module docstring."""
    from ppcdm_ctrl.control.supervisor import State
    from ppcdm_ctrl.tools.offline import TICK_COLUMNS, first_tick_s, run_closed_loop
    from sim_plant.observe import TRUTH_INDEX
    from sim_plant.scenario import DeviceFault, load_scenario

    ix = TRUTH_INDEX
    scenario_name, law, mode, lost, t_loss, transport, duration, settings = job
    rig = _rig(mode, settings)
    scenario = load_scenario(scenario_name)
    if duration > 0:
        scenario = scenario.model_copy(update={"duration_s": duration})
    if transport == "bus":
        from ppcdm_ctrl.tools.hil import run_hil

        if lost:  # the emulated drive raises an emergency, goes to FAULT and brakes
            node = rig_drive_node(rig, lost)
            fault = DeviceFault(kind="emergency", node=node, start_s=t_loss)
            scenario = scenario.model_copy(update={"device_faults": [fault]})
        run = run_hil(rig, scenario, law)
    else:
        hook = None
        if lost:

            def hook(backend, now_s: float) -> None:
                if now_s >= t_loss and backend.lost_drive < 0:
                    backend.lose_drive(lost - 1, f"drive {lost} emergency (injected)")

        run = run_closed_loop(rig, scenario, law, before_read=hook)
    states = run.ticks[:, TICK_COLUMNS.index("state")].astype(int)
    t_from = first_tick_s(run.ticks, State.ACTIVE) + 0.2
    if lost:
        t_from = t_loss + 1.0
    rec = run.record[run.record[:, ix["t_s"]] >= t_from]
    weight = rig.weight_n
    tens = rec[:, [ix["T1_N"], ix["T2_N"], ix["T3_N"]]]
    healthy = [i for i in range(3) if i != lost - 1]
    pull = true_vertical_pull(run.controller.cables, rec)
    tx, ty = rec[:, ix["theta_x_rad"]], rec[:, ix["theta_y_rad"]]
    err = tracking_error(run.ticks, rec, State.ACTIVE)
    eta = swing_reduction(rig, scenario, run.record)
    return {
        "scenario": scenario_name,
        "law": law,
        "mode": mode or "-",
        "lift_min_frac": float(np.min(rec[:, ix["T_lift_N"]]) / weight),
        "cable_min_n": float(np.min(tens[:, healthy])),
        "cable_max_n": float(np.max(tens[:, healthy])),
        "lost_min_n": float(np.min(tens[:, lost - 1])) if lost else math.nan,
        "lost_max_n": float(np.max(tens[:, lost - 1])) if lost else math.nan,
        "pull_max_frac": float(np.max(pull) / (rig.controller.limits.lift_fraction * weight)),
        "swing_rms_deg": math.degrees(float(np.sqrt(np.mean(tx**2 + ty**2)))),
        "eta": [eta.get(k, math.nan) for k in ("eta_theta_x", "eta_theta_y", "eta_space")],
        "track_rms_n": [float(v) for v in np.sqrt(np.mean(err**2, axis=0))] if err.size else [],
        "track_worst_n": float(np.max(np.abs(err))) if err.size else math.nan,
        "final_state": State(int(states[-1])).name,
        "cause": run.controller.supervisor.cause,
    }


def swing_reduction(rig: Rig, scenario, record: np.ndarray) -> dict:
    """η of the run's plant truth *record* against the crane without the cables (the same
    scenario, ``sim_plant.metrics`` from the scenario's ``metrics_from_s``), as
    ``control_bound.py`` computes it for the laws: what a margin change costs the swing."""
    from sim_plant.metrics import add_reductions, compute_metrics
    from sim_plant.run import run_scenario

    none = dict(run_scenario(rig, scenario).metrics)
    m = dict(compute_metrics(record, rig.weight_n, True, t_from_s=scenario.metrics_from_s))
    add_reductions(none, m)
    return m


def _pct(v: float) -> str:
    """*v* in % with one decimal; '-' where undefined (the push has no x swing)."""
    return f"{100 * v:.1f}" if math.isfinite(v) else "-"


def tracking_error(ticks: np.ndarray, rec: np.ndarray, state: int) -> np.ndarray:
    """True minus target tension (N), one column per cable, at every row of the plant's truth
    *rec* that follows a tick in *state*: a physics row at t ran under the command of the last
    tick before t (the direct backend steps to the tick's time, then takes its command)."""
    from ppcdm_ctrl.tools.offline import TICK_COLUMNS

    ix = _truth_index()
    k = np.searchsorted(ticks[:, 0], rec[:, ix["t_s"]] - 1e-9, side="right") - 1
    keep = k >= 0
    keep[keep] = ticks[k[keep], TICK_COLUMNS.index("state")].astype(int) == int(state)
    cols = [TICK_COLUMNS.index(f"T{i}_target_n") for i in (1, 2, 3)]
    targets = ticks[k[keep]][:, cols]
    return rec[keep][:, [ix["T1_N"], ix["T2_N"], ix["T3_N"]]] - targets


def true_vertical_pull(model, rec: np.ndarray) -> np.ndarray:
    """The three cables' true vertical pull (N) at every row of the plant's truth *rec*: their
    true tensions along the directions the controller's cable model gives for the true state
    (a fresh model with the controller's crane geometry and base height)."""
    from ppcdm_ctrl.control.cable_geometry import CableModel

    ix = _truth_index()
    cm = CableModel(model.geometry, model.base_z_m)
    cols = [ix[k] for k in ("theta_x_rad", "theta_y_rad", "H_m", "slew_rad", "luff_rad")]
    tilt = [ix["roll_rad"], ix["pitch_rad"]]
    tcols = [ix["T1_N"], ix["T2_N"], ix["T3_N"]]
    out = np.empty(len(rec))
    for k, row in enumerate(rec):
        tx, ty, h, slew, luff = (float(row[c]) for c in cols)
        g = cm.update(
            tx, ty, 0.0, 0.0, h, 0.0, slew, luff, float(row[tilt[0]]), float(row[tilt[1]]), 1e-3
        )
        ez = g.ez_inertial
        out[k] = ez[0] * row[tcols[0]] + ez[1] * row[tcols[1]] + ez[2] * row[tcols[2]]
    return out


def _truth_index() -> dict[str, int]:
    from sim_plant.observe import TRUTH_INDEX

    return TRUTH_INDEX


def rig_drive_node(rig: Rig, cable: int) -> int:
    """The node id of the drive of *cable* (1..3) in the rig's bus file."""
    from pathlib import Path

    from hal.canopen.backend import load_layout
    from ppcdm_ctrl.model.bus_schema import default_bus_file

    f = rig.hal.bus_file
    layout = load_layout(default_bus_file() if f is None else Path(f))
    return layout.drives[cable - 1].node_id


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laws", default=",".join(LAWS))
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--drive-loss", default="", help="K@T: cable K (1..3) lost at T s")
    ap.add_argument("--mode", default="", help="supervisor.on_drive_loss for the run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--transport", choices=("direct", "bus"), default="direct")
    ap.add_argument("--duration", type=float, default=0.0, help="cut the scenarios to this (s)")
    ap.add_argument("--set", action="append", default=[], help="rig key=json, e.g. a.b=1")
    a = ap.parse_args(argv)
    lost, t_loss = 0, math.inf
    if a.drive_loss:
        k, t = a.drive_loss.split("@")
        lost, t_loss = int(k), float(t)
    common = (a.mode, lost, t_loss, a.transport, a.duration, tuple(a.set))
    jobs = [(s, law, *common) for s in a.scenarios.split(",") for law in a.laws.split(",")]
    with mp.get_context("spawn").Pool(a.workers) as pool:
        rows = pool.map(measure, jobs)
    head = (
        "| scenario | law | mode | lift min / mg | pull max / lift limit | anti-swing min N | max N"
        " | lost cable min..max N | swing RMS deg | η θx/θy/S % | tracking RMS N (1/2/3) | worst N"
        " | end state |"
    )
    print(head)
    print("|" + "---|" * 13)
    for r in rows:
        lost_txt = (
            f"{r['lost_min_n']:.1f}..{r['lost_max_n']:.1f}" if lost else "-"
        )  # fmt: skip
        print(
            f"| {r['scenario']} | {r['law']} | {r['mode']} | {100 * r['lift_min_frac']:.1f} % | "
            f"{100 * r['pull_max_frac']:.1f} % | "
            f"{r['cable_min_n']:.1f} | {r['cable_max_n']:.1f} | {lost_txt} | "
            f"{r['swing_rms_deg']:.2f} | {'/'.join(_pct(v) for v in r['eta'])} | "
            f"{'/'.join(f'{v:.1f}' for v in r['track_rms_n']) or '-'} | "
            f"{r['track_worst_n']:.1f} | {r['final_state']} |"
        )
    for r in rows:
        if r["final_state"] not in ("ACTIVE", "DEGRADED"):
            print(f"{r['scenario']} {r['law']}: {r['final_state']}, {r['cause']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
