"""Where the configuration that ships with ppcdm lives: the default rig file, the demo, the
bus files and the standard scenarios. One function, so that every caller finds them the same
way in a checkout and in an installed package.

The repository keeps them in ``config/`` at its top; the wheel carries the same tree as
``ppcdm_ctrl/_config`` (``pyproject.toml``: a ``package-dir`` mapping and package data). An
editable install runs from the checkout and uses ``config/`` there.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve()
#: the wheel's copy, inside the package (tried first: an install's parent directory is
#: site-packages, whose ``config`` could be any other package's)
PACKAGED_CONFIG = _HERE.parents[1] / "_config"
#: the checkout's ``config/`` beside the packages
CHECKOUT_CONFIG = _HERE.parents[2] / "config"


def config_dir() -> Path:
    """The shipped ``config/`` directory (``rig.yaml``, ``demo.yaml``, ``bus/``,
    ``scenarios/``, ``sweeps/``).

    :raises FileNotFoundError: neither an installed copy nor a checkout's (a broken install).
    """
    for candidate in (PACKAGED_CONFIG, CHECKOUT_CONFIG):
        if (candidate / "rig.yaml").is_file():
            return candidate
    raise FileNotFoundError(
        f"the shipped configuration is missing: no rig.yaml in {PACKAGED_CONFIG} (an installed "
        f"ppcdm) nor in {CHECKOUT_CONFIG} (a checkout); reinstall ppcdm"
    )


def default_rig_file() -> Path:
    """The rig file commands use when none is given."""
    return config_dir() / "rig.yaml"
