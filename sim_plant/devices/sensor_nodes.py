"""The rig's emulated sensor nodes (inclinometer, load cells, ship motion, crane encoders).

A sensor node reports ``plant.sensors[name].latest()`` in the counts the bus file's scaling
gives each of its signals (``count = (SI - offset) / (SI per count)``, saturating to the mapped
object's data type), wherever the file maps them: which load-cell channel measures which cable,
say, is which channel's object carries ``tension_1``. A sensor whose newest sample is older than
its delay plus two sample periods (a ``dropout`` fault: the sensor produces nothing) is not
reported: its TPDO is left out, so the controller sees the data age instead of a frozen value.
"""

from __future__ import annotations

import math
import threading

from canopen.objectdictionary import ObjectDictionary

from hal.canopen.bus_layout import NodeLayout
from hal.canopen.profile import saturator
from sim_plant.devices.node import STALE_PERIODS, DeviceNode, Key
from sim_plant.plant import Plant
from sim_plant.sensors import Reading

DEG = math.pi / 180.0
# role -> the plant sensor it reports, and per signal: its position in the sensor's values and
# the SI value of one of the sensor's units (the plant's sensors give deg, deg/s, N and m)
SENSOR_SOURCE: dict[str, tuple[str, dict[str, tuple[int, float]]]] = {
    "inclinometer": ("swing_angle", {"theta_x": (0, DEG), "theta_y": (1, DEG)}),
    "load_cell": (
        "load_cell",
        {
            "tension_1": (0, 1.0),
            "tension_2": (1, 1.0),
            "tension_3": (2, 1.0),
            "lift_tension": (3, 1.0),
        },
    ),
    "ship_motion": (
        "ship_motion",
        {"roll": (0, DEG), "pitch": (1, DEG), "roll_rate": (2, DEG), "pitch_rate": (3, DEG)},
    ),
    "crane_encoder": ("crane_encoder", {"hoist": (0, 1.0), "slew": (1, DEG), "luff": (2, DEG)}),
}


class SensorNode(DeviceNode):
    """A sensor node: one plant sensor, its signals in the bus file's objects and units."""

    def __init__(
        self,
        layout: NodeLayout,
        plant: Plant,
        lock: threading.RLock,
        od: ObjectDictionary | None = None,
    ) -> None:
        if layout.role not in SENSOR_SOURCE:
            raise ValueError(f"{layout.label} is not a sensor node ({', '.join(SENSOR_SOURCE)})")
        self.sensor_name, signals = SENSOR_SOURCE[layout.role]
        self.sensor = plant.sensors[self.sensor_name]
        keys: list[Key] = []
        # per mapped value: (key, position in the sensor's values, SI per sensor unit,
        # counts per SI unit, SI offset, saturation)
        self._encode = []
        for signal, (position, si) in signals.items():
            entry = layout.signals[signal].entry
            key = (entry.index, entry.sub)
            keys.append(key)
            self._encode.append(
                (key, position, si, 1.0 / entry.scale, entry.offset, saturator(entry.code))
            )
        self._keys = tuple(keys)
        self.image_keys = frozenset(keys)
        self.stale_after_s = self.sensor.delay_s + STALE_PERIODS * self.sensor.period_s + 1e-9
        self._last_reading: Reading | None = None
        super().__init__(layout, plant, lock, od)
        self.stale = set(self._keys)

    def refresh(self) -> None:
        r = self.sensor.latest()
        if r is None or self.plant.t - r.t_sample_s > self.stale_after_s:
            self.stale = set(self._keys)
            return
        if r is self._last_reading:
            return
        self._last_reading = r
        image = self.image
        values = r.values
        ok = True
        for key, position, si, inverse, offset, sat in self._encode:
            v = values[position]
            if math.isfinite(v):
                image[key] = sat((v * si - offset) * inverse)
            else:
                ok = False
        self.stale = set() if ok else set(self._keys)
