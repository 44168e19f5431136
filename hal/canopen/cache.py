"""Latest-value cache of the rig's CAN traffic, filled by receive callbacks (never by the tick).

Each TPDO's values are decoded on arrival (in python-can's notifier thread), by a decoder
prepared from the compiled bus layout (:mod:`hal.canopen.bus_layout`: the PDO's
``struct.Struct``, where each signal sits, its SI scale and offset), into preallocated slots
with the index of the last SYNC the master had sent, so the tick can turn it into a sample
time on its own clock and judge its age. Drive values are kept in SI units (drum rad, rad/s,
N m); a sensor node's values as one tuple in SI units in the order of :data:`SENSOR_ORDER`.
A frame with the wrong length or an impossible value (:data:`PLAUSIBLE`) is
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
from hal.canopen.bus_layout import BusLayout, CompiledPdo, NodeLayout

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
NMT_HARD_ROLES = frozenset({"load_cell"})
COB_ID_SPACE = 0x800

# the order of a sensor node's values in BusCache.sensor_values (what the tick copies)
SENSOR_ORDER: dict[str, tuple[str, ...]] = {
    "inclinometer": ("theta_x", "theta_y"),
    "load_cell": ("tension_1", "tension_2", "tension_3", "lift_tension"),
    "ship_motion": ("roll", "pitch", "roll_rate", "pitch_rate"),
    "crane_encoder": ("hoist", "slew", "luff"),
}
_DEG = math.pi / 180.0
# a value outside [low, high] (SI) is impossible: the frame is counted and dropped (NaN too)
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "theta_x": (-90.0 * _DEG, 90.0 * _DEG),
    "theta_y": (-180.0 * _DEG, 180.0 * _DEG),
    **dict.fromkeys(
        ("tension_1", "tension_2", "tension_3", "lift_tension"),
        (math.nextafter(-100.0, 0.0), math.inf),  # a cell reading below -100 N is broken
    ),
    "roll": (-90.0 * _DEG, 90.0 * _DEG),
    "pitch": (-90.0 * _DEG, 90.0 * _DEG),
    "roll_rate": (-math.inf, math.inf),
    "pitch_rate": (-math.inf, math.inf),
    "hoist": (math.nextafter(0.0, 1.0), math.inf),  # a lifting-cable length is > 0
    "slew": (-math.inf, math.inf),
    "luff": (-math.inf, math.inf),
}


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
    """What the bus last said about one drive (values in SI units at the drum)."""

    __slots__ = (
        "emcy_code",
        "position_rad",
        "position_sync",
        "status_sync",
        "statusword",
        "torque_n_m",
        "velocity_rad_s",
    )

    def __init__(self) -> None:
        self.statusword = 0
        self.torque_n_m = 0.0
        self.velocity_rad_s = 0.0
        self.status_sync = -1
        self.position_rad = 0.0
        self.position_sync = -1
        self.emcy_code = 0


class DriveDecoder:
    """The receive callback (:meth:`on_frame`) of one drive TPDO: unpack, scale, store in the
    drive's slot.

    Positions of the signals in the payload are prepared (-1: not in this PDO), so the call
    does no lookups beyond attribute reads.
    """

    __slots__ = (
        "cache",
        "codec",
        "i_position",
        "i_status",
        "i_torque",
        "i_velocity",
        "position_offset",
        "position_scale",
        "size",
        "slot",
        "torque_offset",
        "torque_scale",
        "velocity_offset",
        "velocity_scale",
    )

    def __init__(self, cache: BusCache, slot: DriveSlot, pdo: CompiledPdo) -> None:
        self.cache = cache
        self.slot = slot
        self.codec = pdo.codec
        self.size = pdo.codec.size
        signals = pdo.signals
        self.i_status = signals.index("statusword") if "statusword" in signals else -1
        self.i_position = signals.index("position") if "position" in signals else -1
        self.i_velocity = signals.index("velocity") if "velocity" in signals else -1
        self.i_torque = signals.index("torque") if "torque" in signals else -1
        self.set_scales(pdo)

    def set_scales(self, pdo: CompiledPdo) -> None:
        """Take the scales of *pdo* (the same PDO, e.g. once the rated torque is known)."""
        sc, off = pdo.scales, pdo.offsets
        self.position_scale = sc[self.i_position] if self.i_position >= 0 else 0.0
        self.position_offset = off[self.i_position] if self.i_position >= 0 else 0.0
        self.velocity_scale = sc[self.i_velocity] if self.i_velocity >= 0 else 0.0
        self.velocity_offset = off[self.i_velocity] if self.i_velocity >= 0 else 0.0
        self.torque_scale = sc[self.i_torque] if self.i_torque >= 0 else 0.0
        self.torque_offset = off[self.i_torque] if self.i_torque >= 0 else 0.0

    def on_frame(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != self.size:
            self.cache.malformed += 1
            return
        raw = self.codec.unpack(data)
        slot = self.slot
        sync = self.cache.sync_index
        if self.i_velocity >= 0:
            slot.velocity_rad_s = raw[self.i_velocity] * self.velocity_scale + self.velocity_offset
        if self.i_torque >= 0:
            slot.torque_n_m = raw[self.i_torque] * self.torque_scale + self.torque_offset
        if self.i_position >= 0:
            slot.position_rad = raw[self.i_position] * self.position_scale + self.position_offset
            slot.position_sync = sync
        if self.i_status >= 0:
            slot.statusword = raw[self.i_status]
            slot.status_sync = sync


class SensorDecoder:
    """The receive callback (:meth:`on_frame`) of one sensor TPDO: unpack, scale, check
    plausibility, publish the node's values (one tuple in SENSOR_ORDER).

    Prepared for the common shapes, so a frame costs what the fixed-layout decoder did: one
    scale for every value and no offsets (a multiply per value), one plausible range for every
    value (``min``/``max``), a node's only TPDO already in SENSOR_ORDER (published as is).
    Otherwise the general path: per-value scale and offset, a check of the bounded values
    only, and a node's values assembled from its TPDOs, published once every one has arrived.
    """

    __slots__ = (
        "bounded",
        "cache",
        "codec",
        "dest",
        "direct",
        "high",
        "k",
        "low",
        "nid",
        "offsets",
        "scale",
        "scales",
        "size",
        "state",
        "uniform_bounds",
    )

    def __init__(self, cache: BusCache, state: _SensorState, k: int, pdo: CompiledPdo) -> None:
        order = SENSOR_ORDER[state.role]
        self.cache = cache
        self.state = state
        self.k = k  # which of the node's TPDOs
        self.nid = state.nid
        self.codec = pdo.codec
        self.size = pdo.codec.size
        self.dest = tuple(order.index(sig) for sig in pdo.signals)
        self.direct = len(state.syncs) == 1 and pdo.signals == order
        bounds = [PLAUSIBLE[sig] for sig in pdo.signals]
        floats = any(e.code in "fd" for e in pdo.entries)  # may carry NaN / inf
        self.uniform_bounds = not floats and len(set(bounds)) == 1
        self.low, self.high = bounds[0]
        self.bounded = tuple(
            (i, lo, hi)
            for i, (lo, hi) in enumerate(bounds)
            if floats or math.isfinite(lo) or math.isfinite(hi)
        )
        self.set_scales(pdo)

    def set_scales(self, pdo: CompiledPdo) -> None:
        self.scales, self.offsets = pdo.scales, pdo.offsets
        one = len(set(pdo.scales)) == 1 and not any(pdo.offsets)
        self.scale = pdo.scales[0] if one else math.nan  # NaN: use scales and offsets

    def on_frame(self, can_id: int, data: bytearray, timestamp: float) -> None:
        cache = self.cache
        if len(data) != self.size:
            cache.malformed += 1
            return
        raw = self.codec.unpack(data)
        s = self.scale
        if s == s:  # one scale, no offsets
            v = tuple([r * s for r in raw])
        else:
            v = tuple([r * k + o for r, k, o in zip(raw, self.scales, self.offsets, strict=False)])
        if self.uniform_bounds:
            if not (self.low <= min(v) and max(v) <= self.high):
                cache.implausible += 1
                return
        else:
            for i, lo, hi in self.bounded:
                if not lo <= v[i] <= hi:
                    cache.implausible += 1
                    return
        if self.direct:
            cache.sensor_values[self.nid] = v
            cache.sensor_sync[self.nid] = cache.sync_index
            return
        values = self.state.values
        for pos, x in zip(self.dest, v, strict=False):
            values[pos] = x
        syncs = self.state.syncs
        syncs[self.k] = cache.sync_index
        oldest = min(syncs)  # the node's sample time: its oldest TPDO's SYNC
        if oldest >= 0 or len(syncs) == 1:  # published once every TPDO of the node arrived
            cache.sensor_values[self.nid] = tuple(values)
            cache.sensor_sync[self.nid] = oldest


class _SensorState:
    """A sensor node's values being assembled from its TPDOs (receive thread only)."""

    __slots__ = ("nid", "role", "syncs", "values")

    def __init__(self, node: NodeLayout) -> None:
        self.nid = node.node_id
        self.role = node.role
        self.values = [math.nan] * len(SENSOR_ORDER[node.role])
        self.syncs = [-1] * len(node.tpdos)


class BusCache:
    """Decoders for every frame the controller consumes, and the counters of what it dropped.

    :param layout: the compiled bus (node ids, PDOs, scales); :meth:`set_scales` takes a layout
        with the rated torques filled in at configure.
    :param heartbeat_now: the heartbeat clock's ``now`` (:mod:`hal.canopen.heartbeat_clock`):
        each node's heartbeat is stamped with it in :attr:`heartbeat_s`.
    """

    def __init__(
        self, layout: BusLayout, heartbeat_now: Callable[[], float] = time.monotonic
    ) -> None:
        self._heartbeat_now = heartbeat_now
        self.layout = layout
        self.drive_ids = tuple(d.node_id for d in layout.drives)
        self.sensor_ids = tuple(n.node_id for n in layout.sensors.values())
        self.all_ids = layout.node_ids
        self.sync_cob_id = layout.sync_cob_id
        self.master_node_id = layout.master_node_id
        self.nmt_hard_nodes = frozenset(n.node_id for n in layout.nodes if n.role in NMT_HARD_ROLES)
        self.sync_index = -1  # index of the last SYNC the master sent
        self.drives = {i: DriveSlot() for i in self.drive_ids}
        # sensor values in SI units (SENSOR_ORDER) and the SYNC index they answered
        self.sensor_values: dict[int, tuple[float, ...]] = {}
        self.sensor_sync = dict.fromkeys(self.sensor_ids, -1)
        # when each node's last heartbeat arrived, on the heartbeat clock (NaN: never)
        self.heartbeat_s = dict.fromkeys(self.all_ids, math.nan)
        self.heartbeat_state = dict.fromkeys(self.all_ids, -1)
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
        self.seen_operational = dict.fromkeys(self.all_ids, False)
        self.nmt_fault = dict.fromkeys(self.all_ids, "")
        # sensor EMCY: node -> (fault text, hard), "" when none
        self.sensor_emcy = dict.fromkeys(self.sensor_ids, "")
        self.sensor_emcy_hard = dict.fromkeys(self.sensor_ids, False)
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
        self._decoders: dict[int, DriveDecoder | SensorDecoder] = {}
        for d in layout.drives:
            for pdo in d.tpdos:
                self._decoders[pdo.cob_id] = DriveDecoder(self, self.drives[d.node_id], pdo)
        for node in layout.sensors.values():
            state = _SensorState(node)
            for k, pdo in enumerate(node.tpdos):
                self._decoders[pdo.cob_id] = SensorDecoder(self, state, k, pdo)
        self._rpdo_cob_ids = {pdo.cob_id for d in layout.drives for pdo in d.rpdos}

    def set_scales(self, layout: BusLayout) -> None:
        """Take the scales of *layout*: the same bus with the rated torques read at configure
        (before any TPDO is decoded with them: the nodes are pre-operational)."""
        for node in layout.nodes:
            for pdo in node.tpdos:
                self._decoders[pdo.cob_id].set_scales(pdo)
        self.layout = layout

    # --- subscription table ------------------------------------------------------------------
    def handlers(self) -> dict[int, FrameHandler]:
        """COB-ID -> callback(can_id, data, timestamp) for canopen's Network.subscribe."""
        # bound methods: canopen calls them faster than a callable instance
        table: dict[int, FrameHandler] = {cob: d.on_frame for cob, d in self._decoders.items()}
        for nid in self.all_ids:
            table[p.HEARTBEAT_BASE + nid] = self._on_heartbeat
            table[p.EMCY_BASE + nid] = self._on_emcy
        self._known = set(table) | {self.sync_cob_id}
        self._known |= {p.SDO_TX_BASE + n for n in self.all_ids}
        self._known |= {p.SDO_RX_BASE + n for n in self.all_ids}
        self._known |= self._rpdo_cob_ids
        self._known.add(0x000)  # NMT
        master_hb = p.HEARTBEAT_BASE + self.master_node_id
        self._known.add(master_hb)
        watched = {self.sync_cob_id, 0x000} | self._rpdo_cob_ids
        for cob in watched:
            self._watched[cob] = 1
        self._own = watched | {p.SDO_RX_BASE + n for n in self.all_ids} | {master_hb}
        return table

    def count_sent(self, cob_id: int) -> None:
        """The controller sent a frame on *cob_id* (before sending it; the tick's thread)."""
        self.sent[cob_id] += 1

    def arm_nmt(self) -> None:
        """The master has started the nodes: supervise their NMT state from now on."""
        for nid in self.all_ids:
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

    # --- decoders (receive thread): DriveDecoder / SensorDecoder per TPDO, and these ----------
    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - p.HEARTBEAT_BASE
        if len(data) != 1:
            self.malformed += 1
            return
        self.heartbeat_s[nid] = self._heartbeat_now()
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
