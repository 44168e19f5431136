"""Backends by name, imported lazily (as python-can's interface table).

The rig daemon never imports the simulator, and a simulated run never imports canopen.
"""

from __future__ import annotations

import importlib

from hal.base import RigInterface
from hal.errors import HalBackendNotFoundError

BACKENDS: dict[str, tuple[str, str]] = {
    "sim-direct": ("sim_plant.backend", "DirectPlantBackend"),
}


def backend_class(name: str) -> type[RigInterface]:
    """The backend class registered as *name*.

    :raises HalBackendNotFoundError: unknown name (the message lists the known ones).
    """
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError:
        known = ", ".join(sorted(BACKENDS))
        raise HalBackendNotFoundError(f"no HAL backend {name!r}; known: {known}") from None
    module = importlib.import_module(module_name)
    return getattr(module, class_name)
