"""The commissioning tools (``ppcdm bus scan | check | monitor``): parsing, the daemon's lock,
a silent bus, decoding (default tier); and against the emulated rig on python-can's virtual bus
(``hil``: building the rig takes a few seconds)."""

from __future__ import annotations

import dataclasses
import os
import struct
import time
import uuid

import can
import canopen
import pytest
from emulated_bus import emulated_rig, nodes_operational

from hal.canopen import profile as p
from hal.canopen.backend import open_bus
from hal.canopen.make_eds import kind_of, load_node_od, tpdo_layouts
from ppcdm_ctrl.runtime.latch import StateDir
from ppcdm_ctrl.tools.commissioning import bus_access as ba
from ppcdm_ctrl.tools.commissioning.check import (
    ABSENT,
    CONFIGURE,
    MISMATCH,
    OK,
    check_rig,
    format_check,
)
from ppcdm_ctrl.tools.commissioning.expected import expected_rig
from ppcdm_ctrl.tools.commissioning.monitor import Cycle, CycleFormat, Monitor, decoders
from ppcdm_ctrl.tools.commissioning.scan import format_scan, profile_name, scan

hil = pytest.mark.hil
SDO_FAST_S = 0.05


def _channel() -> str:
    return f"ppcdm-silent-{uuid.uuid4().hex}"


# --- the bus spec ------------------------------------------------------------------------------
def test_bus_spec_takes_the_plant_forms_and_any_python_can_interface() -> None:
    assert ba.parse_bus_spec("virtual:x") == ba.BusTarget("virtual", "x")
    assert ba.parse_bus_spec("socketcan:can0", 500_000) == ba.BusTarget(
        "socketcan", "can0", 500_000
    )
    udp = ba.parse_bus_spec("udp_multicast:[ff11::7070:6364]:4000")
    assert (udp.interface, udp.channel, udp.port) == ("udp_multicast", "ff11::7070:6364", 4000)
    assert udp.label == "udp_multicast:[ff11::7070:6364]:4000"
    pcan = ba.parse_bus_spec("pcan:PCAN_USBBUS1", 250_000)
    assert pcan == ba.BusTarget("pcan", "PCAN_USBBUS1", 250_000)


@pytest.mark.parametrize("spec", ["nosuch:x", "pcan", "socketcan", "udp_multicast:[ff02::1]:9"])
def test_a_bad_bus_spec_is_refused_naming_the_forms(spec: str) -> None:
    with pytest.raises(ValueError, match="--bus") as exc:
        ba.parse_bus_spec(spec)
    if spec.startswith("nosuch"):
        assert "pcan" in str(exc.value) and "socketcan" in str(exc.value)


def test_an_adapter_that_is_not_there_is_one_clear_error() -> None:
    with pytest.raises(ba.CommissioningError, match="cannot open CAN bus socketcan:nosuchcan9"):
        ba.open_target(ba.BusTarget("socketcan", "nosuchcan9"))


# --- the daemon's lock -------------------------------------------------------------------------
def test_a_held_state_dir_lock_is_refused_with_the_daemons_pid(rig, tmp_path) -> None:
    mine = rig.model_copy(
        update={"daemon": rig.daemon.model_copy(update={"state_dir": str(tmp_path)})}
    )
    ba.refuse_if_daemon_owns(mine, "scan")  # free: no error
    state = StateDir(tmp_path)
    state.acquire()
    try:
        with pytest.raises(ba.CommissioningError, match=f"pid {os.getpid()}") as exc:
            ba.refuse_if_daemon_owns(mine, "ppcdm bus scan")
        assert str(tmp_path) in str(exc.value)
    finally:
        state.release()
    ba.refuse_if_daemon_owns(mine, "scan")


# --- what the observer counts ------------------------------------------------------------------
def test_the_observer_tells_own_echoes_from_other_nodes() -> None:
    obs = ba.Observer()

    def frame(cob: int, data: bytes, rx: bool, t: float = 0.0) -> can.Message:
        return can.Message(arbitration_id=cob, data=data, is_extended_id=False, is_rx=rx,
                           timestamp=t)  # fmt: skip

    obs.on_message_received(frame(0x080, b"", rx=False))  # our SYNC
    obs.on_message_received(frame(0x705, b"\x7f", rx=False))  # our heartbeat
    assert obs.foreign_syncs == 0 and not obs.heard
    obs.on_message_received(frame(0x080, b"", rx=True))
    obs.on_message_received(frame(0x705, b"\x00", rx=True, t=1.0))  # boot-up
    obs.on_message_received(frame(0x705, b"\x7f", rx=True, t=1.05))
    obs.on_message_received(frame(0x705, b"\x7f", rx=True, t=1.15))
    obs.on_message_received(frame(0x585, bytes(8), rx=True))
    heard = obs.snapshot()[5]
    assert obs.foreign_syncs == 1 and obs.sdo_answers == {5}
    assert heard.count == 3 and ba.nmt_name(heard.state) == "pre-operational"
    assert heard.period_ms() == pytest.approx(100.0)  # the boot-up gap is not a period


# --- a silent bus ------------------------------------------------------------------------------
def test_scan_of_a_silent_bus_finds_nothing_and_ends() -> None:
    bus = open_bus("virtual", _channel(), 1_000_000)
    try:
        t0 = time.monotonic()
        result = scan(bus, "virtual:silent", 0.2, probe_all=True, sdo_timeout_s=SDO_FAST_S)
        assert time.monotonic() - t0 < 2.0
    finally:
        bus.shutdown()
    assert result.nodes == [] and result.sdo_requests == 0


def test_check_of_a_silent_bus_reports_every_node_absent(rig, rig_file) -> None:
    expected = expected_rig(rig, rig_file)
    bus = open_bus("virtual", _channel(), 1_000_000)
    try:
        result = check_rig(bus, "virtual:silent", expected, 0.05, sdo_timeout_s=SDO_FAST_S)
    finally:
        bus.shutdown()
    assert not result.passed
    assert [r.node_id for r in result.rows] == [n.node_id for n in expected.nodes]
    assert {r.status for r in result.rows} == {ABSENT}


def test_monitor_of_a_silent_bus_times_out_with_a_clear_message(rig, rig_file) -> None:
    bus = open_bus("virtual", _channel(), 1_000_000)
    try:
        mon = Monitor(
            bus, "virtual:silent", expected_rig(rig, rig_file), lambda c: None, timeout_s=0.2
        )
        with pytest.raises(ba.CommissioningError, match="no SYNC on virtual:silent") as exc:
            mon.run(5.0)
    finally:
        bus.shutdown()
    assert "no heartbeat heard from any node" in str(exc.value)


# --- the expected rig and the decoding ---------------------------------------------------------
def test_the_expected_rig_is_the_profile_and_its_eds(rig, rig_file) -> None:
    expected = expected_rig(rig, rig_file)
    assert [n.node_id for n in expected.nodes] == list(p.ALL_IDS)
    for node in expected.nodes:
        info = load_node_od(node.node_id).device_information
        assert node.product_code == info.product_number
        tx = [pdo for pdo in node.pdos if pdo.direction == "tx"]
        assert [pdo.entries() for pdo in tx] == [
            lay.mapping_entries() for lay in tpdo_layouts(node.node_id)
        ]
        assert [pdo.cob_id for pdo in tx] == [lay.cob_id for lay in tpdo_layouts(node.node_id)]


def test_pdos_decode_to_si_units_and_state_names(rig, rig_file) -> None:
    expected = expected_rig(rig, rig_file)
    decs = decoders(expected, {2: 4500})  # drive 2's 0x6076: 4.5 N m
    load = decs[p.LOAD_CELL_TPDO.cob_id].decode(p.LOAD_CELL_TPDO.codec.pack(200, 300, -20, 3924))
    assert load == pytest.approx(
        {f"tension_{k}_n": c * p.LOAD_SCALE_N for k, c in ((1, 200), (2, 300), (3, -20))}
        | {"lift_tension_n": 3924 * p.LOAD_SCALE_N}
    )
    incl = decs[p.INCLINOMETER_TPDO.cob_id].decode(p.INCLINOMETER_TPDO.codec.pack(1500, -250))
    assert incl == pytest.approx({"theta_x_deg": 1.5, "theta_y_deg": -0.25})
    lay = p.drive_tpdo1(2)
    drive = decs[lay.cob_id].decode(lay.codec.pack(0x0237, -100, 2500))
    assert drive == pytest.approx(
        {
            "state": "OPERATION ENABLED",
            "torque_n_m": -100 * 4.5e-3,
            "velocity_rad_s": 2.5,
        }
    )
    assert decs[lay.cob_id].decode(b"\x00") is None  # a short frame is not decoded
    line = CycleFormat(expected, decs)(Cycle(7, 0.035, {"winch-2": drive, "load-cells": load}))
    assert "winch-2: OPERATION ENABLED torque=-0.450 N m" in line
    assert "load-cells: tension_1=10.00 N" in line and line.startswith("sync      7")


def test_profile_names_come_from_the_low_16_bits() -> None:
    assert profile_name(0x00020192) == "CiA 402 drive"
    assert profile_name(0xFFFF0194) == "CiA 404 measuring device"
    assert profile_name(0x000001F4) == "CiA 500"
    assert profile_name(None) == "-"


# --- against the emulated rig (hil) ------------------------------------------------------------
@pytest.fixture(scope="module")
def bench():
    with emulated_rig() as (emulated, channel):
        bus = open_bus("virtual", channel, 1_000_000)
        try:
            yield emulated, channel, bus
        finally:
            bus.shutdown()


@hil
@pytest.mark.parametrize("probe_all", [False, True])
def test_scan_finds_the_seven_nodes_with_their_identity(bench, probe_all: bool) -> None:
    _, channel, bus = bench
    result = scan(bus, f"virtual:{channel}", 0.35, probe_all=probe_all)
    assert [n.node_id for n in result.nodes] == list(p.ALL_IDS)
    for n in result.nodes:
        od = load_node_od(n.node_id)
        info = od.device_information
        kind = "drive" if n.node_id in p.DRIVE_IDS else kind_of(n.node_id)
        assert n.device_type == p.DEVICE_TYPE[kind] == od[0x1000].default
        assert n.profile == p.DEVICE_TYPE[kind] & 0xFFFF
        assert (n.vendor_id, n.product_code, n.revision) == (
            info.vendor_number,
            info.product_number,
            info.revision_number,
        )
        assert n.name == od[0x1008].default
        assert n.heartbeat_ms == p.HEARTBEAT_PERIOD_MS
        assert n.nmt == "pre-operational"
        assert n.heartbeat_seen_ms == pytest.approx(p.HEARTBEAT_PERIOD_MS, rel=0.5)
    text = format_scan(result)
    assert "CiA 402 drive" in text and "CiA 410 inclinometer" in text


@hil
def test_check_passes_on_the_shipped_rig(bench, rig, rig_file) -> None:
    _, channel, bus = bench
    result = check_rig(bus, f"virtual:{channel}", expected_rig(rig, rig_file), 0.3)
    bad = [r for r in result.rows if r.status != OK]
    assert result.passed and not bad, bad
    assert result.foreign_syncs == 0 and "a master is running" not in format_check(result)
    items = {(r.node_id, r.item) for r in result.rows}
    assert (1, "rated torque (0x6076)") in items and (11, "TPDO1 mapping (0x1A00)") in items


def _replace_node(expected, node_id: int, **changes):
    nodes = tuple(
        dataclasses.replace(n, **changes) if n.node_id == node_id else n for n in expected.nodes
    )
    return dataclasses.replace(expected, nodes=nodes)


@hil
def test_check_reports_a_wrong_product_code_and_a_wrong_mapping(bench, rig, rig_file) -> None:
    _, channel, bus = bench
    expected = expected_rig(rig, rig_file)
    wrong = _replace_node(expected, 2, product_code=0x1234)
    drive3 = wrong.node(3)
    tpdo1 = drive3.pdos[0]
    swapped = dataclasses.replace(tpdo1, fields=tpdo1.fields[::-1])
    wrong = _replace_node(wrong, 3, pdos=(swapped, *drive3.pdos[1:]))
    result = check_rig(bus, f"virtual:{channel}", wrong, 0.05)
    assert not result.passed
    failing = {(r.node_id, r.item): r for r in result.rows if r.status != OK}
    assert set(failing) == {(2, "product code (0x1018:2)"), (3, "TPDO1 mapping (0x1A00)")}
    assert failing[(2, "product code (0x1018:2)")].status == MISMATCH
    assert failing[(2, "product code (0x1018:2)")].found == "0x00000001"
    assert failing[(3, "TPDO1 mapping (0x1A00)")].status == MISMATCH
    # a mapping the master writes at configure may differ now: not a failure
    configured = _replace_node(
        expected, 3, pdos=(dataclasses.replace(swapped, mapping="write"), *drive3.pdos[1:])
    )
    result = check_rig(bus, f"virtual:{channel}", configured, 0.05)
    assert result.passed
    assert [r.item for r in result.rows if r.status == CONFIGURE] == ["TPDO1 mapping (0x1A00)"]


@hil
def test_check_reports_a_device_whose_mapping_differs(bench, rig, rig_file) -> None:
    _, channel, bus = bench
    master = canopen.Network()
    master.connect(interface="virtual", channel=channel)
    node = master.add_node(canopen.RemoteNode(3, load_node_od(3)))
    entry = node.sdo[0x1A01][1]
    try:
        entry.raw = (p.VELOCITY_ACTUAL << 16) | 32  # the vendor's tool mapped another object
        result = check_rig(bus, f"virtual:{channel}", expected_rig(rig, rig_file), 0.05)
    finally:
        entry.raw = p.drive_tpdo2(3).mapping_entries()[0]
        master.disconnect()
    failing = [(r.node_id, r.item, r.found) for r in result.rows if r.status != OK]
    assert failing == [(3, "TPDO2 mapping (0x1A01)", "606C:00/32")]


@hil
def test_check_reports_a_silenced_node_absent(bench, rig, rig_file) -> None:
    emulated, channel, bus = bench
    emulated.silence(p.SHIP_MOTION_ID)
    try:
        result = check_rig(bus, f"virtual:{channel}", expected_rig(rig, rig_file), 0.3)
    finally:
        emulated.restore()
    assert not result.passed
    rows = [r for r in result.rows if r.status != OK]
    assert [(r.node_id, r.status) for r in rows] == [(p.SHIP_MOTION_ID, ABSENT)]
    # silenced just now: a heartbeat it sent a moment before may still be heard, then no SDO
    assert "no heartbeat" in rows[0].found or "no SDO answer" in rows[0].found, rows[0]
    assert {r.status for r in result.rows if r.node_id != p.SHIP_MOTION_ID} == {OK}


@hil
def test_monitor_decodes_what_the_plant_measures(bench, rig, rig_file) -> None:
    emulated, channel, bus = bench
    cycles: list[Cycle] = []
    expected = expected_rig(rig, rig_file)
    with nodes_operational(emulated, channel):
        mon = Monitor(bus, f"virtual:{channel}", expected, cycles.append, sync_hz=50.0)
        mon.run(0.6)
    assert len(cycles) >= 10 and [c.index for c in cycles] == sorted({c.index for c in cycles})
    # SYNC-clocked physics: the plant stands still since the monitor's last SYNC
    last = cycles[-1].nodes
    plant = emulated.plant
    for sensor in emulated.sensors:
        reading = sensor.sensor.latest()
        decoded = list(last[expected.node(sensor.id).name].values())
        spec = getattr(rig.sensors, sensor.sensor_name)
        tol = 6 * spec.noise_std + 2 * spec.resolution + 1e-3
        assert decoded == pytest.approx(list(reading.values), abs=tol), sensor.sensor_name
    for k, drive in enumerate(emulated.drives):
        values = last[expected.node(drive.id).name]
        assert values["state"] == drive.state
        speed = float(plant.state[9 + k]) / rig.winch.drum_radius_m
        assert values["velocity_rad_s"] == pytest.approx(speed, abs=2e-3)
    line = CycleFormat(expected, mon.decoders)(cycles[-1])
    assert "inclinometer: theta_x=" in line and " deg" in line and " N" in line


@hil
def test_monitor_follows_another_masters_sync_and_will_not_add_its_own(
    bench, rig, rig_file
) -> None:
    emulated, channel, bus = bench
    expected = expected_rig(rig, rig_file)
    master = canopen.Network()
    master.connect(interface="virtual", channel=channel)
    try:
        with nodes_operational(emulated, channel):
            master.sync.start(0.02)
            cycles: list[Cycle] = []
            Monitor(bus, "virtual:x", expected, cycles.append).run(0.4)
            assert len(cycles) >= 5
            assert all("load-cells" in c.nodes for c in cycles[1:-1])
            checked = check_rig(bus, "virtual:x", expected, 0.1)
            assert checked.foreign_syncs > 0 and "a master is running" in format_check(checked)
            with pytest.raises(ba.CommissioningError, match="another node sends SYNC"):
                Monitor(bus, "virtual:x", expected, cycles.append, sync_hz=50.0).run(0.4)
            master.sync.stop()
    finally:
        master.disconnect()


@hil
def test_monitor_without_sync_names_the_pre_operational_nodes(bench, rig, rig_file) -> None:
    _, _, bus = bench
    mon = Monitor(bus, "virtual:x", expected_rig(rig, rig_file), lambda c: None, timeout_s=0.4)
    with pytest.raises(ba.CommissioningError, match="no SYNC") as exc:
        mon.run(5.0)
    assert "1 (winch-1)" in str(exc.value) and "pre-operational" in str(exc.value)


def test_struct_codes_cover_the_rigs_pdos(rig, rig_file) -> None:
    for node in expected_rig(rig, rig_file).nodes:
        for pdo in node.pdos:
            codec = pdo.codec()
            assert codec is not None and codec.size == sum(f.bits for f in pdo.fields) // 8
            assert isinstance(codec, struct.Struct)
