"""A winch drive's RPDOs, prepared from the compiled bus layout so the tick packs them from a
``DriveCommand`` with no lookups: per RPDO its prepared ``can.Message``, ``struct.Struct`` and
which command value goes where; the SI -> count factors of target torque and velocity and the
saturating rounding of their data types.

RPDOs that carry only the mode of operation are sent when the mode changes; every other RPDO of
the drive (controlword, targets, and the mode if it rides along) every tick.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from operator import itemgetter

import can

from hal.canopen import profile as p
from hal.canopen.bus_layout import NodeLayout

# positions in DriveOutput.values
CONTROLWORD, TARGET_TORQUE, TARGET_VELOCITY, MODE = 0, 1, 2, 3
_SOURCE = {
    "controlword": CONTROLWORD,
    "target_torque": TARGET_TORQUE,
    "target_velocity": TARGET_VELOCITY,
    "mode": MODE,
}
Getter = Callable[[list], tuple]


_DIRECT = ("controlword", "target_torque", "target_velocity")


def _getter(order: tuple[int, ...]) -> Getter:
    if len(order) == 1:
        i = order[0]
        return lambda values: (values[i],)
    return itemgetter(*order)


class DriveOutput:
    """One drive's RPDOs, ready for the tick (see the module docstring).

    :param drum_radius_m: turns the command's cable speed into the drum speed.
    """

    __slots__ = (
        "cyclic",
        "direct",
        "mode_sent",
        "on_change",
        "sat_torque",
        "sat_velocity",
        "torque_inv",
        "torque_offset",
        "values",
        "velocity_inv",
        "velocity_offset",
    )

    def __init__(self, node: NodeLayout, drum_radius_m: float) -> None:
        self.values: list[float | int] = [0, 0, 0, 0]
        self.mode_sent = -1
        self.cyclic: list[tuple[can.Message, struct.Struct, Getter]] = []
        self.on_change: list[tuple[can.Message, struct.Struct, Getter]] = []
        for pdo in node.rpdos:
            msg = can.Message(
                arbitration_id=pdo.cob_id, data=bytearray(pdo.length), is_extended_id=False
            )
            entry = (msg, pdo.codec, _getter(tuple(_SOURCE[s] for s in pdo.signals)))
            (self.on_change if pdo.signals == ("mode",) else self.cyclic).append(entry)
        # the common layout, packed without the generic getter: one cyclic RPDO carrying
        # controlword, target torque and target velocity in this order
        cyclic = [pdo for pdo in node.rpdos if pdo.signals != ("mode",)]
        one = len(cyclic) == 1 and cyclic[0].signals == _DIRECT
        self.direct: tuple[can.Message, struct.Struct] | None = (
            (self.cyclic[0][0], self.cyclic[0][1]) if one else None
        )
        self.sat_torque = p.saturator(node.signals["target_torque"].entry.code)
        vel = node.signals.get("target_velocity")
        self.sat_velocity = p.saturator(vel.entry.code) if vel is not None else p.saturator("i")
        self.set_scales(node, drum_radius_m)

    def set_scales(self, node: NodeLayout, drum_radius_m: float) -> None:
        """Take the node's scales (e.g. once its rated torque was read)."""
        tq = node.signals["target_torque"]
        self.torque_inv = 1.0 / tq.scale
        self.torque_offset = tq.offset
        vel = node.signals.get("target_velocity")
        # cable m/s -> drum rad/s -> counts; no velocity object: the value is never sent
        self.velocity_inv = 1.0 / (drum_radius_m * vel.scale) if vel is not None else 0.0
        self.velocity_offset = vel.offset / vel.scale if vel is not None else 0.0
