"""The EDS files on disk are what ``hal.canopen.make_eds`` generates from the profile."""

from __future__ import annotations

import pytest
from canopen.objectdictionary import datatypes

from hal.canopen import make_eds
from hal.canopen import profile as p


@pytest.mark.parametrize("kind", make_eds.KINDS)
def test_file_on_disk_equals_generator(kind: str) -> None:
    on_disk = make_eds.eds_path(kind).read_text()
    assert on_disk == make_eds.eds_text(kind), (
        f"{kind}.eds is stale: run python -m hal.canopen.make_eds"
    )


def test_generator_is_reproducible() -> None:
    assert make_eds.eds_text("winch_drive") == make_eds.eds_text("winch_drive")


@pytest.mark.parametrize("node_id", p.ALL_IDS)
def test_pdo_defaults_match_profile(node_id: int) -> None:
    od = make_eds.load_node_od(node_id)
    for com, mapping, layouts in (
        (0x1400, 0x1600, make_eds.rpdo_layouts(node_id)),
        (0x1800, 0x1A00, make_eds.tpdo_layouts(node_id)),
    ):
        for k, layout in enumerate(layouts):
            rec = od[mapping + k]
            n = rec[0].default
            assert [rec[s].default for s in range(1, n + 1)] == layout.mapping_entries()
            assert od[com + k][1].default == layout.cob_id
            assert od[com + k][2].default == make_eds.transmission_type(node_id, layout)
            for (index, sub, bits), dtype in zip(
                layout.objects, make_eds.layout_data_types(layout), strict=True
            ):
                obj = od.get_variable(index, sub)
                assert obj.data_type == dtype
                assert len(obj) == bits
                assert obj.pdo_mappable
        # no PDO beyond the profile's
        assert com + len(layouts) not in od


def test_transmission_types() -> None:
    nid = p.DRIVE_IDS[1]
    od = make_eds.load_node_od(nid)
    assert od[0x1800][2].default == 1
    assert od[0x1801][2].default == p.POSITION_EVERY_N_SYNC
    assert od[0x1400][2].default == 1
    assert od[0x1401][2].default == 0xFF


@pytest.mark.parametrize("kind", make_eds.KINDS)
def test_communication_objects(kind: str) -> None:
    nid = p.DRIVE_IDS[0] if kind == "winch_drive" else None
    od = make_eds.load_od(kind, nid)
    key = "drive" if kind == "winch_drive" else kind
    assert od[0x1000].default == p.DEVICE_TYPE[key]
    assert od[0x1017].default == p.HEARTBEAT_PERIOD_MS
    assert od[0x1017].access_type == "rw"
    assert od[0x1001].data_type == datatypes.UNSIGNED8
    assert od[0x1018][0].default == 4


def test_drive_objects_types_and_access() -> None:
    od = make_eds.load_od("winch_drive", 3)
    expect = {
        p.CONTROLWORD: (datatypes.UNSIGNED16, "rww"),
        p.STATUSWORD: (datatypes.UNSIGNED16, "ro"),
        p.MODES_OF_OPERATION: (datatypes.INTEGER8, "rww"),
        p.MODES_DISPLAY: (datatypes.INTEGER8, "ro"),
        p.POSITION_ACTUAL: (datatypes.INTEGER32, "ro"),
        p.VELOCITY_ACTUAL: (datatypes.INTEGER32, "ro"),
        p.TARGET_TORQUE: (datatypes.INTEGER16, "rww"),
        p.TORQUE_ACTUAL: (datatypes.INTEGER16, "ro"),
        p.TARGET_VELOCITY: (datatypes.INTEGER32, "rww"),
        p.RATED_TORQUE: (datatypes.UNSIGNED32, "rw"),
        p.ERROR_CODE: (datatypes.UNSIGNED16, "ro"),
    }
    for index, (dtype, access) in expect.items():
        assert (od[index].data_type, od[index].access_type) == (dtype, access), hex(index)
    assert od[p.RATED_TORQUE].default == p.RATED_TORQUE_MNM
    assert od[0x1800][1].default == p.TPDO1_BASE + 3


def test_load_od_needs_a_drive_id() -> None:
    with pytest.raises(ValueError, match="node_id"):
        make_eds.load_od("winch_drive")
    with pytest.raises(ValueError, match="unknown device kind"):
        make_eds.load_od("toaster")
