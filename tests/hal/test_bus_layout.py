"""Bus files compiled against their EDS files (``hal.canopen.bus_layout``): the shipped scale
rig compiles to exactly what ``hal.canopen.profile`` says, every object is checked in its EDS
(present, PDO-mappable, readable / writable, the PDO at most 8 bytes), and real vendor files
(``../shared/eds/``) load and can be referenced."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from bus_files import SCALE_RIG_BUS, scale_rig_bus, shared_eds_dir, write_bus

from hal.canopen import make_eds
from hal.canopen import profile as p
from hal.canopen.bus_layout import (
    BusLayout,
    compile_bus,
    load_bus_layout,
    load_od,
    rig_bus_problems,
)
from ppcdm_ctrl.model.bus_schema import load_bus_file
from ppcdm_ctrl.model.config_loader import ConfigError, load_model
from ppcdm_ctrl.model.params import Rig

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def scale_rig() -> BusLayout:
    return load_bus_layout(SCALE_RIG_BUS)


def _problems(tmp_path: Path, data: dict) -> str:
    path = write_bus(tmp_path / "bus.yaml", data)
    with pytest.raises(ConfigError) as err:
        compile_bus(load_bus_file(path), path)
    text = str(err.value)
    assert all(line.startswith(f"{path}: ") for line in text.splitlines()), text
    return text


# --- the scale rig is profile.py ----------------------------------------------------------------
def test_scale_rig_drives_are_the_profile(scale_rig: BusLayout) -> None:
    assert [d.node_id for d in scale_rig.drives] == list(p.DRIVE_IDS)
    assert scale_rig.master_node_id == p.MASTER_NODE_ID
    assert scale_rig.sync_cob_id == p.SYNC_COB_ID
    for nid, drive in zip(p.DRIVE_IDS, scale_rig.drives, strict=True):
        expect = {
            "tpdo1": p.drive_tpdo1(nid),
            "tpdo2": p.drive_tpdo2(nid),
            "rpdo1": p.drive_rpdo1(nid),
            "rpdo2": p.drive_rpdo2(nid),
        }
        assert {pdo.name for pdo in drive.pdos} == set(expect)
        for pdo in drive.pdos:
            want = expect[pdo.name]
            assert pdo.cob_id == want.cob_id
            assert list(pdo.mapping_entries()) == want.mapping_entries()
            assert pdo.codec.format == want.fmt
            assert pdo.transmission == make_eds.transmission_type(nid, want)
            assert not pdo.write_mapping
        assert drive.profile == p.DEVICE_TYPE["drive"] & 0xFFFF
        od = make_eds.load_node_od(nid)
        assert drive.identity.vendor_id == od[0x1018][1].default
        assert drive.identity.product_code == od[0x1018][2].default
        assert drive.identity.revision == od[0x1018][3].default
        assert drive.rated_torque_from_device
        assert drive.deadline_rpdo is not None and drive.deadline_rpdo.number == 1
        fs = drive.failsafe
        assert fs is not None
        assert (fs.abort_connection_option, fs.quick_stop_option) == (
            p.ABORT_QUICK_STOP,
            p.QUICK_STOP_RAMP_THEN_DISABLED,
        )


def test_scale_rig_drive_scales_are_the_profile(scale_rig: BusLayout) -> None:
    drive = scale_rig.drives[0]
    assert math.isnan(drive.signals["torque"].scale)  # until 0x6076 is read
    rated = scale_rig.with_rated_torques({1: p.RATED_TORQUE_MNM / 1000.0}).drives[0]
    assert rated.signals["torque"].scale == pytest.approx(p.TORQUE_SCALE_N_M)
    assert rated.signals["target_torque"].scale == pytest.approx(p.TORQUE_SCALE_N_M)
    assert rated.signals["velocity"].scale == pytest.approx(p.VELOCITY_SCALE_RAD_S)
    assert rated.signals["target_velocity"].scale == pytest.approx(p.VELOCITY_SCALE_RAD_S)
    assert rated.signals["position"].scale == pytest.approx(2 * math.pi / p.ENCODER_COUNTS_PER_REV)
    assert rated.signals["statusword"].scale == 1.0
    # the layout's own tuple of scales follows, and other drives are untouched
    tpdo1 = rated.signals["torque"].pdo
    assert tpdo1.scales[1] == pytest.approx(p.TORQUE_SCALE_N_M)
    assert math.isnan(scale_rig.with_rated_torques({1: 9.0}).drives[1].signals["torque"].scale)
    with pytest.raises(ValueError, match=r"rated torque 0\.0 N m"):
        scale_rig.with_rated_torques({2: 0.0})


def test_scale_rig_sensors_are_the_profile(scale_rig: BusLayout) -> None:
    expect = {
        "inclinometer": (p.INCLINOMETER_TPDO, [p.ANGLE_SCALE_DEG * DEG] * 2),
        "load_cell": (p.LOAD_CELL_TPDO, [p.LOAD_SCALE_N] * 4),
        "ship_motion": (p.SHIP_MOTION_TPDO, [p.SHIP_SCALE_DEG * DEG] * 4),
        "crane_encoder": (
            p.CRANE_ENCODER_TPDO,
            [p.HOIST_SCALE_M, p.CRANE_ANGLE_SCALE_DEG * DEG, p.CRANE_ANGLE_SCALE_DEG * DEG],
        ),
    }
    sensors = scale_rig.sensors
    assert set(sensors) == set(expect)
    for role, (layout, scales) in expect.items():
        node = sensors[role]
        assert node.node_id in p.SENSOR_IDS and p.SENSOR_TPDOS[node.node_id] is layout
        (tpdo,) = node.tpdos
        assert not node.rpdos and node.failsafe is None
        assert (tpdo.cob_id, tpdo.codec.format) == (layout.cob_id, layout.fmt)
        assert list(tpdo.mapping_entries()) == layout.mapping_entries()
        assert tpdo.scales == pytest.approx(scales)
        assert tpdo.offsets == (0.0,) * len(scales)
        assert node.profile == p.DEVICE_TYPE[role] & 0xFFFF
    load = sensors["load_cell"]
    assert [load.signals[s].position for s in ("tension_1", "tension_2", "tension_3")] == [0, 1, 2]
    assert load.signals["lift_tension"].position == 3


# --- objects checked in the EDS -----------------------------------------------------------------
def test_an_object_the_eds_lacks_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["inclinometer"]["tpdos"][0]["objects"][1]["index"] = 0x6030
    text = _problems(tmp_path, data)
    assert (
        "nodes.inclinometer.tpdos[0].objects[1].index: object 0x6030:0 (theta_y) is not in "
        "inclinometer.eds" in text
    )


def test_an_object_not_pdo_mappable_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-1"]["tpdos"][0]["objects"][1]["index"] = p.RATED_TORQUE
    text = _problems(tmp_path, data)
    assert (
        "nodes.winch-1.tpdos[0].objects[1].index: object 0x6076:0 (Motor rated torque) is not "
        "PDO-mappable in winch_drive.eds" in text
    )


def test_an_rpdo_object_must_be_writable(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-2"]["rpdos"][0]["objects"][1]["index"] = p.TORQUE_ACTUAL
    text = _problems(tmp_path, data)
    assert "nodes.winch-2.rpdos[0].objects[1].index: object 0x6077:0" in text
    assert "is ro in winch_drive.eds; a RPDO needs it writable" in text


def test_a_pdo_over_8_bytes_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    node = data["nodes"]["winch-3"]
    node["tpdos"][0]["objects"].append(node["tpdos"][1]["objects"][0])  # 16 + 16 + 32 + 32 bits
    del node["tpdos"][1]
    text = _problems(tmp_path, data)
    assert (
        "nodes.winch-3.tpdos[0].objects: 96 bits (statusword 16, torque 16, velocity 32, "
        "position 32) do not fit a PDO: at most 64 bits (8 bytes)" in text
    )


def test_a_pdo_the_device_lacks_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["ship-motion"]["tpdos"][0]["number"] = 3
    text = _problems(tmp_path, data)
    assert "nodes.ship-motion.tpdos[0].number: value 3 is not allowed: ship_motion.eds has no " in (
        text
    )


def test_writing_a_fixed_mapping_is_refused(tmp_path: Path) -> None:
    eds = (make_eds.EDS_DIR / "crane_encoder.eds").read_text()
    head, sep, tail = eds.partition("[1A00sub1]")
    fixed = tmp_path / "crane_fixed.eds"
    fixed.write_text(head + sep + tail.replace("AccessType=rw", "AccessType=ro", 1))
    data = scale_rig_bus()
    node = data["nodes"]["crane-encoder"]
    node["eds"] = str(fixed)
    node["tpdos"][0]["mapping"] = "write"
    text = _problems(tmp_path, data)
    assert (
        "nodes.crane-encoder.tpdos[0].mapping: value 'write' is not allowed: crane_fixed.eds "
        "gives 0x1A00:1 as missing or read-only (a fixed mapping): use 'check'" in text
    )
    node["tpdos"][0]["mapping"] = "check"
    layout = compile_bus(load_bus_file(write_bus(tmp_path / "ok.yaml", data)), tmp_path / "ok")
    assert not layout.role("crane_encoder").tpdos[0].write_mapping


def test_the_profile_is_checked_against_the_eds(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["crane-encoder"]["profile"] = 402
    text = _problems(tmp_path, data)
    assert (
        "nodes.crane-encoder.profile: value 402 (0x0192) is not what crane_encoder.eds says: its "
        "device type 0x1000 is 0x00000196, profile 406" in text
    )


def test_sdo_writes_are_checked(tmp_path: Path) -> None:
    data = scale_rig_bus()
    node = data["nodes"]["winch-1"]
    node["heartbeat_ms"] = 50
    node["sdo"] = [
        {"index": 0x2000, "value": 1},
        {"index": 0x1018, "sub": 1, "value": 5},
        {"index": p.MODES_OF_OPERATION, "value": 300},
        {"index": p.ABORT_CONNECTION_OPTION, "value": 1},
        {"index": p.QUICK_STOP_DECELERATION, "value": 5000},
        {"index": p.RATED_TORQUE, "value": 9500, "name": "rated torque"},
    ]
    text = _problems(tmp_path, data)
    assert "nodes.winch-1.sdo[0]: object 0x2000:0 is not in winch_drive.eds" in text
    assert "nodes.winch-1.sdo[1]: object 0x1018:1 (Vendor-ID) is ro in winch_drive.eds" in text
    assert (
        "nodes.winch-1.sdo[2].value: value 300 is not allowed: 0x6060:0 (Modes of operation) "
        "holds -128..127" in text
    )
    assert (
        "nodes.winch-1.sdo[3]: object 0x6007:0 is written by the drive fail-safe set-up "
        "(failsafe.abort_connection_option sets it): not allowed here" in text
    )
    assert "nodes.winch-1.sdo[4]: object 0x6085:0 is written by the drive fail-safe" in text
    assert "sdo[5]" not in text
    node["sdo"] = node["sdo"][5:]
    layout = compile_bus(load_bus_file(write_bus(tmp_path / "ok.yaml", data)), tmp_path / "x")
    writes = layout.drives[0].sdo_writes
    assert [(w.index, w.sub, w.value, w.name) for w in writes] == [
        (0x1017, 0, 50, "producer heartbeat"),
        (p.RATED_TORQUE, 0, 9500, "rated torque"),
    ]


def test_rated_torque_from_a_device_without_0x6076_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-1"]["eds"] = str(make_eds.EDS_DIR / "ship_motion.eds")
    text = _problems(tmp_path, data)
    assert "nodes.winch-1: rated_torque_n_m: from_device needs 0x6076" in text
    assert "object 0x6041:0 (statusword) is not in ship_motion.eds" in text


def test_a_missing_or_broken_eds_is_named(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["inclinometer"]["eds"] = "nowhere.eds"
    broken = tmp_path / "broken.eds"
    broken.write_text("[1000\nthis is not an EDS\n")
    data["nodes"]["load-cells"]["eds"] = str(broken)
    text = _problems(tmp_path, data)
    assert f"nodes.inclinometer.eds: value 'nowhere.eds' is not allowed: {tmp_path}" in text
    assert "nowhere.eds: no such file" in text
    assert "nodes.load-cells.eds" in text and "canopen cannot read it as EDS/DCF" in text


def test_eds_paths_are_relative_to_the_bus_file(tmp_path: Path) -> None:
    data = scale_rig_bus()
    (tmp_path / "eds").mkdir()
    for node in data["nodes"].values():
        src = Path(node["eds"])
        (tmp_path / "eds" / src.name).write_text(src.read_text())
        node["eds"] = f"eds/{src.name}"
    path = write_bus(tmp_path / "rel.yaml", data)
    layout = load_bus_layout(path)
    assert {n.eds_path.parent for n in layout.nodes} == {(tmp_path / "eds").resolve()}


# --- the rig file's bus -------------------------------------------------------------------------
def test_the_velocity_loop_needs_target_velocity(scale_rig: BusLayout, tmp_path: Path) -> None:
    data = scale_rig_bus()
    del data["nodes"]["winch-2"]["rpdos"][0]["objects"][2]
    layout = load_bus_layout(write_bus(tmp_path / "bus.yaml", data))
    velocity = load_model(Rig, "rig.yaml", {"controller": {"tension_loop": {"mode": "velocity"}}})
    torque = load_model(Rig, "rig.yaml", {})
    assert rig_bus_problems(torque, layout) == []
    (problem,) = rig_bus_problems(velocity, layout)
    assert "controller.tension_loop.mode: value 'velocity' needs target_velocity" in problem
    assert "node 2 (winch-2, winch_drive cable 2)" in problem
    assert rig_bus_problems(velocity, scale_rig) == []


def test_the_heartbeat_timeout_must_cover_the_drives_heartbeat(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-3"]["heartbeat_ms"] = 200
    layout = load_bus_layout(write_bus(tmp_path / "bus.yaml", data))
    rig = load_model(Rig, "rig.yaml", {"hal": {"heartbeat_timeout_s": 0.35}})
    (problem,) = rig_bus_problems(rig, layout)
    assert "hal.heartbeat_timeout_s: value 0.35 is not allowed with node 3" in problem
    assert "beating every 200 ms" in problem


# --- vendor files --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shared_eds() -> Path:
    found = shared_eds_dir()
    if found is None:
        pytest.skip("no ../shared/eds/ beside the checkout (set PPCDM_SHARED_EDS)")
    return found


def test_vendor_files_load_through_the_eds_import(shared_eds: Path) -> None:
    prbt = load_od(shared_eds / "prbt_0_1.dcf", 4)
    assert prbt[0x6041].pdo_mappable and prbt[0x1800][1].default == 0x180 + 4
    generic = load_od(shared_eds / "cia402_slave.eds", 5)
    assert generic[0x1000].default & 0xFFFF == 402  # 0xFFFF0192: the profile in the low word
    assert generic[0x1000].default != p.DEVICE_TYPE["drive"]


def test_a_bus_file_references_vendor_files(shared_eds: Path, tmp_path: Path) -> None:
    """The PRBT's DCF as the crane encoder (its position, position demand and a manufacturer
    object in two TPDOs whose mapping the master writes) compiles."""
    data = scale_rig_bus()
    data["nodes"]["crane-encoder"] = {
        "node_id": 13,
        "role": "crane_encoder",
        "eds": str(shared_eds / "prbt_0_1.dcf"),
        "identity": {"vendor_id": "0x0000_0123", "product_code": 1},
        "profile": 402,
        "tpdos": [
            {
                "number": 1,
                "mapping": "write",
                "objects": [
                    {
                        "signal": "hoist",
                        "index": 0x6064,
                        "scale": {"unit": "rev", "counts_per_unit": 65536, "drum_radius_m": 0.05},
                    },
                    {"signal": "slew", "index": 0x6062, "scale": {"unit": "mrad", "sign": -1}},
                ],
            },
            {
                "number": 2,
                "transmission": 5,
                "mapping": "write",
                "objects": [
                    {"signal": "luff", "index": 0x2001, "sub": 1, "scale": {"unit": "deg"}},
                ],
            },
        ],
    }
    layout = load_bus_layout(write_bus(tmp_path / "bus.yaml", data))
    node = layout.role("crane_encoder")
    assert node.eds_path.name == "prbt_0_1.dcf"
    assert [(pdo.cob_id, pdo.codec.format, pdo.write_mapping) for pdo in node.tpdos] == [
        (0x18D, "<ii", True),
        (0x28D, "<i", True),
    ]
    assert node.signals["hoist"].scale == pytest.approx(2 * math.pi * 0.05 / 65536)
    assert node.signals["slew"].scale == pytest.approx(-1e-3)
    assert node.signals["luff"].entry.mapping_entry == 0x20010120


def test_a_vendor_drive_is_checked_for_what_the_rig_needs(shared_eds: Path, tmp_path: Path) -> None:
    """The generic CiA 402 drive as winch 1: what it has maps (its device type 0xFFFF0192 is
    profile 402); what it lacks (torque actual and target, the abort connection option) is
    named, one line each."""
    data = scale_rig_bus()
    node = data["nodes"]["winch-1"]
    node["eds"] = str(shared_eds / "cia402_slave.eds")
    node["identity"] = {"vendor_id": 0x555, "product_code": 0}
    for pdo in (*node["tpdos"], *node["rpdos"]):
        pdo["mapping"] = "write"
    node["tpdos"][0]["objects"][1]["scale"]["rated_torque_n_m"] = 2.0
    node["rpdos"][0]["objects"][1]["scale"]["rated_torque_n_m"] = 2.0
    text = _problems(tmp_path, data)
    problems = [line.split(": ", 1)[1] for line in text.splitlines()]
    assert problems == [
        "nodes.winch-1.tpdos[0].objects[1].index: object 0x6077:0 (torque) is not in "
        "cia402_slave.eds: map an object the device has (see its EDS)",
        "nodes.winch-1.rpdos[0].objects[1].index: object 0x6071:0 (target_torque) is not in "
        "cia402_slave.eds: map an object the device has (see its EDS)",
        "nodes.winch-1.failsafe.abort_connection_option: the drive-side fail-safe writes abort "
        "connection option 0x6007:0, which cia402_slave.eds lacks: a drive must stop by itself "
        "when the master is lost (if the drive really lacks it, say "
        "failsafe.abort_connection_option: null)",
    ]
