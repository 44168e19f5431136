"""A command that needs an extra this install lacks ends with one line naming the extra, exit 1.

The missing module is simulated in a fresh interpreter by ``sys.modules[name] = None`` (its
import then raises ModuleNotFoundError, as in an install without that extra)."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from ppcdm_ctrl.cli.extras import EXTRAS, extra_for, missing_extra_line

REPO = Path(__file__).resolve().parents[3]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())

RUN_WITHOUT = """\
import sys
for name in sys.argv[1].split(","):
    sys.modules[name] = None
from ppcdm_ctrl.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


def run_without(modules: str, *argv: str, cwd: Path) -> subprocess.CompletedProcess:
    """``ppcdm ARGV...`` in a fresh interpreter where *modules* (comma-separated) are missing."""
    return subprocess.run(
        [sys.executable, "-c", RUN_WITHOUT, modules, *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("missing", "argv", "line"),
    [
        (
            "numba",
            ["sim", "table4-5deg", "--duration", "1"],
            "ppcdm sim: needs the simulator (numba is not installed): pip install 'ppcdm[sim]'",
        ),
        (
            "numba",
            ["plant", "--scenario", "table4-5deg", "--bus", "virtual"],
            "ppcdm plant: needs the simulator (numba is not installed): pip install 'ppcdm[sim]'",
        ),
        (
            "numba",
            ["run", "--config", str(REPO / "config" / "demo.yaml")],
            "ppcdm run: needs the simulator (numba is not installed): pip install 'ppcdm[sim]'",
        ),
        (
            "distributed,dask",
            ["tune", str(REPO / "config" / "sweeps" / "hold-gains.yaml"), "--out", "sweep"],
            "ppcdm tune: needs the sweep tools (distributed is not installed): "
            "pip install 'ppcdm[tune]'",
        ),
        (
            "distributed,dask",
            ["operability", "--hs", "1", "--tp", "7", "--out", "op"],
            "ppcdm operability: needs the sweep tools (distributed is not installed): "
            "pip install 'ppcdm[tune]'",
        ),
        (
            "matplotlib",
            ["report", "no-such-run.csv", "--out", "rep"],
            "ppcdm report: needs the report tools (matplotlib is not installed): "
            "pip install 'ppcdm[report]'",
        ),
    ],
    ids=["sim", "plant", "run-demo", "tune", "operability", "report"],
)
def test_a_missing_extra_ends_with_one_line_naming_it(tmp_path, missing, argv, line):
    r = run_without(missing, *argv, cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines() == [line], r.stderr
    assert "Traceback" not in r.stderr


def test_the_rig_commands_need_no_extra(tmp_path):
    """check-config of a rig file and of a scenario, without any extra's module."""
    heavy = "numba,llvmlite,tqdm,dask,distributed,matplotlib,jinja2,scipy,filterpy"
    files = [REPO / "config" / "rig.yaml", REPO / "config" / "scenarios" / "table4-5deg.yaml"]
    r = run_without(heavy, "check-config", *map(str, files), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count(": ok (") == 2, r.stdout


def test_a_missing_core_module_is_not_blamed_on_an_extra(tmp_path):
    """A module of no extra (here canopen, a core dependency) is a broken install: the
    traceback stays, it is not turned into an extras line."""
    r = run_without("canopen", "run", "--config", str(REPO / "config" / "demo.yaml"), cwd=tmp_path)
    assert r.returncode != 0
    assert "ModuleNotFoundError" in r.stderr
    assert "pip install 'ppcdm[" not in r.stderr


def test_the_command_s_own_extra_is_named_when_it_brings_the_module():
    assert extra_for("tune", "numba") == "tune"  # ppcdm[tune] brings the simulator too
    assert extra_for("report", "numba") == "sim"  # report's extra does not: name the one that does
    assert extra_for("sim", "matplotlib") == "report"
    assert extra_for("sim", "canopen") is None


def test_a_submodule_counts_as_its_package():
    exc = ModuleNotFoundError("No module named 'matplotlib.figure'", name="matplotlib.figure")
    assert missing_extra_line("report", exc) == (
        "ppcdm report: needs the report tools (matplotlib is not installed): "
        "pip install 'ppcdm[report]'"
    )


def _extra_distributions(extra: str) -> set[str]:
    """The distributions pyproject.toml's *extra* names, its ``ppcdm[...]`` ones resolved."""
    names: set[str] = set()
    for req in PYPROJECT["project"]["optional-dependencies"][extra]:
        name, _, rest = re.match(r"([A-Za-z0-9_.-]+)(\[([^\]]*)\])?", req).group(1, 2, 3)
        if name == "ppcdm":
            for sub in rest.split(","):
                names |= _extra_distributions(sub.strip())
        else:
            names.add(name.lower())
    return names


def _requirements(dist: str) -> set[str]:
    reqs = importlib.metadata.requires(dist) or []
    return {re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower() for r in reqs if "extra ==" not in r}


@pytest.mark.parametrize("extra", sorted(EXTRAS))
def test_each_module_the_table_names_comes_with_that_extra(extra):
    """EXTRAS (what the line names) agrees with pyproject.toml: each module is installed by a
    distribution the extra names, or by one of theirs."""
    named = _extra_distributions(extra)
    if extra == "tune":
        named.add("distributed")  # dask[distributed]
    brought = named | {r for d in named for r in _requirements(d)}
    owners = importlib.metadata.packages_distributions()
    for module in EXTRAS[extra][1]:
        dists = {d.lower() for d in owners.get(module, [])}
        assert dists & brought, f"{module} ({dists}) does not come with ppcdm[{extra}]"


def test_the_core_dependencies_are_no_extra_s():
    core = {
        re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower()
        for r in PYPROJECT["project"]["dependencies"]
    }
    for extra in ("sim", "tune", "report"):
        assert not core & _extra_distributions(extra), extra
    assert {"numba", "dask", "matplotlib", "scipy", "filterpy", "tqdm"}.isdisjoint(core)
