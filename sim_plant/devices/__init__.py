"""The software rig's devices on a CANopen bus (hardware-in-the-loop without hardware).

Three CiA 402 winch drives and four sensor nodes, each a canopen ``LocalNode`` with the EDS of
``config/bus/eds/``, around one :class:`~sim_plant.plant.Plant`; see
:mod:`sim_plant.devices.emulated_rig`. ``ppcdm plant`` runs them: :mod:`sim_plant.devices.cli`.

The names below are imported on first use, so ``import sim_plant.devices.cli`` (for the command
line's parser) does not load the physics.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sim_plant.devices.drive import DriveNode, cia402_next, statusword
    from sim_plant.devices.emulated_rig import EmulatedRig
    from sim_plant.devices.node import DeviceNode
    from sim_plant.devices.sensor_nodes import SensorNode

_WHERE = {
    "DriveNode": "drive",
    "cia402_next": "drive",
    "statusword": "drive",
    "EmulatedRig": "emulated_rig",
    "DeviceNode": "node",
    "SensorNode": "sensor_nodes",
}
__all__ = ["DeviceNode", "DriveNode", "EmulatedRig", "SensorNode", "cia402_next", "statusword"]


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"sim_plant.devices.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
