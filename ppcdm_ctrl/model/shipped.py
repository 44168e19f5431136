"""Where the configuration that ships with ppcdm lives: the default rig file, the demo, the
bus files and the standard scenarios. One function, so that every caller finds them the same
way in a checkout and in an installed package."""

from __future__ import annotations

from pathlib import Path


def config_dir() -> Path:
    """The shipped ``config/`` directory (``rig.yaml``, ``demo.yaml``, ``bus/``,
    ``scenarios/``, ``sweeps/``)."""
    return Path(__file__).resolve().parents[2] / "config"


def default_rig_file() -> Path:
    """The rig file commands use when none is given."""
    return config_dir() / "rig.yaml"
