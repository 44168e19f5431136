"""Expand a sweep into runs, each validated and self-contained, before anything runs.

Every run carries its whole rig and scenario as plain data, so a worker on another machine needs
the ppcdm package but none of our files. A run's id hashes that data, the law and the code's
fingerprint: a resumed sweep skips exactly the runs whose inputs and code are unchanged.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ppcdm_ctrl.model.config_loader import ConfigError, load_model, read_yaml
from ppcdm_ctrl.model.overlay import resolve_overlay, set_paths
from ppcdm_ctrl.model.params import LAW_NAMES, Rig
from ppcdm_ctrl.recording.source_digest import source_digest
from ppcdm_ctrl.tools.sweep_spec import Sweep, scenario_source

SCENARIO_PREFIX = "scenario."
PACKAGES = ("ppcdm_ctrl", "hal", "sim_plant")
# What a run imports (the direct backend comes through the HAL registry by name).
RUN_MODULES = (
    "ppcdm_ctrl.tools.sweep_worker",
    "ppcdm_ctrl.tools.offline",
    "sim_plant.backend",
    "sim_plant.metrics",
)


@dataclass(frozen=True)
class RunTask:
    """One closed-loop run of a sweep: everything a worker needs, as plain data."""

    run_id: str
    setting_id: str  # the same for every scenario and seed of one parameter combination
    params: dict[str, Any]  # dotted key -> value, as the sweep names them
    scenario_name: str
    seed: int
    law: str
    rig: dict[str, Any]
    scenario: dict[str, Any]


def code_fingerprint() -> str:
    """A digest of the source of every module a run executes (controller, HAL, simulator).

    The modules are found by importing the run's entry points in a fresh interpreter, so an
    edit to a module no run loads (the daemon, a report) does not make a sweep start over.
    """
    probe = (
        "import importlib, sys\n"
        "for name in sys.argv[1:]: importlib.import_module(name)\n"
        "for name, m in sorted(sys.modules.items()):\n"
        f"    if name.split('.')[0] in {PACKAGES!r} and getattr(m, '__file__', None):\n"
        "        print(name)\n"
    )
    names = subprocess.run(
        [sys.executable, "-c", probe, *RUN_MODULES], capture_output=True, text=True, check=True
    ).stdout.split()
    return source_digest(names)[:16]


def _digest(doc: Any) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def load_base_rig(path: Path) -> dict[str, Any]:
    """The base rig file as a mapping (an overlay resolved onto its base)."""
    data = read_yaml(path)
    if data.get("kind", "rig") == "overlay":
        data = resolve_overlay(path, data)
    load_model(Rig, path, data)  # the base itself must be valid
    return data


def plan(sweep: Sweep, sweep_path: str | Path, rig_path: Path) -> list[RunTask]:
    """Every run of *sweep*, validated: a bad combination fails here, naming it.

    :raises ConfigError: an invalid base rig or scenario, an unknown law, or a combination
        whose rig or scenario does not validate.
    """
    from sim_plant.scenario import Scenario, load_scenario

    base = load_base_rig(rig_path)
    scenarios = {
        name: load_scenario(scenario_source(name, sweep_path)).model_dump(mode="json")
        for name in sweep.scenarios
    }
    seen: dict[str, str] = {}
    grid = sweep.grid()
    keys = list(grid)
    fingerprint = code_fingerprint()
    tasks: list[RunTask] = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        params = dict(zip(keys, combo, strict=True))
        where = f"{sweep_path} (parameters {_describe(params)})"
        rig_over = {k: v for k, v in params.items() if not k.startswith(SCENARIO_PREFIX)}
        scn_over = {
            k.removeprefix(SCENARIO_PREFIX): v
            for k, v in params.items()
            if k.startswith(SCENARIO_PREFIX)
        }
        rig = load_model(Rig, where, set_paths(base, rig_over, where))
        law = sweep.law or rig.controller.law
        if law not in LAW_NAMES:
            raise ConfigError(where, [f"law: value {law!r} is not allowed: use one of {LAW_NAMES}"])
        rig_doc = rig.model_dump(mode="json")
        setting_id = _digest({"rig": rig_doc, "law": law, "scenario": scn_over})
        for name, seed in itertools.product(sweep.scenarios, sweep.seeds):
            changes = dict(scn_over, seed=seed)
            if sweep.duration_s is not None:
                changes["duration_s"] = sweep.duration_s
            scn_where = f"{where}, scenario {name}, seed {seed}"
            scenario = load_model(
                Scenario, scn_where, set_paths(scenarios[name], changes, scn_where)
            )
            scn_doc = scenario.model_dump(mode="json")
            run_id = _digest({"rig": rig_doc, "scenario": scn_doc, "law": law, "code": fingerprint})
            if run_id in seen:
                raise ConfigError(
                    sweep_path,
                    [
                        f"{scn_where} is the same run as {seen[run_id]}: "
                        "a value that changes nothing?"
                    ],
                )
            seen[run_id] = scn_where
            tasks.append(RunTask(run_id, setting_id, params, name, seed, law, rig_doc, scn_doc))
    return tasks


def _describe(params: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in params.items()) or "none"
