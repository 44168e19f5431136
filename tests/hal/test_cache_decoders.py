"""The cache's TPDO decoders, prepared from a compiled bus layout: SI values in SENSOR_ORDER,
plausibility per signal, a sensor node whose values come in two TPDOs, a drive TPDO in another
order than the scale rig's."""

from __future__ import annotations

import copy
import math
import struct
from pathlib import Path

import canopen
import pytest
from bus_files import scale_rig_bus, write_bus

from hal.canopen import profile as p
from hal.canopen.bus_layout import BusLayout, load_bus_layout
from hal.canopen.cache import BusCache
from ppcdm_ctrl.model.bus_schema import default_bus_file

DEG = math.pi / 180.0


def _cache(layout: BusLayout) -> tuple[BusCache, dict]:
    cache = BusCache(layout.with_rated_torques(dict.fromkeys((1, 2, 3), 9.0)))
    return cache, cache.handlers()


def test_scale_rig_sensor_values_are_si_in_sensor_order() -> None:
    cache, table = _cache(load_bus_layout(default_bus_file()))
    cache.sync_index = 7
    frames = {
        p.INCLINOMETER_TPDO: (1500, -2500),  # millidegrees
        p.LOAD_CELL_TPDO: (300, 310, 290, 3900),  # 0.05 N
        p.SHIP_MOTION_TPDO: (120, -80, 15, -7),  # 0.01 deg, 0.01 deg/s
        p.CRANE_ENCODER_TPDO: (10000, 1200, 6000),  # 0.1 mm, 0.01 deg
    }
    for lay, raw in frames.items():
        table[lay.cob_id](lay.cob_id, bytearray(lay.codec.pack(*raw)), 0.0)
    v = cache.sensor_values
    assert v[p.INCLINOMETER_ID] == pytest.approx((1.5 * DEG, -2.5 * DEG))
    assert v[p.LOAD_CELL_ID] == pytest.approx((15.0, 15.5, 14.5, 195.0))
    assert v[p.SHIP_MOTION_ID] == pytest.approx((1.2 * DEG, -0.8 * DEG, 0.15 * DEG, -0.07 * DEG))
    assert v[p.CRANE_ENCODER_ID] == pytest.approx((1.0, 12 * DEG, 60 * DEG))
    assert set(cache.sensor_sync.values()) == {7}


@pytest.mark.parametrize(
    ("layout", "raw"),
    [
        (p.INCLINOMETER_TPDO, (90_001, 0)),  # beyond 90 deg
        (p.LOAD_CELL_TPDO, (300, 310, -2000, 3900)),  # -100 N: a broken cell
        (p.SHIP_MOTION_TPDO, (0, 9001, 0, 0)),  # pitch beyond 90 deg
        (p.CRANE_ENCODER_TPDO, (0, 0, 0)),  # a hoist length of 0
    ],
)
def test_an_implausible_frame_is_dropped(layout, raw) -> None:
    cache, table = _cache(load_bus_layout(default_bus_file()))
    table[layout.cob_id](layout.cob_id, bytearray(layout.codec.pack(*raw)), 0.0)
    assert cache.implausible == 1 and cache.sensor_values == {}
    table[layout.cob_id](layout.cob_id, bytearray(3), 0.0)
    assert cache.malformed == 1


def test_a_sensor_node_in_two_tpdos(tmp_path: Path) -> None:
    """The crane encoder's hoist and luff in TPDO1, slew in TPDO2: the node's values are
    published once both arrived, in SENSOR_ORDER, timed by the older one."""
    data = scale_rig_bus()
    objs = data["nodes"]["crane-encoder"]["tpdos"][0]["objects"]
    slew = objs.pop(1)
    data["nodes"]["crane-encoder"]["tpdos"][0]["objects"] = [objs[1], objs[0]]  # luff, hoist
    data["nodes"]["crane-encoder"]["tpdos"].append({"number": 2, "objects": [slew]})
    eds = tmp_path / "crane2.eds"  # the crane encoder's EDS with a second TPDO
    od = canopen.import_od(data["nodes"]["crane-encoder"]["eds"], 13)
    for base in (0x1800, 0x1A00):
        record = copy.deepcopy(od[base])
        record.index = base + 1
        for var in record.values():
            var.index = base + 1
        od.add_object(record)
    od[0x1801][1].default_raw = "$NODEID+0x280"
    od[0x1A01][0].default = 1
    canopen.export_od(od, str(eds))
    data["nodes"]["crane-encoder"]["eds"] = str(eds)
    layout = load_bus_layout(write_bus(tmp_path / "bus.yaml", data))
    node = layout.role("crane_encoder")
    assert [pdo.signals for pdo in node.tpdos] == [("luff", "hoist"), ("slew",)]
    cache, table = _cache(layout)
    one, two = node.tpdos
    cache.sync_index = 4
    table[one.cob_id](one.cob_id, bytearray(one.codec.pack(6000, 10000)), 0.0)
    assert p.CRANE_ENCODER_ID not in cache.sensor_values  # slew not yet heard
    cache.sync_index = 5
    table[two.cob_id](two.cob_id, bytearray(two.codec.pack(1200)), 0.0)
    assert cache.sensor_values[p.CRANE_ENCODER_ID] == pytest.approx((1.0, 12 * DEG, 60 * DEG))
    assert cache.sensor_sync[p.CRANE_ENCODER_ID] == 4  # the older of the two


def test_a_drive_tpdo_in_another_order(tmp_path: Path) -> None:
    data = scale_rig_bus()
    tpdo1 = data["nodes"]["winch-1"]["tpdos"][0]
    tpdo1["objects"] = [tpdo1["objects"][i] for i in (2, 0, 1)]  # velocity, statusword, torque
    tpdo1["mapping"] = "write"
    cache, table = _cache(load_bus_layout(write_bus(tmp_path / "bus.yaml", data)))
    cache.sync_index = 9
    table[0x181](0x181, bytearray(struct.pack("<iHh", -1500, 0x27, 500)), 0.0)
    slot = cache.drives[1]
    assert (slot.statusword, slot.status_sync) == (0x27, 9)
    assert slot.velocity_rad_s == pytest.approx(-1.5)
    assert slot.torque_n_m == pytest.approx(4.5)
    assert slot.position_sync == -1  # position is in TPDO2
