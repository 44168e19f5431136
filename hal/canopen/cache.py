"""Latest-value cache of the rig's CAN traffic, filled by receive callbacks (never by the tick).

Each TPDO's values are decoded on arrival (in python-can's notifier thread) into preallocated
slots with the index of the last SYNC the master had sent, so the tick can turn it into a sample
time on its own clock and judge its age. A frame with the wrong length or an impossible value is
counted and dropped; a frame nobody expects is counted as unknown; a 29-bit (extended) frame is
counted and never decoded (canopen's own listener dispatches on the bare identifier: see
:class:`StandardFrameListener`). Nothing here raises into the receive thread.

Bus supervision, judged here and reported as text the tick only copies (fault strings are made
when the event arrives, not per tick):

* NMT: once :meth:`BusCache.arm_nmt` was called (the master started the nodes), a node whose
  heartbeat said OPERATIONAL and then says anything else (stopped, pre-operational, boot-up
  after a reset) is latched in :attr:`BusCache.nmt_fault` until the next ``arm_nmt``;
* sensor EMCY, by the error register (0x1001, byte 2 of the EMCY), :func:`sensor_emcy_hard`;
  EMCY "error reset / no error" (code 0) from the node clears it;
* another master: a frame on one of the controller's own COB-IDs (RPDOs, SYNC, NMT) that is
  not the echo of a frame the controller sent (python-can's ``is_rx`` is False on an echo for
  the virtual and SocketCAN buses; on a bus that echoes with ``is_rx`` set, such as
  ``udp_multicast``, ``echoes_marked_rx`` is set and frames are matched by count against
  :meth:`BusCache.count_sent`) latches
  :attr:`BusCache.foreign_master`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import can

from hal.canopen import profile as p

if TYPE_CHECKING:
    import canopen

FrameHandler = Callable[[int, bytearray, float], None]  # canopen's subscriber: id, data, time

# EMCY error register (CiA 301 0x1001) bits that make a sensor node's emergency a hard fault
# (the measurement itself cannot be trusted): current, voltage, temperature, device profile
# specific, manufacturer specific (meaning unknown here: the safe side). Generic alone and
# communication (bits 0 and 4) are a HOLD: the values still arrive and are checked for age and
# plausibility, the law waits until the node sends "no error".
EMCY_REG_CURRENT = 0x02
EMCY_REG_VOLTAGE = 0x04
EMCY_REG_TEMPERATURE = 0x08
EMCY_REG_COMMUNICATION = 0x10
EMCY_REG_PROFILE = 0x20
EMCY_REG_MANUFACTURER = 0x80
EMCY_HARD_BITS = (
    EMCY_REG_CURRENT
    | EMCY_REG_VOLTAGE
    | EMCY_REG_TEMPERATURE
    | EMCY_REG_PROFILE
    | EMCY_REG_MANUFACTURER
)
# a sensor node that left NMT OPERATIONAL sends no values: as hard as its data going stale
NMT_HARD_NODES = frozenset({p.LOAD_CELL_ID})
COB_ID_SPACE = 0x800


def sensor_emcy_hard(error_register: int) -> bool:
    """Whether a sensor node's EMCY with this error register is a hard fault (FAULT), else a
    HOLD (see EMCY_HARD_BITS)."""
    return bool(error_register & EMCY_HARD_BITS)


class StandardFrameListener(can.Listener):
    """canopen's ``MessageListener`` for 11-bit frames only.

    canopen dispatches a frame to its subscribers by the arbitration id alone, so a 29-bit
    frame whose id equals a TPDO's COB-ID would be decoded as that TPDO; here extended, error
    and remote frames are not dispatched (the cache's monitor counts them).
    """

    def __init__(self, network: canopen.Network) -> None:
        self.network = network
        self.errors = 0

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return
        try:
            self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        except Exception:  # a subscriber's bug must not stop the receive thread
            self.errors += 1


class DriveSlot:
    """What the bus last said about one drive."""

    __slots__ = (
        "emcy_code",
        "heartbeat_state",
        "heartbeat_wall_s",
        "position_counts",
        "position_sync",
        "status_sync",
        "statusword",
        "torque_permille",
        "velocity_mrad_s",
    )

    def __init__(self) -> None:
        self.statusword = 0
        self.torque_permille = 0
        self.velocity_mrad_s = 0
        self.status_sync = -1
        self.position_counts = 0
        self.position_sync = -1
        self.heartbeat_wall_s = math.nan
        self.heartbeat_state = -1
        self.emcy_code = 0


class BusCache:
    """Decoders for every frame the controller consumes, and the counters of what it dropped."""

    def __init__(self) -> None:
        self.sync_index = -1  # index of the last SYNC the master sent
        self.drives = {i: DriveSlot() for i in p.DRIVE_IDS}
        # sensor values in physical units and the SYNC index they answered
        self.sensor_values: dict[int, tuple[float, ...]] = {}
        self.sensor_sync = dict.fromkeys(p.SENSOR_IDS, -1)
        self.heartbeat_wall_s = dict.fromkeys(p.ALL_IDS, math.nan)
        self.heartbeat_state = dict.fromkeys(p.ALL_IDS, -1)
        self.frames_received = 0  # every frame seen (after the decoders ran)
        self.malformed = 0
        self.implausible = 0
        self.unknown = 0
        self.error_frames = 0
        self.callback_errors = 0
        self.emcy_events: list[tuple[int, int]] = []  # (node, code), bounded
        self.extended_frames = 0  # 29-bit frames seen (never decoded)
        self.foreign_frames = 0  # frames on our own COB-IDs that we did not send
        self.foreign_master = ""  # latched: the first such frame, as a fault text
        # NMT supervision (see arm_nmt): seen OPERATIONAL since, and the latched fault text
        self.nmt_armed = False
        self.seen_operational = dict.fromkeys(p.ALL_IDS, False)
        self.nmt_fault = dict.fromkeys(p.ALL_IDS, "")
        # sensor EMCY: node -> (fault text, hard), "" when none
        self.sensor_emcy = dict.fromkeys(p.SENSOR_IDS, "")
        self.sensor_emcy_hard = dict.fromkeys(p.SENSOR_IDS, False)
        # frames the controller sent / echoes seen, per COB-ID (written by one thread each)
        self.sent = [0] * COB_ID_SPACE
        self.echoed = [0] * COB_ID_SPACE
        self._watched = bytearray(COB_ID_SPACE)  # our RPDO, SYNC, NMT COB-IDs
        # the bus echoes our own frames with is_rx set (udp_multicast's loopback): the backend
        # says so; otherwise a frame marked received on our COB-IDs is never ours
        self.echoes_marked_rx = False
        self._lock = threading.Lock()
        self._known: set[int] = set()
        self._own: set[int] = set()
        self._tpdo1 = {p.drive_tpdo1(i).cob_id: i for i in p.DRIVE_IDS}
        self._tpdo2 = {p.drive_tpdo2(i).cob_id: i for i in p.DRIVE_IDS}
        self._sensor = {lay.cob_id: nid for nid, lay in p.SENSOR_TPDOS.items()}
        self._codec_tpdo1 = p.drive_tpdo1(1).codec
        self._codec_tpdo2 = p.drive_tpdo2(1).codec

    # --- subscription table ------------------------------------------------------------------
    def handlers(self) -> dict[int, FrameHandler]:
        """COB-ID -> callback(can_id, data, timestamp) for canopen's Network.subscribe."""
        table: dict[int, FrameHandler] = {}
        for cob in self._tpdo1:
            table[cob] = self._on_drive_tpdo1
        for cob in self._tpdo2:
            table[cob] = self._on_drive_tpdo2
        for cob in self._sensor:
            table[cob] = self._on_sensor
        for nid in p.ALL_IDS:
            table[p.HEARTBEAT_BASE + nid] = self._on_heartbeat
            table[p.EMCY_BASE + nid] = self._on_emcy
        self._known = set(table) | {p.SYNC_COB_ID}
        self._known |= {p.SDO_TX_BASE + n for n in p.ALL_IDS}
        self._known |= {p.SDO_RX_BASE + n for n in p.ALL_IDS}
        self._known |= {p.drive_rpdo1(n).cob_id for n in p.DRIVE_IDS}
        self._known |= {p.drive_rpdo2(n).cob_id for n in p.DRIVE_IDS}
        self._known.add(0x000)  # NMT
        master_hb = p.HEARTBEAT_BASE + p.MASTER_NODE_ID
        self._known.add(master_hb)
        watched = {p.SYNC_COB_ID, 0x000}
        watched |= {p.drive_rpdo1(n).cob_id for n in p.DRIVE_IDS}
        watched |= {p.drive_rpdo2(n).cob_id for n in p.DRIVE_IDS}
        for cob in watched:
            self._watched[cob] = 1
        self._own = watched | {p.SDO_RX_BASE + n for n in p.ALL_IDS} | {master_hb}
        return table

    def count_sent(self, cob_id: int) -> None:
        """The controller sent a frame on *cob_id* (before sending it; the tick's thread)."""
        self.sent[cob_id] += 1

    def arm_nmt(self) -> None:
        """The master has started the nodes: supervise their NMT state from now on."""
        for nid in p.ALL_IDS:
            self.seen_operational[nid] = False
            self.nmt_fault[nid] = ""
        self.nmt_armed = True

    def _own_frame(self, msg: can.Message) -> None:
        """A frame on one of our COB-IDs: our echo, or another master's (receive thread)."""
        cob = msg.arbitration_id
        if not self._watched[cob]:
            return  # SDO requests and our heartbeat: not judged
        if not msg.is_rx:
            return  # our echo, marked so by the bus
        if self.echoes_marked_rx and self.echoed[cob] < self.sent[cob]:
            self.echoed[cob] += 1  # the bus echoes ours as received: matched by count
            return
        self.foreign_frames += 1
        if not self.foreign_master:
            self.foreign_master = (
                f"another master on the bus (frame on 0x{cob:03X}, the controller's own "
                "COB-ID, not sent by this controller)"
            )

    def monitor(self) -> can.Listener:
        """A bus-wide listener that counts unknown identifiers and error frames."""
        cache = self

        class _Monitor(can.Listener):
            def on_message_received(self, msg: can.Message) -> None:
                if msg.is_extended_id:
                    cache.frames_received += 1
                    cache.extended_frames += 1
                    return
                if msg.arbitration_id in cache._own:
                    # our own SYNC, RPDOs, SDO requests, NMT (receive_own_messages), or not
                    cache._own_frame(msg)
                    return
                cache.frames_received += 1
                if msg.is_error_frame:
                    cache.error_frames += 1
                elif msg.arbitration_id not in cache._known:
                    cache.unknown += 1

            def on_error(self, exc: Exception) -> None:
                cache.callback_errors += 1

        return _Monitor()

    # --- decoders (receive thread) ------------------------------------------------------------
    def _on_drive_tpdo1(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = self._tpdo1[can_id]
        if len(data) != self._codec_tpdo1.size:
            self.malformed += 1
            return
        sw, torque, vel = self._codec_tpdo1.unpack(data)
        slot = self.drives[nid]
        slot.statusword, slot.torque_permille, slot.velocity_mrad_s = sw, torque, vel
        slot.status_sync = self.sync_index

    def _on_drive_tpdo2(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = self._tpdo2[can_id]
        if len(data) != self._codec_tpdo2.size:
            self.malformed += 1
            return
        slot = self.drives[nid]
        slot.position_counts = self._codec_tpdo2.unpack(data)[0]
        slot.position_sync = self.sync_index

    def _on_sensor(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = self._sensor[can_id]
        layout = p.SENSOR_TPDOS[nid]
        if len(data) != layout.length:
            self.malformed += 1
            return
        raw = layout.codec.unpack(data)
        values = _scale(nid, raw)
        if values is None:
            self.implausible += 1
            return
        self.sensor_values[nid] = values
        self.sensor_sync[nid] = self.sync_index

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - p.HEARTBEAT_BASE
        if len(data) != 1:
            self.malformed += 1
            return
        self.heartbeat_wall_s[nid] = time.monotonic()
        state = data[0] & 0x7F
        self.heartbeat_state[nid] = state
        if not self.nmt_armed:
            return
        if state == p.NMT_OPERATIONAL:
            self.seen_operational[nid] = True
        elif self.seen_operational[nid] and not self.nmt_fault[nid]:
            name = p.NMT_STATE_NAMES.get(state, f"NMT state 0x{state:02X}")
            self.nmt_fault[nid] = f"left NMT Operational ({name})"

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - p.EMCY_BASE
        if len(data) != 8:
            self.malformed += 1
            return
        code = int.from_bytes(data[0:2], "little")
        if nid in self.drives:
            self.drives[nid].emcy_code = code
        elif code == 0:  # error reset / no error
            self.sensor_emcy[nid] = ""
            self.sensor_emcy_hard[nid] = False
        else:
            register = data[2]
            self.sensor_emcy_hard[nid] = sensor_emcy_hard(register)
            self.sensor_emcy[nid] = f"emergency 0x{code:04X} (error register 0x{register:02X})"
        with self._lock:
            if len(self.emcy_events) < 1000:
                self.emcy_events.append((nid, code))


def _scale(nid: int, raw: tuple[int, ...]) -> tuple[float, ...] | None:
    """Physical values (degrees, N, m) of a sensor TPDO, or None when impossible."""
    if nid == p.INCLINOMETER_ID:
        tx, ty = raw[0] * p.ANGLE_SCALE_DEG, raw[1] * p.ANGLE_SCALE_DEG
        return (tx, ty) if abs(tx) <= 90.0 and abs(ty) <= 180.0 else None
    if nid == p.LOAD_CELL_ID:
        vals = tuple(v * p.LOAD_SCALE_N for v in raw)
        return vals if min(vals) > -100.0 else None
    if nid == p.SHIP_MOTION_ID:
        vals = tuple(v * p.SHIP_SCALE_DEG for v in raw)
        return vals if abs(vals[0]) <= 90.0 and abs(vals[1]) <= 90.0 else None
    if nid == p.CRANE_ENCODER_ID:
        hoist = raw[0] * p.HOIST_SCALE_M
        vals = (hoist, raw[1] * p.CRANE_ANGLE_SCALE_DEG, raw[2] * p.CRANE_ANGLE_SCALE_DEG)
        return vals if hoist > 0.0 else None
    return None
