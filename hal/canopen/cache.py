"""Latest-value cache of the rig's CAN traffic, filled by receive callbacks (never by the tick).

Each TPDO's values are decoded on arrival (in python-can's notifier thread) into preallocated
slots with the index of the last SYNC the master had sent, so the tick can turn it into a sample
time on its own clock and judge its age. A frame with the wrong length or an impossible value is
counted and dropped; a frame nobody expects is counted as unknown. Nothing here raises into the
receive thread.
"""

from __future__ import annotations

import math
import threading
import time

import can

from hal.canopen import profile as p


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
        self._lock = threading.Lock()
        self._known: set[int] = set()
        self._own: set[int] = set()
        self._tpdo1 = {p.drive_tpdo1(i).cob_id: i for i in p.DRIVE_IDS}
        self._tpdo2 = {p.drive_tpdo2(i).cob_id: i for i in p.DRIVE_IDS}
        self._sensor = {lay.cob_id: nid for nid, lay in p.SENSOR_TPDOS.items()}
        self._codec_tpdo1 = p.drive_tpdo1(1).codec
        self._codec_tpdo2 = p.drive_tpdo2(1).codec

    # --- subscription table ------------------------------------------------------------------
    def handlers(self) -> dict[int, object]:
        """COB-ID -> callback(can_id, data, timestamp) for canopen's Network.subscribe."""
        table: dict[int, object] = {}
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
        self._own = {p.SYNC_COB_ID, 0x000}
        self._own |= {p.SDO_RX_BASE + n for n in p.ALL_IDS}
        self._own |= {p.drive_rpdo1(n).cob_id for n in p.DRIVE_IDS}
        self._own |= {p.drive_rpdo2(n).cob_id for n in p.DRIVE_IDS}
        return table

    def monitor(self) -> can.Listener:
        """A bus-wide listener that counts unknown identifiers and error frames."""
        cache = self

        class _Monitor(can.Listener):
            def on_message_received(self, msg: can.Message) -> None:
                if msg.arbitration_id in cache._own:
                    return  # our own SYNC, RPDOs, SDO requests, NMT (receive_own_messages)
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
        self.heartbeat_state[nid] = data[0] & 0x7F

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - p.EMCY_BASE
        if len(data) != 8:
            self.malformed += 1
            return
        code = int.from_bytes(data[0:2], "little")
        if nid in self.drives:
            self.drives[nid].emcy_code = code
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
