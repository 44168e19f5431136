"""The common emulated CANopen device node (drives and sensor nodes build on it).

:class:`DeviceNode` is a canopen ``LocalNode`` (so SDO upload/download, NMT commands, boot-up
and heartbeat are canopen's own protocol code) with what ``LocalNode`` lacks for a device on a
SYNC-driven bus (docs/architecture.md, the emulated devices). What the device is comes from one
node of a compiled bus file (:class:`~hal.canopen.bus_layout.NodeLayout`): its node id, its
object dictionary read from the node's EDS or DCF (the vendor's objects included, so an SDO
read of any of them answers with its default), its PDOs as that file defines them (every
0x1400/0x1600 and 0x1800/0x1A00 pair present, with their default COB-IDs, transmission types
and mappings), and which signal each mapped object carries (the subclasses encode the plant's
values with the bus file's scaling).

* synchronous TPDOs: the rig calls :meth:`DeviceNode.sync_apply` and
  :meth:`DeviceNode.sync_frames` on every SYNC; a TPDO goes out only in NMT OPERATIONAL, on
  every n-th SYNC of its transmission type (1..240; the first SYNC after the node became
  operational sends), packed with a ``struct`` codec built from the mapped objects' data types
  whenever the mapping changes (a mapping of objects ``struct`` cannot pack is packed object by
  object);
* PDO settings written over SDO (COB-ID, valid bit, transmission type, mapping) take effect at
  once; mapping entries are checked (mappable object, <= 64 bits) and refused with an SDO abort;
  a mapping the EDS gives as read-only (a fixed mapping) is refused as a real device refuses it,
  abort 0x06010002 (attempt to write a read-only object: canopen's SDO server);
* RPDOs: decoded in OPERATIONAL only (otherwise counted as ignored), a wrong length is counted
  and dropped (never raised); the values are written to ``data_store`` too, so an SDO read sees
  them; synchronous RPDOs (type <= 240) take effect at the next SYNC, event ones at once;
* an SDO read of a value the device measures returns the current value (read callback);
* NMT reset node / reset communication restores the defaults, sends boot-up and restarts the
  heartbeat (``NmtSlave`` alone stays in INITIALISING); SDO requests are ignored in STOPPED;
* faults: ``silenced`` (receives nothing, sends nothing: no PDO, heartbeat, SDO answer, EMCY),
  ``quiet`` (the bus is quiet: sends nothing, still receives), and emergencies (EMCY frame per
  CiA 301 ``EmcyProducer.send``, error register 0x1001);
* communication supervision (CiA 301), judged by :meth:`DeviceNode.supervise` (the rig's
  supervision thread calls it on the wall clock; a lockstep rig at each SYNC on simulated
  time): the heartbeat consumer (0x1016: each entry's node
  must beat within its consumer time once its first heartbeat was seen) and the RPDO deadline
  (0x1400.. sub 5, event timer: a synchronous RPDO must have *taken effect* at a SYNC within
  it, so a master that stops sending SYNC trips it too; armed by the first RPDO in
  OPERATIONAL). A miss sends EMCY 0x8130 (heartbeat) or 0x8250 (RPDO timeout), sets the
  communication bit of 0x1001 and calls :meth:`DeviceNode.on_connection_lost`; the next
  heartbeat / RPDO re-arms it and sends EMCY "no error";
* the heartbeat runs on :attr:`DeviceNode.heartbeat_clock` (:mod:`hal.canopen.heartbeat_clock`),
  both the node's own (producer) and the consumer's stamps: the wall clock by default, a
  lockstep run's simulated time when the rig is given its stepped clock.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import can
import canopen.network
from canopen import LocalNode
from canopen.nmt import COMMAND_TO_STATE
from canopen.objectdictionary import ObjectDictionary, ODVariable
from canopen.sdo import SdoAbortedError

from hal.canopen import profile as p
from hal.canopen.bus_layout import STRUCT_CODES, NodeLayout, load_od
from hal.canopen.heartbeat_clock import WALL_CLOCK, HeartbeatClock
from sim_plant.plant import Plant

log = logging.getLogger(__name__)

Key = tuple[int, int]
NOT_VALID = 1 << 31
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_TOO_LONG = 0x06040042
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_TOO_LOW = 0x06090032

STALE_PERIODS = 2.0  # a sample older than delay + this many periods: the sensor has stopped
NAN = float("nan")


MAX_PDOS = 512  # CiA 301: 0x1400..0x15FF / 0x1800..0x19FF


def error_register_for(code: int) -> int:
    """CiA 301 error register (0x1001) bits for an emergency error code."""
    reg = 0x01  # generic error
    group = code >> 12
    if group == 0x2:
        reg |= 0x02  # current
    elif group == 0x3:
        reg |= 0x04  # voltage
    elif group == 0x4:
        reg |= 0x08  # temperature
    elif code >> 8 in (0x81, 0x82):
        reg |= 0x10  # communication
    elif code >> 8 == 0xFF:
        reg |= 0x80  # manufacturer specific
    return reg


class _NullTask:
    """Stands in for the heartbeat task while the node may not transmit."""

    def stop(self) -> None:
        pass

    def update(self, data: bytes) -> None:
        pass


class _Gate:
    """The network as the node's canopen services see it: nothing gets out while muted."""

    def __init__(self, node: DeviceNode) -> None:
        self._node = node

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self._node.transmit(((can_id, bytes(data)),), count_as_pdo=False)

    def send_periodic(self, can_id: int, data: bytes, period: float, remote: bool = False):
        """The heartbeat, on the node's heartbeat clock (a thread on the wall clock, not the
        kernel's CAN_BCM, which some kernels lack)."""
        if self._node.muted:
            return _NullTask()
        bus = self._node.network.bus
        assert bus is not None  # a node's network has its bus (EmulatedRig builds it on one)
        return self._node.heartbeat_clock.start_periodic(bus, can_id, data, period)

    def __getattr__(self, name: str):
        return getattr(self._node.network, name)


@dataclass
class PdoChannel:
    """One PDO as configured now (from ``data_store`` / the EDS defaults)."""

    number: int  # 1-based
    cob_id: int
    valid: bool
    trans_type: int
    objects: tuple[tuple[int, int, int], ...]
    length: int  # bytes
    codec: struct.Struct | None  # the mapped objects' types; None: packed object by object
    keys: tuple[Key, ...]
    counter: int = 0
    deadline_s: float = 0.0  # RPDO: event timer (sub 5) as a timeout; 0: not monitored
    last_wall: float = NAN  # RPDO: when it last took effect (rpdo_clock); NaN: not armed

    @property
    def synchronous(self) -> bool:
        return self.trans_type <= 240

    def reset_counter(self) -> None:
        self.counter = max(1, self.trans_type) - 1 if self.synchronous else 0


class DeviceNode(LocalNode):
    """One emulated device: a canopen ``LocalNode`` that keeps the rig's bus protocol.

    Subclasses fill :attr:`image` (the measured values by (index, subindex), in the device's
    counts) in :meth:`refresh`, list the keys of values that are unavailable now in
    :attr:`stale`, and take written values in :meth:`apply_values` / :meth:`write_app`.

    :param layout: the node in the compiled bus file (node id, EDS, signals and scaling).
    :param od: its object dictionary (default: read from ``layout.eds_path`` for this node).
    """

    image_keys: frozenset[Key] = frozenset()
    id: int  # set by canopen's BaseNode (which allows None there), always a node id here

    def __init__(
        self,
        layout: NodeLayout,
        plant: Plant,
        lock: threading.RLock,
        od: ObjectDictionary | None = None,
    ) -> None:
        if od is None:
            od = load_od(layout.eds_path, layout.node_id)
        super().__init__(layout.node_id, od)
        self.layout = layout
        self.plant = plant
        self.lock = lock
        # the PDOs the dictionary defines: numbers (1-based) with a communication and a mapping
        # parameter (a vendor's file may define more than the bus file uses)
        self.rpdo_numbers = self._pdo_numbers(0x1400, 0x1600)
        self.tpdo_numbers = self._pdo_numbers(0x1800, 0x1A00)
        self.image: dict[Key, int | float] = dict.fromkeys(self.image_keys, 0)
        self.stale: set[Key] = set()
        self.silenced = False
        self.quiet = False
        self.emergency_code = 0
        # counters
        self.syncs = 0
        self.tpdos_sent = 0
        self.tpdos_skipped = 0  # due but a mapped value was unavailable
        self.rpdos_received = 0
        self.rpdos_bad_length = 0
        self.rpdos_rejected = 0  # right length, value refused (e.g. an unsupported mode)
        self.rpdos_ignored = 0  # not OPERATIONAL
        self.frames_dropped = 0  # not sent: silenced / bus quiet
        self.send_errors = 0
        self._pending: dict[int, list[tuple[Key, int]]] = {}
        self.rpdos: list[PdoChannel] = []
        self.tpdos: list[PdoChannel] = []
        self._rpdo_by_number: dict[int, PdoChannel] = {}
        self._rpdo_by_cob: dict[int, PdoChannel] = {}
        self._subscribed: set[int] = set()
        # heartbeat consumer (0x1016): node id -> consumer time (s); last heartbeat (on the
        # heartbeat clock)
        self.consumed: dict[int, float] = {}
        self._heartbeat_seen: dict[int, float] = {}
        self._hb_subscribed: set[int] = set()
        # the heartbeats' clock (producer and consumer) and the RPDO deadline's: the wall
        # clock, or a lockstep rig's simulated time (set by EmulatedRig before boot)
        self.heartbeat_clock: HeartbeatClock = WALL_CLOCK
        self.rpdo_clock: Callable[[], float] = time.monotonic
        self.comm_error_code = 0  # the communication error (EMCY) now signalled, 0: none
        self.heartbeat_losses = 0
        self.rpdo_timeouts = 0
        self.add_read_callback(self._on_read)
        self.add_write_callback(self._on_write)
        self._load_pdo_config()
        self._load_consumers()

    # --- network ---------------------------------------------------------------------------
    def associate_network(self, network: canopen.network.Network) -> None:
        if self.has_network():
            raise RuntimeError("Node is already associated with a network")
        self.network = network
        # the services' network: the gate overrides sending and forwards the rest to it
        gate = cast(canopen.network.Network, _Gate(self))
        self.sdo.network = gate
        self.nmt.network = gate
        self.emcy.network = gate
        self.tpdo.network = network
        self.rpdo.network = network
        network.subscribe(self.sdo.rx_cobid, self._on_sdo)
        network.subscribe(0, self._on_nmt)
        self._resubscribe_rpdos()
        self._resubscribe_heartbeats()

    def remove_network(self) -> None:
        if not self.has_network():
            return
        self.nmt.stop_heartbeat()
        net = self.network
        net.unsubscribe(self.sdo.rx_cobid, self._on_sdo)
        net.unsubscribe(0, self._on_nmt)
        for cob in self._subscribed:
            net.unsubscribe(cob, self._on_rpdo)
        self._subscribed.clear()
        for cob in self._hb_subscribed:
            net.unsubscribe(cob, self._on_heartbeat)
        self._hb_subscribed.clear()
        uninit = canopen.network._UNINITIALIZED_NETWORK
        self.network = uninit
        for service in (self.sdo, self.tpdo, self.rpdo, self.nmt, self.emcy):
            service.network = uninit

    @property
    def muted(self) -> bool:
        return self.silenced or self.quiet

    def transmit(self, frames, count_as_pdo: bool = True) -> None:
        """Send (cob_id, data) frames unless muted; bus errors are counted, never raised."""
        if not frames:
            return
        if self.muted:
            self.frames_dropped += len(frames)
            return
        net = self.network
        for cob_id, data in frames:
            try:
                net.send_message(cob_id, data)
            except (can.CanError, OSError, RuntimeError) as exc:
                self.send_errors += 1
                log.debug("node %d: send 0x%03X failed: %s", self.id, cob_id, exc)
                continue
            if count_as_pdo:
                self.tpdos_sent += 1

    # --- NMT -------------------------------------------------------------------------------
    def boot(self) -> None:
        """Power-on: boot-up message, then PRE-OPERATIONAL with the heartbeat running."""
        self.nmt.send_command(0x81)  # INITIALISING: sends the boot-up frame
        self.nmt.send_command(0x80)  # PRE-OPERATIONAL: starts the heartbeat (0x1017)

    def shutdown(self) -> None:
        """Stop the heartbeat (the node is taken off the bus)."""
        self.nmt.stop_heartbeat()

    @property
    def operational(self) -> bool:
        return self.nmt.state == "OPERATIONAL"

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.silenced or len(data) < 2:
            return
        cmd, target = data[0], data[1]
        if target not in (0, self.id) or cmd not in COMMAND_TO_STATE:
            return
        if cmd in (0x81, 0x82):
            self.reset(communication_only=cmd == 0x82)
            return
        old = self.nmt.state
        self.nmt.on_command(can_id, data, timestamp)
        new = self.nmt.state
        if new != old:
            with self.lock:
                self._nmt_changed(old, new)

    def _nmt_changed(self, old: str, new: str) -> None:
        if new == "OPERATIONAL":
            for ch in self.tpdos:
                ch.reset_counter()
        if old == "OPERATIONAL":
            self._pending.clear()
            for ch in self.rpdos:
                ch.last_wall = NAN  # RPDOs are ignored outside OPERATIONAL: not monitored
            self.left_operational()

    def reset(self, communication_only: bool = False) -> None:
        """NMT reset node (application + communication) or reset communication."""
        with self.lock:
            old = self.nmt.state
            if communication_only:
                for index in [i for i in self.data_store if 0x1000 <= i < 0x2000]:
                    del self.data_store[index]
            else:
                self.data_store.clear()
                self.reset_application()
            self._load_pdo_config()
            self._resubscribe_rpdos()
            self._load_consumers()
            self._resubscribe_heartbeats()
            self.comm_error_code = 0
            if old == "OPERATIONAL":
                self._nmt_changed(old, "INITIALISING")
        self.boot()

    def _restart_heartbeat(self) -> None:
        if self.nmt.state != "INITIALISING" and self.has_network():
            self.nmt.start_heartbeat(self._value(0x1017, 0))

    # --- faults ----------------------------------------------------------------------------
    def set_silenced(self, on: bool) -> None:
        self._set_mute(silenced=on)

    def set_quiet(self, on: bool) -> None:
        self._set_mute(quiet=on)

    def _set_mute(self, silenced: bool | None = None, quiet: bool | None = None) -> None:
        was = self.muted
        if silenced is not None:
            self.silenced = silenced
        if quiet is not None:
            self.quiet = quiet
        if self.muted and not was:
            self.nmt.stop_heartbeat()
        elif was and not self.muted:
            self._restart_heartbeat()

    def emergency(self, code: int = 0x2310) -> None:
        """Raise an emergency: error register, EMCY frame (CiA 301), subclass reaction."""
        with self.lock:
            self.emergency_code = code
            reg = error_register_for(code)
            self._store(0x1001, 0, reg)
            self.on_emergency(code)
        self.emcy.send(code, reg)

    def clear_emergency(self) -> None:
        """The emergency's cause is gone (a drive stays in FAULT until a fault reset)."""
        with self.lock:
            if not self.emergency_code:
                return
            self.emergency_code = 0
            latched = self.on_emergency_cleared()
        if not latched:
            self.error_reset()

    def error_reset(self) -> None:
        """Error register cleared, EMCY "error reset / no error" sent."""
        self._store(0x1001, 0, 0)
        self.emcy.reset(0)

    # hooks ---------------------------------------------------------------------------------
    def refresh(self) -> None:
        """Update :attr:`image` and :attr:`stale` from the plant (called under the lock)."""

    def apply_values(self, values: list[tuple[Key, int]]) -> None:
        """Take received RPDO values (under the lock)."""

    def check_values(self, values: list[tuple[Key, int]]) -> bool:
        """Whether received RPDO values are acceptable (False: the RPDO is dropped)."""
        return True

    def write_app(self, index: int, subindex: int, value) -> None:
        """An SDO download to an application object (under the lock; raise SdoAbortedError)."""

    def after_sync_apply(self) -> None:
        """After the pending synchronous RPDOs were applied at a SYNC (under the lock)."""

    def left_operational(self) -> None:
        """The node left NMT OPERATIONAL (under the lock)."""

    def reset_application(self) -> None:
        """NMT reset node: application back to power-on (under the lock)."""

    def on_emergency(self, code: int) -> None:
        """React to an emergency (under the lock)."""

    def on_emergency_cleared(self) -> bool:
        """The cause is gone; return True when the error stays latched (under the lock)."""
        return False

    def on_connection_lost(self, code: int) -> None:
        """The master's heartbeat or an RPDO deadline was missed (EMCY *code*; under the lock)."""

    # --- communication supervision (CiA 301 heartbeat consumer, RPDO deadline) --------------
    def supervise(self, now: float, since: float) -> None:
        """Judge the heartbeat consumer at time *now* of the heartbeat clock and the RPDO
        deadlines (on ``rpdo_clock``), counting no time before *since* (the rig's receive
        thread was stalled until then, so a late frame may still be queued; -inf on simulated
        time). Called under the lock."""
        if self.silenced:
            return
        lost = []
        for nid, timeout in self.consumed.items():
            last = self._heartbeat_seen.get(nid, NAN)
            if last == last and now - max(last, since) > timeout:
                self._heartbeat_seen[nid] = NAN  # disarmed until its next heartbeat
                self.heartbeat_losses += 1
                lost.append(p.EMCY_HEARTBEAT_ERROR)
        if self.operational:
            if self.rpdo_clock is not time.monotonic:
                now, since = self.rpdo_clock(), -math.inf
            for ch in self.rpdos:
                last = ch.last_wall
                if ch.deadline_s > 0 and last == last and now - max(last, since) > ch.deadline_s:
                    ch.last_wall = NAN
                    self.rpdo_timeouts += 1
                    lost.append(p.EMCY_RPDO_TIMEOUT)
        for code in lost:
            self._connection_lost(code)

    def _connection_lost(self, code: int) -> None:
        self.comm_error_code = code
        reg = error_register_for(code)
        if self.emergency_code:
            reg |= error_register_for(self.emergency_code)
        self._store(0x1001, 0, reg)
        self.on_connection_lost(code)
        self.emcy.send(code, reg)

    def _connection_back(self, code: int) -> None:
        """The heartbeat / RPDO that was missed is back: EMCY "no error" (under the lock)."""
        if self.comm_error_code != code:
            return
        self.comm_error_code = 0
        if not self.emergency_code:
            self.error_reset()

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.silenced:
            return
        nid = can_id - p.HEARTBEAT_BASE
        with self.lock:
            if nid in self.consumed:
                self._heartbeat_seen[nid] = self.heartbeat_clock.now()
                self._connection_back(p.EMCY_HEARTBEAT_ERROR)

    def _load_consumers(self, override=None) -> None:
        """0x1016 entries (node id << 16 | ms; 0 or a zero time: unused)."""
        self.consumed = {}
        if p.HEARTBEAT_CONSUMER not in self.object_dictionary:
            return
        n = self._value(p.HEARTBEAT_CONSUMER, 0, override)
        for s in range(1, n + 1):
            entry = self._value(p.HEARTBEAT_CONSUMER, s, override)
            nid, ms = (entry >> 16) & 0x7F, entry & 0xFFFF
            if nid and ms:
                self.consumed[nid] = ms / 1000.0
        self._heartbeat_seen = {n: t for n, t in self._heartbeat_seen.items() if n in self.consumed}

    def _resubscribe_heartbeats(self) -> None:
        if not self.has_network():
            return
        wanted = {p.HEARTBEAT_BASE + nid for nid in self.consumed}
        for cob in self._hb_subscribed - wanted:
            self.network.unsubscribe(cob, self._on_heartbeat)
        for cob in wanted - self._hb_subscribed:
            self.network.subscribe(cob, self._on_heartbeat)
        self._hb_subscribed = wanted

    # --- SYNC ------------------------------------------------------------------------------
    def sync_apply(self) -> None:
        """At SYNC, first: apply the synchronous RPDOs received since the last one."""
        if self.silenced:
            return
        self.syncs += 1
        if not self.operational:
            self._pending.clear()
            return
        pending = self._pending
        if pending:
            self._pending = {}
            now = self.rpdo_clock()
            for number, values in pending.items():
                self._rpdo_by_number[number].last_wall = now
                self.apply_values(values)
            self._connection_back(p.EMCY_RPDO_TIMEOUT)
        self.after_sync_apply()

    def sync_frames(self) -> list[tuple[int, bytes]]:
        """At SYNC, then: the synchronous TPDOs due now, as (cob_id, data)."""
        if self.silenced or not self.operational:
            return []
        frames = []
        refreshed = False
        for ch in self.tpdos:
            if not (ch.valid and ch.synchronous and ch.objects):
                continue
            ch.counter += 1
            if ch.counter < max(1, ch.trans_type):
                continue
            ch.counter = 0
            if not refreshed:
                self.refresh()
                refreshed = True
            if self.stale and not self.stale.isdisjoint(ch.keys):
                self.tpdos_skipped += 1
                continue
            frames.append((ch.cob_id, self._pack(ch)))
        return frames

    def _pack(self, ch: PdoChannel) -> bytes:
        image = self.image
        if ch.codec is not None:
            return ch.codec.pack(*[image[k] if k in image else self._held(k) for k in ch.keys])
        out = bytearray()
        for index, sub, bits in ch.objects:
            n = bits // 8
            try:
                obj = self._find_object(index, sub)
                if (index, sub) in image:
                    raw = obj.encode_raw(image[(index, sub)])
                else:
                    raw = self.get_data(index, sub)
            except (SdoAbortedError, ValueError, TypeError):
                raw = bytes(n)
            out += raw[:n].ljust(n, b"\0")
        return bytes(out)

    # --- RPDO ------------------------------------------------------------------------------
    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.silenced:
            return
        ch = self._rpdo_by_cob.get(can_id)
        if ch is None or not ch.valid:
            return
        if not self.operational:
            self.rpdos_ignored += 1
            return
        if len(data) != ch.length:
            self.rpdos_bad_length += 1
            return
        try:
            values = self._unpack(ch, bytes(data))
            ok = self.check_values(values)
        except Exception:  # a malformed frame must never reach the notifier thread
            log.exception("node %d: RPDO 0x%03X not decodable", self.id, can_id)
            self.rpdos_rejected += 1
            return
        if not ok:
            self.rpdos_rejected += 1
            return
        self.rpdos_received += 1
        with self.lock:
            for (index, sub), value in values:
                self._store(index, sub, value)
            if ch.synchronous:
                self._pending[ch.number] = values
            else:
                ch.last_wall = self.rpdo_clock()
                self.apply_values(values)
                self._connection_back(p.EMCY_RPDO_TIMEOUT)

    def _held(self, key: Key) -> int | float:
        """A mapped value the device does not measure: what its dictionary holds (0 if none)."""
        try:
            return self._value(*key)
        except (SdoAbortedError, ValueError, TypeError, struct.error):
            return 0

    def _unpack(self, ch: PdoChannel, data: bytes) -> list[tuple[Key, int]]:
        if ch.codec is not None:
            return list(zip(ch.keys, ch.codec.unpack(data), strict=True))
        values = []
        offset = 0
        for index, sub, bits in ch.objects:
            n = bits // 8
            chunk = data[offset : offset + n]
            offset += n
            if index < 0x1000:  # dummy mapping: skip the bytes
                continue
            values.append(((index, sub), self._find_object(index, sub).decode_raw(chunk)))
        return values

    # --- PDO configuration -----------------------------------------------------------------
    def _value(self, index: int, sub: int, override: tuple[int, int, bytes] | None = None):
        obj = self._find_object(index, sub)
        if override is not None and override[0] == index and override[1] == sub:
            return obj.decode_raw(override[2])
        return obj.decode_raw(self.get_data(index, sub))

    def _mapped_entry(self, index: int, sub: int, override=None) -> int:
        """A mapping entry (0x16xx / 0x1Axx sub n); one a vendor's file leaves without a value
        (no DefaultValue, no ParameterValue) is empty (0)."""
        try:
            return self._value(index, sub, override)
        except SdoAbortedError:
            return 0

    def _store(self, index: int, sub: int, value: int) -> None:
        obj = self._find_object(index, sub)
        self.data_store.setdefault(index, {})[sub] = obj.encode_raw(value)

    def _pdo_numbers(self, com: int, mapping: int) -> tuple[int, ...]:
        od = self.object_dictionary
        return tuple(n + 1 for n in range(MAX_PDOS) if com + n in od and mapping + n in od)

    def _codec(self, objects: tuple[tuple[int, int, int], ...]) -> struct.Struct | None:
        """The payload's ``struct`` from the mapped objects' data types (dummy entries: pad
        bytes); None when one of them is not a type ``struct`` packs at its mapped size."""
        codes = []
        for index, sub, bits in objects:
            if index < 0x1000:
                codes.append("x" * (bits // 8))
                continue
            try:
                var = self._find_object(index, sub)
            except SdoAbortedError:
                return None
            code = STRUCT_CODES.get(var.data_type or 0)
            if code is None or 8 * struct.calcsize("<" + code) != bits:
                return None
            codes.append(code)
        return struct.Struct("<" + "".join(codes))

    def _channel(self, k: int, com: int, mapping: int, override=None) -> PdoChannel:
        cob = self._value(com + k, 1, override)
        tt = self._value(com + k, 2, override)
        n = self._value(mapping + k, 0, override)
        objects = []
        for s in range(1, n + 1):
            e = self._mapped_entry(mapping + k, s, override)
            objects.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
        objects_t = tuple(objects)
        bits = sum(b for _, _, b in objects_t)
        keys = tuple((i, s) for i, s, _ in objects_t if i >= 0x1000)
        valid = not cob & NOT_VALID and bits % 8 == 0 and all(b % 8 == 0 for *_, b in objects_t)
        deadline_ms = 0
        if com == 0x1400:
            entry = self.object_dictionary[com + k]  # a record (or array), never a variable
            if not isinstance(entry, ODVariable) and p.RPDO_EVENT_TIMER_SUB in entry:
                deadline_ms = self._value(com + k, p.RPDO_EVENT_TIMER_SUB, override)
        ch = PdoChannel(
            number=k + 1,
            cob_id=cob & 0x7FF,
            valid=valid,
            trans_type=tt,
            objects=objects_t,
            length=bits // 8,
            codec=self._codec(objects_t) if valid else None,
            keys=keys,
            deadline_s=deadline_ms / 1000.0,
        )
        ch.reset_counter()
        return ch

    def _load_pdo_config(self, override=None) -> None:
        armed = {ch.number: ch.last_wall for ch in self.rpdos}
        self.rpdos = [self._channel(n - 1, 0x1400, 0x1600, override) for n in self.rpdo_numbers]
        for ch in self.rpdos:  # a new timeout applies from the last RPDO on
            ch.last_wall = armed.get(ch.number, NAN)
        self._rpdo_by_number = {ch.number: ch for ch in self.rpdos}
        self.tpdos = [self._channel(n - 1, 0x1800, 0x1A00, override) for n in self.tpdo_numbers]

    def _resubscribe_rpdos(self) -> None:
        self._rpdo_by_cob = {ch.cob_id: ch for ch in self.rpdos if ch.valid}
        if not self.has_network():
            return
        wanted = set(self._rpdo_by_cob)
        for cob in self._subscribed - wanted:
            self.network.unsubscribe(cob, self._on_rpdo)
        for cob in wanted - self._subscribed:
            self.network.subscribe(cob, self._on_rpdo)
        self._subscribed = wanted

    def _check_mapping_write(self, index: int, sub: int, data: bytes, rx: bool) -> None:
        obj = self._find_object(index, sub)
        value = obj.decode_raw(data)
        if sub == 0:
            record = self.object_dictionary[index]
            if value > len(record) - 1:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            total = 0
            for s in range(1, value + 1):
                total += self._mapped_entry(index, s) & 0xFF
            if total > 64:
                raise SdoAbortedError(ABORT_PDO_TOO_LONG)
            return
        m_index, m_sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        if m_index == 0 and bits == 0:
            return  # an empty entry
        if m_index < 0x1000:
            if rx:
                return  # dummy mapping (CiA 301): skips bits in an RPDO
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        try:
            target = self._find_object(m_index, m_sub)
        except SdoAbortedError:
            raise SdoAbortedError(ABORT_NOT_MAPPABLE) from None
        usable = target.writable if rx else target.readable
        if not (target.pdo_mappable and usable and len(target) == bits):
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        if index == p.HEARTBEAT_CONSUMER:
            with self.lock:
                self._load_consumers(override=(index, subindex, bytes(data)))
                self._resubscribe_heartbeats()
        elif 0x1400 <= index < 0x1C00:
            rx = index < 0x1800
            if index & 0x0200:  # 0x16xx / 0x1Axx: mapping
                self._check_mapping_write(index, subindex, bytes(data), rx)
            with self.lock:
                self._load_pdo_config(override=(index, subindex, bytes(data)))
                self._resubscribe_rpdos()
        elif index >= 0x2000:
            with self.lock:
                self.write_app(index, subindex, od.decode_raw(bytes(data)))

    # --- SDO -------------------------------------------------------------------------------
    def _on_sdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.silenced or self.nmt.state == "STOPPED":
            return
        self.sdo.on_request(can_id, data, timestamp)

    def _on_read(self, index: int, subindex: int, od):
        key = (index, subindex)
        if key in self.image_keys:
            with self.lock:
                self.refresh()
                return self.image[key]
        return None
