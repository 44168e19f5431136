"""The HAL backend registry (hal/registry.py): names to classes, imported lazily."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from hal import registry
from hal.base import RigInterface
from hal.errors import HalBackendNotFoundError, HalConfigurationError, HalError
from hal.registry import BACKENDS, backend_class

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["nope", "", "SIM-DIRECT", "sim_direct", "canopen"])
def test_unknown_name_raises_and_lists_the_known_names(name: str) -> None:
    with pytest.raises(HalBackendNotFoundError) as info:
        backend_class(name)
    msg = str(info.value)
    assert repr(name) in msg
    assert "known: " in msg
    for known in BACKENDS:
        assert known in msg
    assert info.value.__cause__ is None and info.value.__suppress_context__  # no KeyError noise


def test_not_found_is_a_configuration_error() -> None:
    assert issubclass(HalBackendNotFoundError, HalConfigurationError)
    assert issubclass(HalConfigurationError, HalError)
    with pytest.raises(HalConfigurationError):
        backend_class("nope")


def test_known_names_are_listed_sorted(monkeypatch) -> None:
    monkeypatch.setitem(registry.BACKENDS, "a-first", ("hal.base", "RigInterface"))
    monkeypatch.setitem(registry.BACKENDS, "zz-last", ("hal.base", "RigInterface"))
    with pytest.raises(HalBackendNotFoundError) as info:
        backend_class("missing")
    listed = str(info.value).split("known: ", 1)[1].split(", ")
    assert listed == sorted(registry.BACKENDS)
    assert listed[0] == "a-first" and listed[-1] == "zz-last" and "sim-direct" in listed


def test_create_backend_builds_sim_direct_for_a_rig() -> None:
    from ppcdm_ctrl.model.params import Rig
    from sim_plant.backend import DirectPlantBackend
    from sim_plant.scenario import Scenario

    scenario = Scenario.model_validate({"name": "t", "duration_s": 0.1})
    backend = registry.create_backend("sim-direct", Rig(), scenario=scenario)
    assert isinstance(backend, DirectPlantBackend)
    with pytest.raises(HalBackendNotFoundError, match="sim-direct"):
        registry.create_backend("nope", Rig())


def test_sim_direct_resolves_to_the_direct_plant_backend() -> None:
    cls = backend_class("sim-direct")
    from sim_plant.backend import DirectPlantBackend

    assert cls is DirectPlantBackend
    assert issubclass(cls, RigInterface)


def _fresh_python(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return out.stdout.strip()


def test_the_registry_imports_no_backend_until_asked() -> None:
    """Importing the HAL (or the offline composition root) loads no backend module; asking for
    ``sim-direct`` imports the simulator then, and still no CAN stack."""
    code = (
        "import sys\n"
        "def loaded(*roots):\n"
        "    return sorted(m for m in sys.modules if m.split('.')[0] in roots"
        " or m.startswith('hal.canopen'))\n"
        "import hal.registry, ppcdm_ctrl.tools.offline\n"
        "before = loaded('sim_plant', 'can', 'canopen')\n"
        "cls = hal.registry.backend_class('sim-direct')\n"
        "after = 'sim_plant.backend' in sys.modules\n"
        "print(before, after, loaded('can', 'canopen'), cls.__module__, cls.__name__)\n"
    )
    assert _fresh_python(code) == "[] True [] sim_plant.backend DirectPlantBackend"


def test_can_backend_takes_its_timeouts_from_the_rig_config() -> None:
    """``hal.heartbeat_timeout_s`` and ``hal.node_timeout_s`` reach the CANopen master; the
    default is the profile's consumer time (three missed 100 ms heartbeats)."""
    from hal.canopen import profile
    from ppcdm_ctrl.model.params import Rig

    assert Rig().hal.heartbeat_timeout_s == profile.HEARTBEAT_TIMEOUT_S
    rig = Rig.model_validate({"hal": {"heartbeat_timeout_s": 1.25, "node_timeout_s": 7.0}})
    backend = registry.create_backend("can", rig)
    assert backend.heartbeat_timeout_s == 1.25 and backend.node_timeout_s == 7.0


@pytest.mark.parametrize("value", [0.2, 0.249, 0.0, -1.0, 2.01, 11.0])
def test_a_heartbeat_timeout_within_one_late_beat_or_too_long_is_refused(value: float) -> None:
    """Below 2.5 producer periods one late heartbeat (jitter on top of a lost one) would be a
    lost drive; beyond 2 s a silent drive goes unnoticed for too long (the heartbeat is what
    detects it)."""
    from hal.canopen import profile
    from ppcdm_ctrl.model.params import Rig

    assert 2 * profile.HEARTBEAT_PERIOD_MS / 1000.0 < 0.25  # the floor is above two beats
    with pytest.raises(ValueError, match="heartbeat_timeout_s"):
        Rig.model_validate({"hal": {"heartbeat_timeout_s": value}})


@pytest.mark.parametrize("value", [0.25, 1.0, 2.0])
def test_a_heartbeat_timeout_in_range_is_taken(value: float) -> None:
    from ppcdm_ctrl.model.params import Rig

    assert (
        Rig.model_validate({"hal": {"heartbeat_timeout_s": value}}).hal.heartbeat_timeout_s == value
    )
