"""Robustness of the anti-swing laws to a rig that is not the one in the config (issue 14, item 4).

The controller reads ``config/rig.yaml`` as it is; the simulated rig differs in one respect per
case: the payload mass (±40 %), the hoist length the crane encoder reports (±10 %: the payload's
centre below the sheave is not known exactly), 20 ms more delay on every sensor, a 0.5° bias
of the swing-angle sensor (both axes), twice the winch friction (viscous and Coulomb), or a
load-cell gain error (±5 %, all four cells); ``lever0`` (not in the default set) gives the
controller a crane base on the sway axis (rig key ``ship.base_above_sway_axis_m`` 0, what the
daemon without a plant used before the key existed) while the scenario's ship has its lever;
``six-dof`` and ``elastic-lift`` (not in the default set either) run the more realistic plant:
the ship surging, swaying and heaving, the lifting cable an elastic rope that can go slack.
Each case runs the scenario without PP-PCDM (cables
detached, the same simulated rig) and in the offline closed loop with every law, and prints
per law η θx / η θy / η space, the anti-swing cables' min/max tension (over the metrics window,
which includes the pretension and engage ramps), their minimum while ACTIVE (from 0.2 s after
the first ACTIVE tick on: the tension the law and the slack guard answer for), the lifting
cable's minimum (and as % of the static weight), slack events and the supervisor's state at the
end.

Target (issue 14): >= 90 % angle reduction in every case for the best law, no slack or
over-limit cable; the last column says per case which law is best and whether it meets that.

``--set KEY=VALUE`` (repeatable) changes the controller's config only (the simulated rig keeps
the file's value), e.g. ``--set controller.estimator.mass.enabled=false``; VALUE is read as
YAML (true, 0.5, deck_pendulum).

Run: nice -n 10 .venv/bin/python benchmarks/robustness.py [--scenario sea-state-2]
     [--duration 30] [--laws acat,hold] [--cases nominal,mass-40,lever0] [--workers 2]
     [--set controller.estimator.model=constant_velocity] [--out r.json]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable
from typing import Any

from ppcdm_ctrl.model.config_loader import load_model
from ppcdm_ctrl.model.params import LAW_NAMES, Rig, load_rig

RIG_FILE = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml"))
ANTI_SWING_LAWS = ("acat", "hold", "mpc")  # the laws the table compares, where they exist
TARGET_ETA_ANGLE = 0.90
SENSORS_DELAYED = ("swing_angle", "load_cell", "ship_motion", "crane_encoder")

Doc = dict[str, Any]
# A case changes the simulated rig's document and/or the scenario's document.
Case = tuple[str, Callable[[Doc], None], Callable[[Doc], None]]


def _none(_: Doc) -> None:
    """No change."""


def _scale_mass(factor: float) -> Callable[[Doc], None]:
    def apply(rig: Doc) -> None:
        rig["payload"]["mass_kg"] *= factor

    return apply


def _sensor_error(**error: Any) -> Callable[[Doc], None]:
    def apply(scenario: Doc) -> None:
        scenario.setdefault("sensor_errors", []).append(error)

    return apply


def _delay(extra_s: float) -> Callable[[Doc], None]:
    def apply(rig: Doc) -> None:
        for name in SENSORS_DELAYED:
            rig["sensors"][name]["delay_s"] += extra_s

    return apply


def _friction(factor: float) -> Callable[[Doc], None]:
    def apply(rig: Doc) -> None:
        rig["winch"]["viscous_friction_n_m_s"] *= factor
        rig["winch"]["coulomb_friction_n_m"] *= factor

    return apply


def _six_dof(scenario: Doc) -> None:
    if "dof" not in scenario["ship"]:
        raise SystemExit("six-dof: the scenario's ship is not wave-driven (no 'dof' option)")
    scenario["ship"]["dof"] = "six_dof"


def _elastic_lift(rig: Doc) -> None:
    rig["payload"]["lift_cable"]["model"] = "elastic"


CASES: list[Case] = [
    ("nominal", _none, _none),
    ("mass-40", _scale_mass(0.6), _none),
    ("mass+40", _scale_mass(1.4), _none),
    ("hoist-10", _none, _sensor_error(sensor="crane_encoder", channels=["hoist"], scale=1 / 0.9)),
    ("hoist+10", _none, _sensor_error(sensor="crane_encoder", channels=["hoist"], scale=1 / 1.1)),
    ("delay+20ms", _delay(0.020), _none),
    ("swing-bias0.5", _none, _sensor_error(sensor="swing_angle", bias=0.5)),
    ("friction-x2", _friction(2.0), _none),
    ("loadcell-5", _none, _sensor_error(sensor="load_cell", scale=0.95)),
    ("loadcell+5", _none, _sensor_error(sensor="load_cell", scale=1.05)),
    ("lever0", _none, _none),
    ("six-dof", _none, _six_dof),
    ("elastic-lift", _elastic_lift, _none),
]
# The realism options (the plant, not an error in the config) are not in the default set.
OPTION_CASES = ("lever0", "six-dof", "elastic-lift")
DEFAULT_CASES = [c[0] for c in CASES if c[0] not in OPTION_CASES]
# The controller's sway-axis lever where a case sets it (default: the scenario's).
CONTROLLER_LEVER_M = {"lever0": 0.0}
CASE_NOTES = {
    "mass-40": "true mass 0.6 x config",
    "mass+40": "true mass 1.4 x config",
    "hoist-10": "true H 10 % shorter than the encoder reads",
    "hoist+10": "true H 10 % longer than the encoder reads",
    "delay+20ms": "every sensor 20 ms later",
    "swing-bias0.5": "swing sensor +0.5 deg on both axes",
    "friction-x2": "winch viscous + Coulomb friction x2",
    "loadcell-5": "load cells read 5 % low",
    "loadcell+5": "load cells read 5 % high",
    "lever0": "the controller's sway-axis lever 0 instead of the scenario's",
    "six-dof": "the ship also surges, sways and heaves (ship.dof: six_dof)",
    "elastic-lift": "the lifting cable an elastic rope (payload.lift_cable.model: elastic)",
}


def _case(name: str) -> Case:
    for c in CASES:
        if c[0] == name:
            return c
    raise SystemExit(f"--cases: no case {name!r}; cases: {', '.join(c[0] for c in CASES)}")


def _overrides(pairs: list[str]) -> list[tuple[list[str], Any]]:
    """``KEY=VALUE`` strings as (key path, YAML value); SystemExit naming a malformed one."""
    import yaml

    out = []
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set: expected KEY=VALUE (e.g. controller.law=hold), got {pair!r}")
        out.append((key.split("."), yaml.safe_load(value)))
    return out


def _controller_config(overrides: list[tuple[list[str], Any]]) -> Rig:
    """The rig file with the --set overrides (validated as the loader validates a file)."""
    config = load_rig(RIG_FILE)
    if not overrides:
        return config
    doc = config.model_dump()
    for path, value in overrides:
        node = doc
        for k in path[:-1]:
            if not isinstance(node, dict) or k not in node:
                raise SystemExit(f"--set: {'.'.join(path)}: no key {k!r} in {RIG_FILE}")
            node = node[k]
        if path[-1] not in node:
            raise SystemExit(f"--set: {'.'.join(path)}: no key {path[-1]!r} in {RIG_FILE}")
        node[path[-1]] = value
    return load_model(Rig, f"{RIG_FILE} (--set)", doc)


def _world(
    case: str, scenario: str, duration: float | None, overrides: list | None = None
) -> tuple[Rig, Rig, Any]:
    """(the controller's rig, the simulated rig, the scenario) of one case."""
    from sim_plant.scenario import Scenario, load_scenario

    _, rig_change, scenario_change = _case(case)
    config = _controller_config(overrides or [])
    rig_doc = load_rig(RIG_FILE).model_dump()
    rig_change(rig_doc)
    plant_rig = load_model(Rig, f"{RIG_FILE} ({case})", rig_doc)
    sc_doc = load_scenario(scenario).model_dump()
    if duration is not None:
        sc_doc["duration_s"] = duration
        sc_doc["metrics_from_s"] = min(sc_doc["metrics_from_s"], 0.5 * duration)
    scenario_change(sc_doc)
    sc = load_model(Scenario, f"{scenario} ({case})", sc_doc)
    return config, plant_rig, sc


ENGAGE_SETTLE_S = 0.2  # the ACTIVE minimum counts from this long after the first ACTIVE tick


def active_tension_min(run: Any) -> float:
    """The anti-swing cables' smallest true tension (N) from ENGAGE_SETTLE_S after *run*'s first
    ACTIVE tick on (NaN if it never reached ACTIVE)."""
    import numpy as np

    from ppcdm_ctrl.control.supervisor import State
    from ppcdm_ctrl.tools.offline import first_tick_s
    from sim_plant.observe import TRUTH_INDEX

    ix = TRUTH_INDEX
    t_from = first_tick_s(run.ticks, State.ACTIVE) + ENGAGE_SETTLE_S
    rec = run.record[run.record[:, ix["t_s"]] >= t_from]
    cols = [ix["T1_N"], ix["T2_N"], ix["T3_N"]]
    return float(np.min(rec[:, cols])) if rec.size else math.nan


def run_job(job: tuple[str, str, str, float | None, list]) -> dict:
    """One case x law (or 'none': cables detached) on one scenario; plain, picklable data."""
    from sim_plant.metrics import compute_metrics
    from sim_plant.run import run_scenario

    case, law, scenario, duration, overrides = job
    config, plant_rig, sc = _world(case, scenario, duration, overrides)
    t0 = time.perf_counter()
    out: dict = {"case": case, "law": law}
    if law == "none":
        metrics = dict(run_scenario(plant_rig, sc).metrics)
    else:
        from ppcdm_ctrl.tools.offline import run_closed_loop

        lever = CONTROLLER_LEVER_M.get(case)
        run = run_closed_loop(config, sc, law, plant_rig=plant_rig, base_z_m=lever)
        metrics = dict(compute_metrics(run.record, plant_rig.weight_n, True, sc.metrics_from_s))
        out["state_end"] = run.controller.supervisor.state.name
        out["active_t_min_n"] = active_tension_min(run)
        mass = run.controller.mass
        out["mass_kg"] = {
            "config": config.payload.mass_kg,
            "true": plant_rig.payload.mass_kg,
            "estimate_end": mass.mass_kg if config.controller.estimator.mass.enabled else None,
            "frozen_ticks": mass.frozen,
        }
        out["left_active"] = [
            f"{t.t_s:.2f} s {t.target.name}: {t.cause}"
            for t in run.transitions
            if t.source.name == "ACTIVE"
        ]
    out["weight_n"] = plant_rig.weight_n
    out["t_max_n"] = config.controller.limits.t_max_n
    out["wall_s"] = time.perf_counter() - t0
    out["metrics"] = {
        k: v for k, v in metrics.items() if isinstance(v, int | float | bool | list | str)
    }
    return out


def _eta(base: dict, m: dict, key: str) -> float:
    b = base["metrics"][key]
    return (b - m["metrics"][key]) / b if b else math.nan


def table(results: list[dict], laws: list[str]) -> tuple[str, list[str]]:
    """The printed table (a Markdown table) and the per-case verdicts."""
    by = {(r["case"], r["law"]): r for r in results}
    cases = [c[0] for c in CASES if any(r["case"] == c[0] for r in results)]
    head = (
        "| case | law | η θx % | η θy % | η space % | T min / max N | T min ACTIVE N "
        "| lift min N (% mg) | slack (cables / lift) | end state |"
    )
    lines = [head, "|" + "---|" * 10]
    verdicts = []
    for case in cases:
        base = by.get((case, "none"))
        if base is None:
            continue
        best: tuple[float, str] | None = None
        for law in laws:
            r = by.get((case, law))
            if r is None:
                continue
            m = r["metrics"]
            ex, ey, es = (
                _eta(base, r, k) for k in ("theta_x_pp_deg", "theta_y_pp_deg", "swing_space_cm2")
            )
            lift_min = m["lift_tension_range_n"][0]
            over = m["cable_tension_max_n"] > r["t_max_n"]
            slack = m.get("slack_events", 0) + m["lift_slack_events"]
            ok = slack == 0 and not over and r["state_end"] == "ACTIVE"
            score = min(ex, ey)
            if ok and (best is None or score > best[0]):
                best = (score, law)
            state = r["state_end"] + (" (left ACTIVE)" if r["left_active"] else "")
            lines.append(
                f"| {case} | {law} | {100 * ex:.1f} | {100 * ey:.1f} | {100 * es:.2f} "
                f"| {m['cable_tension_min_n']:.1f} / {m['cable_tension_max_n']:.1f}"
                f"{' OVER' if over else ''} "
                f"| {r['active_t_min_n']:.1f} "
                f"| {lift_min:.1f} ({100 * lift_min / r['weight_n']:.0f} %) "
                f"| {m.get('slack_events', 0)} / {m['lift_slack_events']} | {state} |"
            )
        if best is None:
            verdicts.append(f"{case}: no law without slack, over-limit cable or leaving ACTIVE")
        else:
            met = "meets" if best[0] >= TARGET_ETA_ANGLE else "MISSES"
            verdicts.append(
                f"{case}: best {best[1]} (min angle η {100 * best[0]:.1f} %) {met} the 90 % target"
                f"{'; ' + CASE_NOTES[case] if case in CASE_NOTES else ''}"
            )
    return "\n".join(lines), verdicts


def mass_lines(results: list[dict]) -> str:
    """The mass estimate at the end of each closed-loop run against the true mass."""
    lines = [
        "| case | law | true kg | estimate kg | error % | frozen ticks |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        m = r.get("mass_kg")
        if not m or m["estimate_end"] is None:
            continue
        err = 100 * (m["estimate_end"] - m["true"]) / m["true"]
        lines.append(
            f"| {r['case']} | {r['law']} | {m['true']:.2f} | {m['estimate_end']:.2f} "
            f"| {err:+.1f} | {m['frozen_ticks']} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="sea-state-2", help="standard name or file")
    ap.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    default_laws = [law for law in ANTI_SWING_LAWS if law in LAW_NAMES]
    ap.add_argument("--laws", default=",".join(default_laws), help="comma-separated")
    ap.add_argument("--cases", default=",".join(DEFAULT_CASES), help="comma-separated")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    ap.add_argument(
        "--set", action="append", default=[], help="KEY=VALUE in the controller's config"
    )
    args = ap.parse_args(argv)
    overrides = _overrides(args.set)
    _controller_config(overrides)  # a bad key or value stops here, not in a worker
    laws = [x for x in args.laws.split(",") if x]
    for law in laws:
        if law not in LAW_NAMES:
            raise SystemExit(f"--laws: no law {law!r}; laws: {', '.join(LAW_NAMES)}")
    cases = [_case(x)[0] for x in args.cases.split(",") if x]
    jobs = [
        (c, law, args.scenario, args.duration, overrides) for c in cases for law in ["none", *laws]
    ]
    t0 = time.perf_counter()
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            results = pool.map(run_job, jobs, chunksize=1)
    else:
        results = [run_job(j) for j in jobs]
    wall = time.perf_counter() - t0
    config, _, sc = _world(cases[0], args.scenario, args.duration, overrides)
    e = config.controller.estimator
    print(
        f"robustness on {sc.name}: {sc.duration_s:g} s (metrics from {sc.metrics_from_s:g} s), "
        f"seed {sc.seed}; controller config {os.path.relpath(RIG_FILE)}"
        f"{' with ' + ', '.join(args.set) if args.set else ''}; estimator.model {e.model}, "
        f"mass estimate {'on' if e.mass.enabled else 'off'}; wall {wall:.0f} s"
    )
    text, verdicts = table(results, laws)
    print(text)
    print()
    for v in verdicts:
        print(v)
    if e.mass.enabled:
        print()
        print(mass_lines(results))
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
