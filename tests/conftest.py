"""Shared test set-up.

``tests/support`` (helpers shared by several test modules: the daemon harness, the shipped
configuration, the loop-timing rules) is importable from every test module, and the fixtures
below hand out the shipped configuration so that no test module loads config/rig.yaml or
config/demo.yaml on its own:

* ``rig_file``: config/rig.yaml;
* ``rig``: config/rig.yaml validated, loaded once per session (frozen, so shared safely);
* ``rig_yaml``: config/rig.yaml as a fresh dict, for a test that writes a variant of it;
* ``demo_cfg``: a factory ``demo_cfg(**daemon)`` of config/demo.yaml dicts with the
  recordings and status socket in the test's tmp_path (daemon_harness.demo_config);
* ``scenario``: a factory ``scenario(name, duration_s=None, faults=())`` of shipped scenarios;
* ``snapshot``: an empty ``SensorSnapshot`` for one test.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))

from daemon_harness import demo_config
from shipped_config import RIG_FILE, make_scenario, shipped_rig

from hal.types import SensorSnapshot
from ppcdm_ctrl.model.params import Rig


@pytest.fixture(scope="session")
def rig_file() -> Path:
    """config/rig.yaml."""
    return RIG_FILE


@pytest.fixture(scope="session")
def rig() -> Rig:
    """config/rig.yaml, validated once per session."""
    return shipped_rig()


@pytest.fixture
def rig_yaml() -> dict:
    """config/rig.yaml as a fresh dict (edit it freely)."""
    return yaml.safe_load(RIG_FILE.read_text())


@pytest.fixture
def demo_cfg(tmp_path: Path) -> Callable[..., dict]:
    """``demo_cfg(**daemon)``: config/demo.yaml with its recordings and status socket in
    tmp_path and the ``daemon`` section updated with *daemon* (a fresh dict per call)."""

    def make(**daemon: Any) -> dict:
        return demo_config(tmp_path, **daemon)

    return make


@pytest.fixture(scope="session")
def scenario() -> Callable[..., Any]:
    """``scenario(name, duration_s=None, faults=())``: a shipped scenario cut to a duration,
    with the given fault-injection entries."""
    return make_scenario


@pytest.fixture
def snapshot() -> SensorSnapshot:
    """An empty sensor snapshot (every value nan, as before the first read)."""
    return SensorSnapshot()
