"""The wheel, installed (``-m slow``): built from a copy of the sources (``pip wheel
--no-deps``), installed (not editable) in a temporary venv outside the checkout, and run there
from a directory outside the checkout: ``ppcdm --version``, ``ppcdm check-config`` (the default
rig, which must come from the package), ``ppcdm sim table4-5deg --duration 2`` (a standard
scenario by name, from the package).

The dependencies: the wheel goes in with ``--no-deps``, and the venv sees this test's own
venv's site-packages on a bare path line of a ``.pth`` file. A bare line is put on ``sys.path``
without the ``.pth`` files in that directory being run, so the checkout's editable hook
(``__editable__.ppcdm-*.pth``) is not, and ``ppcdm_ctrl``, ``hal`` and ``sim_plant`` can only
come from the wheel (checked). This keeps the test at one wheel build and no downloads; that
the core's declared dependencies resolve on their own is ``.ci/lean_install.sh``'s job.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "ppcdm_ctrl", "hal", "sim_plant", "config")


def _run(cmd: list[str], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    run = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 0, f"{' '.join(cmd)}: rc {run.returncode}\n{run.stdout}\n{run.stderr}"
    return run


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A venv outside the checkout with the wheel installed; its directory."""
    work = tmp_path_factory.mktemp("wheel")
    assert REPO not in work.parents
    src = work / "src"  # a copy: the build's build/ and *.egg-info stay out of the checkout
    src.mkdir()
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(REPO / name, src / name)
    py = sys.executable
    _run(
        [py, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(work / "dist"), str(src)], work
    )
    (wheel,) = (work / "dist").glob("ppcdm-*.whl")
    _run([py, "-m", "venv", str(work / "venv")], work)
    vpy = work / "venv/bin/python"
    _run([str(vpy), "-m", "pip", "install", "--no-deps", "--quiet", str(wheel)], work)
    site = _run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], work)
    purelib = Path(site.stdout.strip())
    (purelib / "zz-ppcdm-test-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return work / "venv"


def test_the_packages_and_config_come_from_the_wheel(venv: Path) -> None:
    code = (
        "import json, hal, sim_plant, ppcdm_ctrl\n"
        "from ppcdm_ctrl.model.shipped import config_dir\n"
        "print(json.dumps([hal.__file__, sim_plant.__file__, ppcdm_ctrl.__file__,"
        " str(config_dir())]))\n"
    )
    run = _run([str(venv / "bin/python"), "-c", code], venv.parent)
    *modules, config = (Path(p) for p in json.loads(run.stdout))
    for module in modules:
        assert venv in module.parents, module
    assert config.name == "_config" and venv in config.parents, config
    shipped = sorted(p.relative_to(config).as_posix() for p in config.rglob("*") if p.is_file())
    in_repo = sorted(
        p.relative_to(REPO / "config").as_posix()
        for p in (REPO / "config").rglob("*")
        if p.is_file()
    )
    assert shipped == in_repo


def test_version(venv: Path) -> None:
    run = _run([str(venv / "bin/ppcdm"), "--version"], venv.parent)
    version = (REPO / "pyproject.toml").read_text().split('version = "', 1)[1].split('"', 1)[0]
    assert run.stdout.strip() == f"ppcdm {version}"


def test_check_config_of_the_shipped_rig(venv: Path) -> None:
    run = _run([str(venv / "bin/ppcdm"), "check-config"], venv.parent)
    path = run.stdout.strip().removesuffix(": ok (rig)")
    assert path != run.stdout.strip(), run.stdout
    assert venv in Path(path).parents, path


def test_sim_of_a_standard_scenario(venv: Path) -> None:
    run = _run(
        [str(venv / "bin/ppcdm"), "sim", "table4-5deg", "--duration", "2", "--json"],
        venv.parent,
    )
    doc = json.loads(run.stdout)
    assert doc["metrics"]["duration_s"] == pytest.approx(2.0), run.stdout
