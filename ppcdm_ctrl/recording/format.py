"""The daemon's recording format: what ``ppcdm replay`` and ``ppcdm report`` read.

One Arrow IPC stream file per rotation (written by ``ppcdm_ctrl.recording.writer.Recorder`` for
``ppcdm_ctrl.runtime.daemon``):

* columns: those of :data:`ppcdm_ctrl.recording.schema.TICK_SCHEMA`, in its order; the column
  sets below derive from it: :data:`INPUT_COLUMNS` (the snapshot the tick read, and its inputs)
  and :data:`COMPARED_COLUMNS` (what it produced); ``event_flags`` holds :data:`EVENT_START`,
  :data:`EVENT_STOP` and :data:`EVENT_TUNING` (what the daemon did just before that tick);
* schema metadata of every file (:func:`recording_metadata`): the run id, the validated rig
  config as JSON, the crane base height, the package version and a hash of the controller's
  source files, each column's unit (``ppcdm.units``, JSON), and the file's place in the run
  (``ppcdm.file_seq``, ``ppcdm.first_row``, ``ppcdm.file_reason``, added by the recorder). A
  tuning reload starts a new file at the first tick under the new config, so the file's config
  is the one to apply at that row.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from ppcdm_ctrl.recording.schema import EVENT_RESET as EVENT_RESET

# the event flags live with the column they fill; re-exported here, with the format
from ppcdm_ctrl.recording.schema import EVENT_START as EVENT_START
from ppcdm_ctrl.recording.schema import EVENT_STOP as EVENT_STOP
from ppcdm_ctrl.recording.schema import EVENT_TUNING as EVENT_TUNING
from ppcdm_ctrl.recording.schema import TICK_SCHEMA, TickSchema
from ppcdm_ctrl.recording.source_digest import source_digest

FORMAT = "2"  # 1: the columns before replay (no metadata)
META_FORMAT = "ppcdm.format"
META_RUN_ID = "ppcdm.run_id"
META_STARTED = "ppcdm.started_utc"
META_RIG = "ppcdm.rig"
META_BASE_Z = "ppcdm.base_z_m"
META_VERSION = "ppcdm.version"
META_SOURCE = "ppcdm.source_sha256"
META_PYTHON = "ppcdm.python"
META_NUMPY = "ppcdm.numpy"
META_PLATFORM = "ppcdm.platform"
META_CONFIG_PATH = "ppcdm.config_path"
META_UNITS = "ppcdm.units"  # {column: unit} of the tick schema, JSON
# each file's place in the run, written by the recorder (ppcdm_ctrl.recording.writer)
META_FILE_SEQ = "ppcdm.file_seq"
META_FIRST_ROW = "ppcdm.first_row"
META_FILE_REASON = "ppcdm.file_reason"
REQUIRED_META = (META_RUN_ID, META_RIG, META_BASE_Z, META_FILE_SEQ, META_FIRST_ROW)

# The modules whose source decides what a tick computes (the controller's imports from this
# project; a test checks the list against what importing the controller loads).
CONTROLLER_MODULES = (
    "hal.types",
    "ppcdm_ctrl.control.allocation",
    "ppcdm_ctrl.control.assist",
    "ppcdm_ctrl.control.cable_geometry",
    "ppcdm_ctrl.model.config_loader",
    "ppcdm_ctrl.control.controller",
    "ppcdm_ctrl.control.derivative",
    "ppcdm_ctrl.control.estimator",
    "ppcdm_ctrl.control.laws.acat",
    "ppcdm_ctrl.control.laws.base",
    "ppcdm_ctrl.control.laws.hold",
    "ppcdm_ctrl.control.laws.mpc",
    "ppcdm_ctrl.control.laws.pretension",
    "ppcdm_ctrl.control.laws.table",
    "ppcdm_ctrl.control.mass_estimator",
    "ppcdm_ctrl.model.geometry",
    "ppcdm_ctrl.model.params",
    "ppcdm_ctrl.model.rotation",
    "ppcdm_ctrl.model.safe_yaml",
    "ppcdm_ctrl.model.tension_steps",
    "ppcdm_ctrl.control.slack_guard",
    "ppcdm_ctrl.control.supervisor",
    "ppcdm_ctrl.control.swing_drive",
    "ppcdm_ctrl.control.target_shaping",
    "ppcdm_ctrl.control.tension_loop",
    "ppcdm_ctrl.control.tension_predictor",
)

# the column sets, from the schema (lists, as the tools compare them with Arrow's column names)
# what rebuilds a tick: its time, dt, events and the snapshot it read
INPUT_COLUMNS = list(TICK_SCHEMA.input_names)
# what the tick produced: the drive command ...
COMMAND_COLUMNS = list(TICK_SCHEMA.command_names)
# ... and what the controller decided on the way (state, estimates, targets)
CONTROLLER_COLUMNS = list(TICK_SCHEMA.controller_names)
COMPARED_COLUMNS = list(TICK_SCHEMA.compared_names)
REQUIRED_COLUMNS = list(TICK_SCHEMA.required_names)


@functools.cache
def controller_source_hash() -> str:
    """sha256 over the source of :data:`CONTROLLER_MODULES` (names and bytes)."""
    return source_digest(CONTROLLER_MODULES)


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ppcdm")
    except PackageNotFoundError:  # pragma: no cover - a source tree without the install
        return "unknown"


def rig_metadata(rig) -> dict[str, str]:
    """The metadata that carries *rig* (a validated ``params.Rig``)."""
    return {META_RIG: json.dumps(rig.model_dump(mode="json"), separators=(",", ":"))}


def recording_metadata(
    rig,
    base_z_m: float,
    run_id: str | None = None,
    config_path: str | Path = "",
    schema: TickSchema = TICK_SCHEMA,
) -> dict[str, str]:
    """Schema metadata for every file of a run (the recorder adds each file's place); the
    units are *schema*'s, the one the rows are built with."""
    import datetime
    import platform
    import uuid

    return {
        META_FORMAT: FORMAT,
        META_RUN_ID: run_id or uuid.uuid4().hex[:16],
        META_STARTED: datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        META_BASE_Z: repr(float(base_z_m)),
        META_VERSION: package_version(),
        META_SOURCE: controller_source_hash(),
        META_PYTHON: platform.python_version(),
        META_NUMPY: np.__version__,
        META_PLATFORM: platform.platform(),
        META_CONFIG_PATH: str(config_path),
        META_UNITS: json.dumps(schema.units, separators=(",", ":")),
        **rig_metadata(rig),
    }
