"""Backends by name, imported lazily (as python-can's interface table).

The rig daemon never imports the simulator, and a simulated run never imports canopen. Each
entry names a factory ``f(rig, **kwargs) -> RigInterface``.
"""

from __future__ import annotations

import importlib

from hal.base import RigInterface
from hal.errors import HalBackendNotFoundError

BACKENDS: dict[str, tuple[str, str]] = {
    "sim-direct": ("sim_plant.backend", "DirectPlantBackend"),
    "can": ("hal.canopen.backend", "CanBackend"),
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


def create_backend(name: str, rig, **kwargs) -> RigInterface:
    """Build the backend *name* for *rig* through its ``from_rig`` factory."""
    return backend_class(name).from_rig(rig, **kwargs)
