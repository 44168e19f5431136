"""ppcdm_ctrl.model.shipped and the packaging that backs it: config/ is found in the checkout
and, as ppcdm_ctrl/_config, in an installed wheel (the wheel itself: tests/test_install.py,
slow); every package and every shipped config file is declared in pyproject.toml."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

import pytest
from shipped_config import CONFIG, REPO

from ppcdm_ctrl.model import shipped

PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]


def test_the_checkout_uses_its_own_config_directory() -> None:
    assert not shipped.PACKAGED_CONFIG.exists()  # only a built wheel has ppcdm_ctrl/_config
    assert shipped.config_dir() == CONFIG
    assert shipped.default_rig_file() == CONFIG / "rig.yaml"


def test_an_installed_copy_comes_first(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "rig.yaml").write_text("kind: rig\n")
    monkeypatch.setattr(shipped, "PACKAGED_CONFIG", tmp_path)
    assert shipped.config_dir() == tmp_path


def test_no_config_anywhere_is_a_clear_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(shipped, "PACKAGED_CONFIG", tmp_path / "a")
    monkeypatch.setattr(shipped, "CHECKOUT_CONFIG", tmp_path / "b")
    with pytest.raises(FileNotFoundError) as err:
        shipped.config_dir()
    assert str(tmp_path / "a") in str(err.value) and str(tmp_path / "b") in str(err.value)


def test_every_package_in_the_tree_is_declared() -> None:
    """pyproject.toml lists the packages by name (the config mapping rules out ``find``): a
    new package that is not listed would be missing from the wheel."""
    found = {
        ".".join(init.parent.relative_to(REPO).parts)
        for root in ("ppcdm_ctrl", "hal", "sim_plant")
        for init in (REPO / root).rglob("__init__.py")
    }
    # config/ and each of its directories (setuptools warns of a data directory whose name
    # could be imported but that is not listed; the package data carries the files either way)
    found |= {"ppcdm_ctrl._config"} | {
        ".".join(("ppcdm_ctrl._config", *d.relative_to(CONFIG).parts))
        for d in CONFIG.rglob("*")
        if d.is_dir() and all(part.isidentifier() for part in d.relative_to(CONFIG).parts)
    }
    declared = set(SETUPTOOLS["packages"])
    assert found - declared == set(), "packages (or config/ directories) missing from pyproject"
    assert declared - found == set(), "declared packages that do not exist"
    assert SETUPTOOLS["package-dir"] == {"ppcdm_ctrl._config": "config"}


def test_every_shipped_config_file_is_package_data() -> None:
    """Every file under config/ matches a package-data pattern of ppcdm_ctrl._config, so the
    wheel carries the whole tree (a bus file's EDS too)."""
    patterns = SETUPTOOLS["package-data"]["ppcdm_ctrl._config"]
    files = [p.relative_to(CONFIG).as_posix() for p in CONFIG.rglob("*") if p.is_file()]
    assert files
    # setuptools' "**/" matches zero or more directories; fnmatch's "*" crosses "/" already
    left = [
        f for f in files if not any(fnmatch.fnmatch(f, p.removeprefix("**/")) for p in patterns)
    ]
    assert left == [], f"config files the wheel would not carry: {left} (patterns {patterns})"
