"""Bus supervision of the CAN backend, on its cache and listeners without a bus: NMT state of
the nodes, sensor EMCY by error register, 29-bit frames, another master, the SDO response
queue's bound, and the fail-safe settings' validation."""

from __future__ import annotations

import queue

import can
import pytest

from hal.canopen import profile as p
from hal.canopen.backend import SDO_RESPONSE_QUEUE, BoundedSdoClient, CanBackend
from hal.canopen.bus_layout import load_bus_layout
from hal.canopen.cache import BusCache, StandardFrameListener, sensor_emcy_hard
from hal.errors import HalConfigurationError
from hal.types import SensorSnapshot
from ppcdm_ctrl.model.bus_schema import default_bus_file

SCALE_RIG = load_bus_layout(default_bus_file())


def _cache() -> BusCache:
    cache = BusCache(SCALE_RIG)
    cache.handlers()
    return cache


def _emcy(cache: BusCache, nid: int, code: int, register: int) -> None:
    data = code.to_bytes(2, "little") + bytes([register, 0, 0, 0, 0, 0])
    cache._on_emcy(p.EMCY_BASE + nid, bytearray(data), 0.0)


def _heartbeat(cache: BusCache, nid: int, state: int) -> None:
    cache._on_heartbeat(p.HEARTBEAT_BASE + nid, bytearray([state]), 0.0)


# --- NMT -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("state", "name"), [(0x04, "stopped"), (0x7F, "pre-operational"), (0x00, "boot-up")]
)
def test_a_node_leaving_operational_is_latched(state: int, name: str) -> None:
    cache = _cache()
    _heartbeat(cache, 2, 0x05)
    _heartbeat(cache, 2, state)
    assert cache.nmt_fault[2] == ""  # not armed: configure() has the nodes pre-operational
    cache.arm_nmt()
    _heartbeat(cache, 2, 0x7F)  # a heartbeat sent before the start command arrived
    assert cache.nmt_fault[2] == ""
    _heartbeat(cache, 2, 0x05)
    _heartbeat(cache, 2, state)
    assert cache.nmt_fault[2] == f"left NMT Operational ({name})"
    _heartbeat(cache, 2, 0x05)  # back: still latched until the next arm_nmt()
    assert cache.nmt_fault[2] == f"left NMT Operational ({name})"
    cache.arm_nmt()
    assert cache.nmt_fault[2] == ""


def test_sensor_node_leaving_operational_reaches_the_snapshot() -> None:
    backend = CanBackend(0.025)
    cache = backend.cache
    cache.handlers()
    cache.arm_nmt()
    snap = SensorSnapshot()
    for nid in p.SENSOR_IDS:
        _heartbeat(cache, nid, 0x05)
    backend._sensor_fault(snap)
    assert (snap.sensor_fault, snap.sensor_fault_hard) == ("", False)
    _heartbeat(cache, p.INCLINOMETER_ID, 0x04)
    backend._sensor_fault(snap)
    assert snap.sensor_fault == "node 10 (inclinometer) left NMT Operational (stopped)"
    assert not snap.sensor_fault_hard  # its data go stale: HOLD, as the supervisor does
    _heartbeat(cache, p.LOAD_CELL_ID, 0x7F)
    backend._sensor_fault(snap)  # the hard one wins
    assert snap.sensor_fault == "node 11 (load_cell) left NMT Operational (pre-operational)"
    assert snap.sensor_fault_hard


# --- sensor EMCY -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("register", "hard"),
    [(0x01, False), (0x11, False), (0x03, True), (0x05, True), (0x09, True), (0x21, True),
     (0x81, True)],
)  # fmt: skip
def test_sensor_emcy_by_error_register(register: int, hard: bool) -> None:
    assert sensor_emcy_hard(register) is hard
    backend = CanBackend(0.025)
    backend.cache.handlers()
    _emcy(backend.cache, p.SHIP_MOTION_ID, 0x5000, register)
    snap = SensorSnapshot()
    backend._sensor_fault(snap)
    assert snap.sensor_fault == (
        f"node 12 (ship_motion) emergency 0x5000 (error register 0x{register:02X})"
    )
    assert snap.sensor_fault_hard is hard
    _emcy(backend.cache, p.SHIP_MOTION_ID, 0x0000, 0x00)  # error reset
    backend._sensor_fault(snap)
    assert (snap.sensor_fault, snap.sensor_fault_hard) == ("", False)


def test_drive_emcy_stays_a_drive_matter() -> None:
    cache = _cache()
    _emcy(cache, 1, 0x2310, 0x03)
    assert cache.drives[1].emcy_code == 0x2310
    assert all(not text for text in cache.sensor_emcy.values())


# --- 29-bit frames ---------------------------------------------------------------------------
class _Network:
    def __init__(self) -> None:
        self.seen: list[int] = []

    def notify(self, can_id: int, data, timestamp: float) -> None:
        self.seen.append(can_id)


def test_extended_frames_are_never_dispatched_as_11_bit() -> None:
    net = _Network()
    listener = StandardFrameListener(net)
    cob = p.INCLINOMETER_TPDO.cob_id
    listener.on_message_received(can.Message(arbitration_id=cob, data=bytes(8)))  # extended
    listener.on_message_received(
        can.Message(arbitration_id=cob, data=bytes(8), is_extended_id=False)
    )
    assert net.seen == [cob]
    cache = _cache()
    monitor = cache.monitor()
    monitor.on_message_received(can.Message(arbitration_id=p.SYNC_COB_ID, data=b""))
    assert (cache.extended_frames, cache.foreign_frames, cache.unknown) == (1, 0, 0)


# --- another master --------------------------------------------------------------------------
def _frame(cob: int, is_rx: bool) -> can.Message:
    return can.Message(arbitration_id=cob, data=b"", is_extended_id=False, is_rx=is_rx)


@pytest.mark.parametrize("cob", [p.SYNC_COB_ID, 0x000, p.drive_rpdo1(2).cob_id])
def test_a_frame_on_our_cob_ids_that_we_did_not_send_is_another_master(cob: int) -> None:
    cache = _cache()
    monitor = cache.monitor()
    cache.count_sent(cob)
    monitor.on_message_received(_frame(cob, is_rx=False))  # our echo (virtual, SocketCAN)
    assert cache.foreign_master == ""
    monitor.on_message_received(_frame(cob, is_rx=True))  # before our next echo: still foreign
    assert cache.foreign_frames == 1
    assert cache.foreign_master.startswith(f"another master on the bus (frame on 0x{cob:03X}")


@pytest.mark.parametrize("cob", [p.SYNC_COB_ID, p.drive_rpdo1(3).cob_id])
def test_echoes_marked_received_are_matched_by_count(cob: int) -> None:
    cache = _cache()
    cache.echoes_marked_rx = True  # udp_multicast
    monitor = cache.monitor()
    cache.count_sent(cob)
    cache.count_sent(cob)
    monitor.on_message_received(_frame(cob, is_rx=True))
    monitor.on_message_received(_frame(cob, is_rx=True))
    assert cache.foreign_master == ""
    monitor.on_message_received(_frame(cob, is_rx=True))  # one more than we sent
    assert cache.foreign_frames == 1
    assert cache.foreign_master.startswith(f"another master on the bus (frame on 0x{cob:03X}")


def test_sdo_requests_and_our_heartbeat_are_not_judged() -> None:
    cache = _cache()
    monitor = cache.monitor()
    monitor.on_message_received(_frame(p.SDO_RX_BASE + 1, is_rx=True))
    monitor.on_message_received(_frame(p.HEARTBEAT_BASE + p.MASTER_NODE_ID, is_rx=True))
    assert (cache.foreign_frames, cache.unknown) == (0, 0)


# --- SDO response flood ----------------------------------------------------------------------
def test_sdo_response_queue_is_bounded() -> None:
    client = BoundedSdoClient(0x601, 0x581, None)
    for _ in range(100):
        client.on_response(0x581, bytearray(8), 0.0)
    assert client.responses.qsize() == SDO_RESPONSE_QUEUE
    assert client.dropped == 100 - SDO_RESPONSE_QUEUE
    client.responses = queue.Queue()  # what canopen does before each request
    for _ in range(SDO_RESPONSE_QUEUE + 1):
        client.on_response(0x581, bytearray(8), 0.0)
    assert client.responses.qsize() == SDO_RESPONSE_QUEUE
    assert client.dropped == 100 - SDO_RESPONSE_QUEUE + 1


# --- fail-safe settings ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs",
    [
        {"master_node_id": 1},  # a drive's id
        {"master_node_id": 128},
        {"master_heartbeat_period_s": 0.3, "consumer_time_s": 0.3},
        {"rpdo_timeout_s": 0.0},
        {"quick_stop_decel_rad_s2": 0.0},
    ],
)
def test_bad_fail_safe_settings_are_refused(kwargs: dict) -> None:
    with pytest.raises(HalConfigurationError):
        CanBackend(0.025, **kwargs)


def test_heartbeat_consumer_entry() -> None:
    assert p.heartbeat_consumer_entry(0x7F, 300) == 0x007F012C
    with pytest.raises(ValueError, match="node 0"):
        p.heartbeat_consumer_entry(0, 300)
