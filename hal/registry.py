"""Backends by name, imported lazily (as python-can's interface table).

The rig daemon never imports the simulator, and a simulated run never imports canopen. Each
entry names a factory ``f(rig, **kwargs) -> RigInterface``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, Protocol

from hal.base import RigInterface
from hal.errors import HalBackendNotFoundError

if TYPE_CHECKING:
    from ppcdm_ctrl.model.params import Rig

BACKENDS: dict[str, tuple[str, str]] = {
    "sim-direct": ("sim_plant.backend", "DirectPlantBackend"),
    "can": ("hal.canopen.backend", "CanBackend"),
}


class RegisteredBackend(Protocol):
    """What a class named in :data:`BACKENDS` provides: its factory from the rig's config
    (each backend takes its own keyword arguments: a scenario, a bus)."""

    def from_rig(self, rig: Rig, /, *args: Any, **kwargs: Any) -> RigInterface: ...


def backend_class(name: str) -> type[RigInterface]:
    """The backend class registered as *name*.

    :raises HalBackendNotFoundError: unknown name (the message lists the known ones).
    """
    cls: type[RigInterface] = _import(name)
    return cls


def _import(name: str) -> Any:
    """The class registered as *name*, imported now: typed by the caller (a class object, and
    a :class:`RegisteredBackend`)."""
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError:
        known = ", ".join(sorted(BACKENDS))
        raise HalBackendNotFoundError(f"no HAL backend {name!r}; known: {known}") from None
    module = importlib.import_module(module_name)
    return getattr(module, class_name)


def create_backend(name: str, rig: Rig, **kwargs: Any) -> RigInterface:
    """Build the backend *name* for *rig* through its ``from_rig`` factory."""
    factory: RegisteredBackend = _import(name)
    return factory.from_rig(rig, **kwargs)
