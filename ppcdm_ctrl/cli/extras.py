"""Which optional part of the install (``pip install 'ppcdm[EXTRA]'``) a command is missing.

The rig computer installs the core only (the daemon, the HAL, recording, replay); the simulator,
the sweep tools and the report tools are extras (``pyproject.toml``). A command that imports a
module of a missing extra ends with one line naming the extra, not a traceback:

    ppcdm sim: needs the simulator (numba is not installed): pip install 'ppcdm[sim]'
"""

from __future__ import annotations

#: extra -> (what it brings, in words; the top-level modules it installs)
EXTRAS: dict[str, tuple[str, tuple[str, ...]]] = {
    "sim": ("the simulator", ("numba", "llvmlite", "tqdm")),
    "report": ("the report tools", ("matplotlib", "jinja2")),
    "view": ("the live view's web server", ("aiohttp",)),
    "foxglove": ("foxglove-sdk (the Foxglove server and MCAP export)", ("foxglove",)),
    "tune": (
        "the sweep tools",
        ("dask", "distributed", "matplotlib", "numba", "llvmlite", "tqdm"),
    ),
}
#: the extra a command is for, named first when it brings the missing module
COMMAND_EXTRA = {
    "sim": "sim",
    "plant": "sim",
    "run": "sim",  # with a plant section: the demo's emulated rig
    "check-config": "sim",  # a scenario file
    "tune": "tune",
    "operability": "tune",
    "report": "report",
    "view": "view",
    "export": "foxglove",
}


def extra_for(command: str, module: str) -> str | None:
    """The extra that brings top-level *module* for *command*: the command's own extra if it
    does, else the first that does; None when no extra brings it (not an optional module)."""
    own = COMMAND_EXTRA.get(command)
    if own is not None and module in EXTRAS[own][1]:
        return own
    return next((name for name, (_, mods) in EXTRAS.items() if module in mods), None)


def missing_extra_line(command: str, exc: ModuleNotFoundError) -> str | None:
    """The one line for *exc* raised while running *command*, or None when the missing module
    belongs to no extra (a broken install or a bug: the caller re-raises)."""
    module = (exc.name or "").partition(".")[0]
    extra = extra_for(command, module)
    if extra is None:
        return None
    what = EXTRAS[extra][0]
    return f"ppcdm {command}: needs {what} ({module} is not installed): " + install_hint(extra)


def install_hint(extra: str) -> str:
    """The command that installs *extra*."""
    return f"pip install 'ppcdm[{extra}]'"
