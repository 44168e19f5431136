"""The repository's shipped configuration, loaded once for every test module that needs it:
the paths of config/rig.yaml and config/demo.yaml, the validated rig, and scenarios from
config/scenarios with a test's own duration and faults.

The conftest fixtures (``rig``, ``rig_file``, ``demo_cfg``, ``scenario``, ...) hand these out;
this module is for the few places a fixture cannot serve (a module constant that a
``pytest.mark.parametrize`` list or a bound computed at import needs)."""

from __future__ import annotations

import functools
from collections.abc import Iterable
from pathlib import Path

from ppcdm_ctrl.model.params import Rig, load_rig
from sim_plant.scenario import Scenario, load_scenario

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "config"
RIG_FILE = CONFIG / "rig.yaml"
DEMO_FILE = CONFIG / "demo.yaml"
SWEEPS = CONFIG / "sweeps"


@functools.cache
def shipped_rig() -> Rig:
    """config/rig.yaml, validated (a frozen model: safe to share between tests)."""
    return load_rig(RIG_FILE)


def make_scenario(
    name: str, duration_s: float | None = None, faults: Iterable[dict] = ()
) -> Scenario:
    """The shipped scenario *name*, cut to *duration_s* (its own when None), with *faults*
    (the plant's fault injection entries) instead of its own."""
    data = load_scenario(name).model_dump()
    if duration_s is not None:
        data["duration_s"] = duration_s
    data["faults"] = [dict(f) for f in faults]
    return Scenario.model_validate(data)
