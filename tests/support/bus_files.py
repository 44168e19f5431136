"""Bus files for tests: the shipped scale rig's as a fresh dict, written anywhere with its EDS
paths made absolute, and the third-party device descriptions in ``../shared/eds/``.

The vendor files are test data from outside the repository: they are read where they are (the
first ``shared/eds`` found beside the checkout or one level further up, where a worktree sits;
``$PPCDM_SHARED_EDS`` overrides), never copied in."""

from __future__ import annotations

import copy
import functools
import os
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[2]
SCALE_RIG_BUS = REPO / "config" / "bus" / "scale_rig.yaml"


@functools.cache
def _scale_rig() -> dict[str, Any]:
    return yaml.safe_load(SCALE_RIG_BUS.read_text())


def scale_rig_bus() -> dict[str, Any]:
    """config/bus/scale_rig.yaml as a fresh dict, its EDS paths absolute (edit it freely)."""
    data = copy.deepcopy(_scale_rig())
    for node in data["nodes"].values():
        node["eds"] = str((SCALE_RIG_BUS.parent / node["eds"]).resolve())
    return data


def write_bus(path: Path, data: dict[str, Any]) -> Path:
    """Write *data* as a bus file at *path*."""
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def shared_eds_dir() -> Path | None:
    """``../shared/eds/`` of the checkout (or of the directory holding the worktree), or None."""
    env = os.environ.get("PPCDM_SHARED_EDS")
    candidates = [Path(env)] if env else [REPO.parent / "shared" / "eds"]
    if not env:
        candidates.append(REPO.parent.parent / "shared" / "eds")
    return next((c for c in candidates if (c / "prbt_0_1.dcf").is_file()), None)
