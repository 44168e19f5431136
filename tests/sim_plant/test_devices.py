"""The emulated rig's CANopen devices, seen from a canopen master on python-can's virtual bus.

Bus tests are marked ``hil`` (deselected by default): ``pytest -m hil tests/sim_plant``.
"""

from __future__ import annotations

import math
import queue
import time
import uuid

import can
import canopen
import pytest

from hal.canopen import profile as p
from hal.canopen.heartbeat_clock import SteppedClock
from hal.canopen.make_eds import kind_of, load_node_od
from ppcdm_ctrl.model.params import Rig
from sim_plant.devices import EmulatedRig, cia402_next, statusword
from sim_plant.devices import cli as plant_cli
from sim_plant.devices.drive import (
    FAULT,
    OPERATION_ENABLED,
    QUICK_STOP_ACTIVE,
    READY_TO_SWITCH_ON,
    STATUSWORD,
    SWITCH_ON_DISABLED,
    SWITCHED_ON,
)
from sim_plant.payload import DRIVE_TORQUE, DRIVE_VELOCITY, PP_DRIVE_MODE
from sim_plant.scenario import DeviceFault, Scenario

hil = pytest.mark.hil
PERIOD_S = 0.005
D1 = p.DRIVE_IDS[0]


class Frames:
    """Every frame the master receives on some COB-IDs, queued per COB-ID."""

    def __init__(self, net: canopen.Network, cob_ids) -> None:
        self.q: dict[int, queue.Queue] = {}
        self.tpdos = 0  # TPDOs received (all nodes)
        for cob in cob_ids:
            self.q[cob] = queue.Queue()
            net.subscribe(cob, self._on)

    def _on(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.q[can_id].put(bytes(data))
        if 0x180 <= can_id < 0x500:
            self.tpdos += 1

    def get(self, cob: int, timeout: float = 0.5) -> bytes | None:
        try:
            return self.q[cob].get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self, cob: int) -> list[bytes]:
        out = []
        while True:
            try:
                out.append(self.q[cob].get_nowait())
            except queue.Empty:
                return out

    def clear(self) -> None:
        for cob in self.q:
            self.drain(cob)


class Bench:
    """A master network with RemoteNodes of every device and the emulated rig, one channel."""

    def __init__(self, scenario: Scenario | None = None) -> None:
        channel = f"ppcdm-test-{uuid.uuid4().hex}"
        self.master = canopen.Network()
        self.master.NOTIFIER_CYCLE = 0.05
        self.master.connect(interface="virtual", channel=channel, receive_own_messages=False)
        cobs = [p.HEARTBEAT_BASE + n for n in p.ALL_IDS] + [p.EMCY_BASE + n for n in p.ALL_IDS]
        for nid in p.DRIVE_IDS:
            cobs += [p.drive_tpdo1(nid).cob_id, p.drive_tpdo2(nid).cob_id]
        cobs += [lay.cob_id for lay in p.SENSOR_TPDOS.values()]
        self.frames = Frames(self.master, cobs)
        self.nodes = {}
        for nid in p.ALL_IDS:
            node = canopen.RemoteNode(nid, load_node_od(nid))
            node.sdo.RESPONSE_TIMEOUT = 0.3
            self.nodes[nid] = self.master.add_node(node)
        self.rig_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.rig_net = canopen.Network(self.rig_bus)
        self.rig_net.NOTIFIER_CYCLE = 0.05
        self.rig_net.connect()
        scenario = scenario or Scenario(name="hil", duration_s=5.0)
        self.rig = EmulatedRig(self.rig_net, Rig(), scenario, PERIOD_S, clocking="sync")

    def close(self) -> None:
        self.rig.close()
        self.rig_net.notifier.stop(1.0)
        self.rig_bus.shutdown()
        self.master.disconnect()

    def sync(self, n: int = 1) -> None:
        for _ in range(n):
            k = self.rig.answered + 1
            self.master.sync.transmit()
            assert self.rig.wait_answered(k, 1.0), "the rig did not answer SYNC"
            # and every TPDO the rig sent has reached the master (delivery is asynchronous)
            deadline = time.monotonic() + 1.0
            sent = sum(node.tpdos_sent for node in self.rig.nodes.values())
            while self.frames.tpdos < sent and time.monotonic() < deadline:
                time.sleep(0.0005)

    def start(self, *node_ids: int) -> None:
        for nid in node_ids or p.ALL_IDS:
            self.nodes[nid].nmt.state = "OPERATIONAL"
        deadline = time.monotonic() + 1.0
        targets = [self.rig.nodes[n] for n in (node_ids or p.ALL_IDS)]
        while not all(n.operational for n in targets):
            assert time.monotonic() < deadline, "nodes did not become OPERATIONAL"
            time.sleep(0.001)

    def rpdo1(self, nid: int, cw: int, torque: int = 0, velocity: int = 0) -> None:
        lay = p.drive_rpdo1(nid)
        self.master.send_message(lay.cob_id, lay.codec.pack(cw, torque, velocity))

    def rpdo2(self, nid: int, mode: int) -> None:
        lay = p.drive_rpdo2(nid)
        self.master.send_message(lay.cob_id, lay.codec.pack(mode))

    def tpdo1(self, nid: int) -> tuple[int, int, int]:
        lay = p.drive_tpdo1(nid)
        data = self.frames.get(lay.cob_id)
        assert data is not None, f"no TPDO1 from drive {nid}"
        return lay.codec.unpack(data)

    def enable(self, nid: int = D1, mode: int = p.MODE_CSV) -> None:
        self.start()
        self.rpdo2(nid, mode)
        for cw in (p.CW_SHUTDOWN, p.CW_SWITCH_ON, p.CW_ENABLE_OPERATION):
            self.rpdo1(nid, cw)
            self.sync()
        assert self.rig.nodes[nid].state == OPERATION_ENABLED
        self.frames.clear()


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


# --- no bus -------------------------------------------------------------------------------------
@pytest.mark.parametrize("state", list(STATUSWORD))
def test_statusword_decodes_to_its_state(state: str) -> None:
    assert p.cia402_state(statusword(state)) == state


def test_cia402_walk_and_faults() -> None:
    s = SWITCH_ON_DISABLED
    s = cia402_next(s, p.CW_SHUTDOWN, 0, False)
    assert s == READY_TO_SWITCH_ON
    s = cia402_next(s, p.CW_SWITCH_ON, p.CW_SHUTDOWN, False)
    assert s == SWITCHED_ON
    s = cia402_next(s, p.CW_ENABLE_OPERATION, p.CW_SWITCH_ON, False)
    assert s == OPERATION_ENABLED
    assert cia402_next(s, p.CW_SWITCH_ON, 0, False) == SWITCHED_ON  # disable operation
    assert cia402_next(s, 0x0002, 0, False) == QUICK_STOP_ACTIVE
    assert cia402_next(s, p.CW_DISABLE_VOLTAGE, 0, False) == SWITCH_ON_DISABLED
    # enable operation from READY TO SWITCH ON goes through SWITCHED ON at once
    assert cia402_next(READY_TO_SWITCH_ON, p.CW_ENABLE_OPERATION, 0, False) == OPERATION_ENABLED
    # but not from SWITCH ON DISABLED
    assert cia402_next(SWITCH_ON_DISABLED, p.CW_ENABLE_OPERATION, 0, False) == SWITCH_ON_DISABLED
    # fault reset: rising edge of bit 7, only when the cause is gone
    assert cia402_next(FAULT, p.CW_FAULT_RESET, 0, True) == FAULT
    assert cia402_next(FAULT, p.CW_FAULT_RESET, 0, False) == SWITCH_ON_DISABLED
    assert cia402_next(FAULT, p.CW_FAULT_RESET, p.CW_FAULT_RESET, False) == FAULT
    assert cia402_next(FAULT, p.CW_ENABLE_OPERATION, 0, False) == FAULT


def test_cli_bad_input_exits_2(capsys) -> None:
    assert plant_cli.main(["--scenario", "no-such-scenario", "--bus", "virtual"]) == 2
    assert "no such scenario" in capsys.readouterr().err
    assert plant_cli.main(["--scenario", "push", "--bus", "carrier-pigeon"]) == 2
    assert plant_cli.main(["--scenario", "push", "--config", "/no/such/rig.yaml"]) == 2


# --- on the bus ---------------------------------------------------------------------------------
@hil
def test_sdo_reads_device_type_and_identity(bench: Bench) -> None:
    for nid in p.ALL_IDS:
        key = "drive" if nid in p.DRIVE_IDS else kind_of(nid)
        assert bench.nodes[nid].sdo[0x1000].raw == p.DEVICE_TYPE[key]
    assert bench.nodes[D1].sdo[0x1017].raw == p.HEARTBEAT_PERIOD_MS
    assert bench.nodes[D1].sdo[p.RATED_TORQUE].raw == p.RATED_TORQUE_MNM
    assert bench.nodes[D1].sdo[0x1008].raw.startswith("ppcdm")  # segmented upload


@hil
def test_boot_up_then_nmt_start_and_heartbeat(bench: Bench) -> None:
    for nid in p.ALL_IDS:  # boot-up (0) first, then PRE-OPERATIONAL heartbeats
        assert bench.frames.get(p.HEARTBEAT_BASE + nid) == b"\x00"
    node = bench.nodes[p.LOAD_CELL_ID]
    node.nmt.state = "OPERATIONAL"
    deadline = time.monotonic() + 4 * p.HEARTBEAT_PERIOD_MS / 1000
    state = None
    while time.monotonic() < deadline and state != b"\x05":
        state = bench.frames.get(p.HEARTBEAT_BASE + p.LOAD_CELL_ID, 0.2)
    assert state == b"\x05"  # OPERATIONAL
    assert bench.rig.nodes[p.SHIP_MOTION_ID].nmt.state == "PRE-OPERATIONAL"


@hil
def test_nmt_reset_node_boots_again(bench: Bench) -> None:
    bench.start(p.INCLINOMETER_ID)
    bench.nodes[p.INCLINOMETER_ID].sdo[0x1017].raw = 20
    bench.frames.clear()
    bench.nodes[p.INCLINOMETER_ID].nmt.state = "RESET"
    hb = p.HEARTBEAT_BASE + p.INCLINOMETER_ID
    assert bench.frames.get(hb) == b"\x00"
    assert bench.frames.get(hb) == b"\x7f"  # PRE-OPERATIONAL
    assert bench.nodes[p.INCLINOMETER_ID].sdo[0x1017].raw == p.HEARTBEAT_PERIOD_MS


@hil
def test_walk_drive_to_operation_enabled_with_rpdos(bench: Bench) -> None:
    bench.start()
    expected = [READY_TO_SWITCH_ON, SWITCHED_ON, OPERATION_ENABLED]
    for cw, state in zip(
        (p.CW_SHUTDOWN, p.CW_SWITCH_ON, p.CW_ENABLE_OPERATION), expected, strict=True
    ):
        bench.rpdo1(D1, cw)
        bench.sync()
        sw, _, _ = bench.tpdo1(D1)
        assert p.cia402_state(sw) == state
    # the other drives were not addressed
    sw, _, _ = bench.tpdo1(p.DRIVE_IDS[1])
    assert p.cia402_state(sw) == SWITCH_ON_DISABLED
    # the RPDO's values are in the data store: an SDO read sees them
    assert bench.nodes[D1].sdo[p.CONTROLWORD].raw == p.CW_ENABLE_OPERATION
    assert p.cia402_state(bench.nodes[D1].sdo[p.STATUSWORD].raw) == OPERATION_ENABLED


@hil
def test_target_torque_reaches_the_plant(bench: Bench) -> None:
    bench.enable(D1, p.MODE_CST)
    plant = bench.rig.plant
    bench.frames.drain(p.drive_tpdo1(D1).cob_id)  # answers to earlier SYNCs still queued
    bench.rpdo1(D1, p.CW_ENABLE_OPERATION, torque=500)
    bench.sync()
    assert plant.payload_params[PP_DRIVE_MODE] == DRIVE_TORQUE
    assert plant.command[0] == pytest.approx(500 * p.TORQUE_SCALE_N_M)
    sw, torque, _ = bench.tpdo1(D1)
    assert p.cia402_state(sw) == OPERATION_ENABLED
    assert torque == 500
    assert bench.nodes[D1].sdo[p.TARGET_TORQUE].raw == 500
    assert bench.nodes[D1].sdo[p.MODES_DISPLAY].raw == p.MODE_CST
    # velocity mode: drum mrad/s -> cable m/s
    bench.rpdo2(D1, p.MODE_CSV)
    bench.rpdo1(D1, p.CW_ENABLE_OPERATION, velocity=-2000)
    bench.sync()
    assert plant.payload_params[PP_DRIVE_MODE] == DRIVE_VELOCITY
    r = Rig().winch.drum_radius_m
    assert plant.command[0] == pytest.approx(-2000 * p.VELOCITY_SCALE_RAD_S * r)
    # disabling brakes
    bench.rpdo1(D1, p.CW_SWITCH_ON, velocity=-2000)
    bench.sync()
    assert plant.payload_params[PP_DRIVE_MODE] == DRIVE_VELOCITY
    assert plant.command[0] == 0.0


@hil
def test_sensor_tpdos_only_in_operational(bench: Bench) -> None:
    sensor_cobs = [lay.cob_id for lay in p.SENSOR_TPDOS.values()]
    bench.sync(2)
    assert all(bench.frames.get(c, 0.05) is None for c in sensor_cobs)
    bench.start(*p.SENSOR_IDS)
    bench.sync()
    plant = bench.rig.plant
    data = {c: bench.frames.get(c) for c in sensor_cobs}
    assert all(d is not None for d in data.values())
    load = p.LOAD_CELL_TPDO.codec.unpack(data[p.LOAD_CELL_TPDO.cob_id])
    expect = plant.sensors["load_cell"].latest().values
    assert [v * p.LOAD_SCALE_N for v in load] == pytest.approx(expect, abs=p.LOAD_SCALE_N)
    hoist, _, luff = p.CRANE_ENCODER_TPDO.codec.unpack(data[p.CRANE_ENCODER_TPDO.cob_id])
    h, _, lf = plant.sensors["crane_encoder"].latest().values
    assert hoist * p.HOIST_SCALE_M == pytest.approx(h, abs=p.HOIST_SCALE_M)
    assert luff * p.CRANE_ANGLE_SCALE_DEG == pytest.approx(lf, abs=p.CRANE_ANGLE_SCALE_DEG)
    tx, _ = p.INCLINOMETER_TPDO.codec.unpack(data[p.INCLINOMETER_TPDO.cob_id])
    ax, _ = plant.sensors["swing_angle"].latest().values
    assert tx * p.ANGLE_SCALE_DEG == pytest.approx(ax, abs=p.ANGLE_SCALE_DEG)
    # drives are still PRE-OPERATIONAL: no drive TPDO
    assert bench.frames.get(p.drive_tpdo1(D1).cob_id, 0.05) is None
    # stopped: nothing again
    bench.nodes[p.LOAD_CELL_ID].nmt.state = "STOPPED"
    time.sleep(0.02)
    bench.frames.clear()
    bench.sync()
    assert bench.frames.get(p.LOAD_CELL_TPDO.cob_id, 0.05) is None
    assert bench.frames.get(p.SHIP_MOTION_TPDO.cob_id) is not None


@hil
def test_position_tpdo_every_n_syncs(bench: Bench) -> None:
    bench.start(D1)
    n = p.POSITION_EVERY_N_SYNC
    lay = p.drive_tpdo2(D1)
    bench.sync()  # the first SYNC after NMT start sends
    (counts,) = lay.codec.unpack(bench.frames.get(lay.cob_id))
    drum = bench.rig.plant.sensors["winch_encoder"].latest().values[0]
    assert counts == round(drum / (2 * math.pi) * p.ENCODER_COUNTS_PER_REV)
    bench.sync(n - 1)
    assert bench.frames.get(lay.cob_id, 0.05) is None
    bench.sync()
    assert bench.frames.get(lay.cob_id) is not None
    time.sleep(0.02)
    assert len(bench.frames.drain(p.drive_tpdo1(D1).cob_id)) == n + 1


@hil
def test_malformed_rpdo_counted_and_dropped(bench: Bench) -> None:
    bench.start()
    drive = bench.rig.nodes[D1]
    lay = p.drive_rpdo1(D1)
    bench.master.send_message(lay.cob_id, b"\x06\x00\x00")  # 3 bytes of 8
    bench.rpdo2(D1, 3)  # profile position: not supported
    bench.sync()
    assert drive.rpdos_bad_length == 1
    assert drive.rpdos_rejected == 1
    assert drive.state == SWITCH_ON_DISABLED
    assert bench.nodes[D1].sdo[p.MODES_OF_OPERATION].raw == p.MODE_CSV
    # the node still works
    bench.tpdo1(D1)
    bench.rpdo1(D1, p.CW_SHUTDOWN)
    bench.sync()
    sw, _, _ = bench.tpdo1(D1)
    assert p.cia402_state(sw) == READY_TO_SWITCH_ON
    # an unsupported mode over SDO is refused with an abort
    with pytest.raises(canopen.SdoAbortedError):
        bench.nodes[D1].sdo[p.MODES_OF_OPERATION].raw = 1


@hil
def test_rpdo_ignored_before_operational(bench: Bench) -> None:
    bench.rpdo1(D1, p.CW_SHUTDOWN)
    bench.sync()
    assert bench.rig.nodes[D1].rpdos_ignored == 1
    assert bench.rig.nodes[D1].state == SWITCH_ON_DISABLED


@hil
def test_emergency_emcy_and_fault(bench: Bench) -> None:
    bench.enable(D1, p.MODE_CST)
    bench.rpdo1(D1, p.CW_ENABLE_OPERATION, torque=300)
    bench.sync()
    bench.tpdo1(D1)
    bench.rig.emergency(D1, 0x2310)
    emcy = bench.frames.get(p.EMCY_BASE + D1)
    assert emcy is not None
    code, register = int.from_bytes(emcy[0:2], "little"), emcy[2]
    assert code == 0x2310
    assert register & 0x03 == 0x03  # generic + current
    bench.frames.drain(p.drive_tpdo1(D1).cob_id)  # answers to earlier SYNCs still queued
    bench.rpdo1(D1, p.CW_ENABLE_OPERATION, torque=300)
    bench.sync()
    sw, _, _ = bench.tpdo1(D1)
    assert p.cia402_state(sw) == FAULT
    plant = bench.rig.plant
    assert plant.payload_params[PP_DRIVE_MODE] == DRIVE_VELOCITY  # the brake
    assert plant.command[0] == 0.0
    assert bench.nodes[D1].sdo[p.ERROR_CODE].raw == 0x2310
    assert bench.nodes[D1].sdo[0x1001].raw == register
    # fault reset while the cause is there: stays; after restore(): SWITCH ON DISABLED
    bench.rpdo1(D1, p.CW_FAULT_RESET)
    bench.sync()
    assert bench.rig.nodes[D1].state == FAULT
    bench.rig.restore()
    bench.rpdo1(D1, 0)
    bench.sync()
    bench.rpdo1(D1, p.CW_FAULT_RESET)
    bench.sync()
    assert bench.rig.nodes[D1].state == SWITCH_ON_DISABLED
    reset = bench.frames.get(p.EMCY_BASE + D1)
    assert reset is not None and reset[:3] == b"\x00\x00\x00"


@hil
def test_silence_stops_heartbeat_sdo_and_pdos(bench: Bench) -> None:
    nid = p.SHIP_MOTION_ID
    bench.start()
    bench.rig.silence(nid)
    time.sleep(0.02)
    bench.frames.clear()
    bench.sync()
    assert bench.frames.get(p.SHIP_MOTION_TPDO.cob_id, 0.05) is None
    assert bench.frames.get(p.LOAD_CELL_TPDO.cob_id) is not None
    assert bench.frames.get(p.HEARTBEAT_BASE + nid, 2.5 * p.HEARTBEAT_PERIOD_MS / 1000) is None
    bench.nodes[nid].sdo.RESPONSE_TIMEOUT = 0.05
    with pytest.raises(canopen.SdoCommunicationError):
        _ = bench.nodes[nid].sdo[0x1000].raw
    bench.rig.restore()
    assert bench.frames.get(p.HEARTBEAT_BASE + nid) == b"\x05"
    bench.sync()
    assert bench.frames.get(p.SHIP_MOTION_TPDO.cob_id) is not None


@hil
def test_bus_quiet_sends_nothing(bench: Bench) -> None:
    bench.start()
    bench.rig.bus_quiet()
    time.sleep(0.02)
    bench.frames.clear()
    bench.sync(3)
    time.sleep(1.5 * p.HEARTBEAT_PERIOD_MS / 1000)
    assert all(q.empty() for q in bench.frames.q.values())
    assert bench.rig.plant.t == pytest.approx(3 * PERIOD_S)  # the physics still ran
    bench.rig.restore()
    bench.sync()
    assert bench.frames.get(p.drive_tpdo1(D1).cob_id) is not None


@hil
def test_tpdo_configured_over_sdo_takes_effect(bench: Bench) -> None:
    bench.start(D1)
    node = bench.nodes[D1]
    cob = p.drive_tpdo1(D1).cob_id
    node.sdo[0x1800][1].raw = cob | (1 << 31)  # not valid
    bench.sync()
    assert bench.frames.get(cob, 0.05) is None
    # canopen's own PDO save (disable, remap, enable) over SDO: the profile mapping again
    node.tpdo.read()
    node.tpdo[1].enabled = True
    node.tpdo[1].save()
    bench.sync()
    assert bench.frames.get(cob) is not None
    # a mapping of a non-mappable object is refused
    with pytest.raises(canopen.SdoAbortedError):
        node.sdo[0x1A00][1].raw = (0x1018 << 16) | (1 << 8) | 32


@hil
def test_scheduled_device_fault() -> None:
    fault = DeviceFault(kind="silent", node=p.LOAD_CELL_ID, start_s=0.02, duration_s=0.02)
    b = Bench(Scenario(name="hil-fault", duration_s=1.0, device_faults=[fault]))
    try:
        b.start(p.LOAD_CELL_ID)
        cob = p.LOAD_CELL_TPDO.cob_id
        seen = []
        for _ in range(12):  # 60 ms of plant time
            b.sync()
            seen.append(b.frames.get(cob, 0.05) is not None)
        # t = 5..15 ms sent; silent for t in [20, 40) ms; back from 40 ms
        assert seen[:3] == [True] * 3
        assert seen[4:7] == [False] * 3
        assert seen[8:] == [True] * 4
    finally:
        b.close()


@hil
def test_realtime_clocking_runs_the_physics() -> None:
    channel = f"ppcdm-test-{uuid.uuid4().hex}"
    bus = can.Bus(interface="virtual", channel=channel)
    master = canopen.Network()
    master.NOTIFIER_CYCLE = 0.05
    master.connect(interface="virtual", channel=channel)
    frames = Frames(master, [p.drive_tpdo1(D1).cob_id])
    rig = EmulatedRig(bus, Rig(), Scenario(name="rt", duration_s=0.3), PERIOD_S, "realtime")
    try:
        master.nmt.state = "OPERATIONAL"
        rig.start()
        time.sleep(0.1)
        master.sync.transmit()
        assert frames.get(p.drive_tpdo1(D1).cob_id) is not None
        assert rig.finished.wait(2.0)
        assert rig.plant.t == pytest.approx(0.3)
        assert len(rig.record()) == round(0.3 / rig.dt) + 1
    finally:
        rig.close()
        bus.shutdown()
        master.disconnect()


@pytest.mark.parametrize("clocking", ["realtime", "sync-wall"])
def test_a_stepped_heartbeat_clock_is_refused_off_lockstep(clocking: str) -> None:
    """Simulated heartbeats only where simulated time is the clock: a real-time rig keeps the
    wall clock (its drives must stop in real time when the master dies)."""
    channel = f"ppcdm-test-{uuid.uuid4().hex}"
    with (
        can.Bus(interface="virtual", channel=channel) as bus,
        pytest.raises(ValueError, match=f"needs clocking='sync'.*not '{clocking}'"),
    ):
        EmulatedRig(
            bus,
            Rig(),
            Scenario(name="rt", duration_s=0.3),
            PERIOD_S,
            clocking,  # type: ignore[arg-type]
            heartbeat_clock=SteppedClock(),
        )
