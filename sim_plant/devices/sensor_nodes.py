"""The rig's four emulated sensor nodes (inclinometer, load cells, ship motion, crane encoders).

Sensor nodes report ``plant.sensors[name].latest()`` in the profile's units, saturating. A sensor
whose newest sample is older than its delay plus two sample periods (a ``dropout`` fault: the
sensor produces nothing) is not reported: its TPDO is left out, so the controller sees the
data age instead of a frozen value.
"""

from __future__ import annotations

import math
import threading

from canopen.objectdictionary import ObjectDictionary

from hal.canopen import profile as p
from sim_plant.devices.node import STALE_PERIODS, DeviceNode, saturator
from sim_plant.plant import Plant
from sim_plant.sensors import Reading

SENSOR_SOURCE = {  # node id -> the plant sensor it reports (values in the layout's order)
    p.INCLINOMETER_ID: "swing_angle",
    p.LOAD_CELL_ID: "load_cell",
    p.SHIP_MOTION_ID: "ship_motion",
    p.CRANE_ENCODER_ID: "crane_encoder",
}
SENSOR_SCALE = {  # physical unit per count of each mapped value (deg, N, m, deg/s)
    p.INCLINOMETER_ID: (p.ANGLE_SCALE_DEG, p.ANGLE_SCALE_DEG),
    p.LOAD_CELL_ID: (p.LOAD_SCALE_N,) * 4,
    p.SHIP_MOTION_ID: (p.SHIP_SCALE_DEG,) * 4,
    p.CRANE_ENCODER_ID: (p.HOIST_SCALE_M, p.CRANE_ANGLE_SCALE_DEG, p.CRANE_ANGLE_SCALE_DEG),
}


class SensorNode(DeviceNode):
    """A sensor node: one plant sensor, one synchronous TPDO in the profile's units."""

    def __init__(
        self,
        node_id: int,
        plant: Plant,
        lock: threading.RLock,
        od: ObjectDictionary | None = None,
    ) -> None:
        if node_id not in SENSOR_SOURCE:
            raise ValueError(f"node {node_id} is not a sensor node ({tuple(SENSOR_SOURCE)})")
        layout = p.SENSOR_TPDOS[node_id]
        self.image_keys = frozenset((i, s) for i, s, _ in layout.objects)
        self.sensor_name = SENSOR_SOURCE[node_id]
        self.sensor = plant.sensors[self.sensor_name]
        self._keys = tuple((i, s) for i, s, _ in layout.objects)
        self._scales = SENSOR_SCALE[node_id]
        self._saturate = tuple(saturator(b) for *_, b in layout.objects)
        self.stale_after_s = self.sensor.delay_s + STALE_PERIODS * self.sensor.period_s + 1e-9
        self._last_reading: Reading | None = None
        super().__init__(node_id, plant, lock, od)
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
        ok = True
        for key, v, scale, sat in zip(
            self._keys, r.values, self._scales, self._saturate, strict=True
        ):
            if math.isfinite(v):
                image[key] = sat(v / scale)
            else:
                ok = False
        self.stale = set() if ok else set(self._keys)
