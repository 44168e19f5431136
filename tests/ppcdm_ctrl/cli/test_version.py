"""``ppcdm --version`` (the installed distribution's version) and ``ppcdm check-config`` with no
file (the shipped default rig): the two commands an installer runs first."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys

from ppcdm_ctrl.model.shipped import default_rig_file


def _ppcdm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_version_prints_the_package_version() -> None:
    run = _ppcdm("--version")
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"ppcdm {importlib.metadata.version('ppcdm')}"


def test_check_config_without_a_file_checks_the_shipped_rig() -> None:
    run = _ppcdm("check-config")
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"{default_rig_file()}: ok (rig)"
