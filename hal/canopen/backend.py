"""The CAN backend: CANopen CiA 402 winch drives and sensor nodes through python-can + canopen.

Lifecycle (docs/architecture.md, HAL): ``configure()`` opens the bus, finds every node, checks its
device type and that every object the tick needs is PDO-mapped as ``hal.canopen.profile``
says (it refuses to start otherwise), and subscribes the latest-value cache; ``activate()``
starts the nodes (NMT), selects cyclic synchronous torque and walks each drive's CiA 402 state
machine to Operation enabled over SDO. The cyclic ``read()`` only copies the cache; ``write()``
sends one RPDO per drive and then SYNC, so the devices sample and answer before the next tick.
No SDO, no waiting and no logging in the cyclic calls.

Drive-side fail-safe: from ``configure()`` on the master produces a heartbeat (node
``master_node_id``, 0x7F by default, every ``master_heartbeat_period_s``) from its own thread,
independent of the tick; it dies with the process. ``configure()`` writes to each drive, over
SDO, a heartbeat consumer entry for it (0x1016, ``consumer_time_s``, 3 periods by default:
see ``profile.MASTER_HEARTBEAT_CONSUMER_MS``), the RPDO1 deadline (0x1400 sub 5,
``rpdo_timeout_s``), the abort connection option 0x6007 = 3 (quick stop), the quick stop
option 0x605A = 2 (quick-stop ramp, then SWITCH ON DISABLED: the holding brake keeps the cable
length) and the quick-stop deceleration 0x6085, and reads them back. So a controller that is
killed (no heartbeat) or hangs (no RPDO / SYNC) leaves drums at rest and braked, not pulling.

Bus supervision (:mod:`hal.canopen.cache` judges, the tick copies):

=====================================  ===============================  ======================
what the bus says                      snapshot                         supervisor (expected)
=====================================  ===============================  ======================
a drive left NMT Operational           ``drives_ok`` False,             FAULT
(stopped, pre-operational, boot-up)    ``drive_fault`` names the node
a drive EMCY (any code)                the same                         FAULT
a frame on our RPDO / SYNC / NMT       the same: "another master ..."   FAULT
COB-IDs that we did not send
the load-cell node left Operational    ``sensor_fault``,                FAULT
                                       ``sensor_fault_hard`` True
another sensor node left Operational   ``sensor_fault``, hard False     HOLD
sensor EMCY, error register with       ``sensor_fault``, hard True      FAULT
current / voltage / temperature /
profile / manufacturer bit (0x02,
0x04, 0x08, 0x20, 0x80)
sensor EMCY, generic and/or            ``sensor_fault``, hard False     HOLD until the node's
communication only (0x01, 0x10)                                         EMCY "no error"
=====================================  ===============================  ======================

A 29-bit frame is never decoded (counted in ``cache.extended_frames``); the SDO clients'
response queues are bounded (``SDO_RESPONSE_QUEUE``; a flood of 0x58x frames is dropped and
counted in :attr:`CanBackend.sdo_responses_dropped`).
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from typing import cast

import can
import canopen
from can.broadcastmanager import ThreadBasedCyclicSendTask
from canopen.sdo import SdoClient
from canopen.sdo.exceptions import SdoError

from hal.base import RigInterface
from hal.canopen import profile as p
from hal.canopen.bus_open import open_bus
from hal.canopen.cache import NMT_HARD_NODES, BusCache, StandardFrameListener
from hal.errors import HalActivationError, HalConfigurationError
from hal.types import DriveCommand, DriveMode, SensorSnapshot, Status
from ppcdm_ctrl.model.shipped import config_dir

log = logging.getLogger(__name__)

EDS_DIR = config_dir() / "bus" / "eds"
NODE_KINDS = {
    **dict.fromkeys(p.DRIVE_IDS, "winch_drive"),
    p.INCLINOMETER_ID: "inclinometer",
    p.LOAD_CELL_ID: "load_cell",
    p.SHIP_MOTION_ID: "ship_motion",
    p.CRANE_ENCODER_ID: "crane_encoder",
}
DEVICE_TYPE_KIND = {"winch_drive": "drive"}
SENSOR_FAULT_TEXT = {nid: f"node {nid} ({NODE_KINDS[nid]}) " for nid in p.SENSOR_IDS}
DEG = math.pi / 180.0
SYNC_HISTORY = 1024
NMT_STATE_NAMES = {0: "BOOTUP", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}
SDO_RESPONSE_QUEUE = 16  # expedited / segmented transfers need one response at a time


class DropWhenFullQueue(queue.Queue):
    """A bounded queue whose ``put`` drops the item when full instead of blocking (it is called
    in the receive thread) and counts it."""

    def __init__(self, maxsize: int) -> None:
        super().__init__(maxsize)
        self.dropped = 0

    def put(self, item, block: bool = True, timeout: float | None = None) -> None:
        try:
            super().put(item, block=False)
        except queue.Full:
            self.dropped += 1


class BoundedSdoClient(SdoClient):
    """canopen's SDO client with a bounded response queue.

    canopen queues every 0x58x frame of the node in an unbounded ``queue.Queue`` (and replaces
    it with a new unbounded one before each request); a flood of such frames would grow it
    without limit. Every queue assigned to ``responses`` is replaced by a
    :class:`DropWhenFullQueue`; the drops are added up in ``dropped``.
    """

    _responses: DropWhenFullQueue

    @property
    def responses(self) -> DropWhenFullQueue:
        return self._responses

    @responses.setter
    def responses(self, _new: queue.Queue) -> None:
        old = getattr(self, "_responses", None)
        self._dropped_before = getattr(self, "_dropped_before", 0) + (old.dropped if old else 0)
        self._responses = DropWhenFullQueue(SDO_RESPONSE_QUEUE)

    @property
    def dropped(self) -> int:
        return self._dropped_before + self._responses.dropped


class RigRemoteNode(canopen.RemoteNode):
    """canopen's remote node with :class:`BoundedSdoClient` SDO channels."""

    def add_sdo(self, rx_cobid: int, tx_cobid: int) -> SdoClient:
        client = BoundedSdoClient(rx_cobid, tx_cobid, self.object_dictionary)
        self.sdo_channels.append(client)
        if self.has_network():
            self.network.subscribe(client.tx_cobid, client.on_response)
        return client


class CanBackend(RigInterface):
    """The rig's devices over CANopen.

    :param drum_radius_m: converts the tick's cable units to drum units.
    :param bus: an open python-can bus (tests) or None to open one from *bus_settings*.
    :param master_heartbeat_period_s: the master's heartbeat period; *consumer_time_s* the
        drives' timeout for it (> the period); *rpdo_timeout_s* the drives' RPDO1 deadline;
        *quick_stop_decel_rad_s2* the drums' quick-stop deceleration.
    """

    def __init__(
        self,
        drum_radius_m: float,
        bus: can.BusABC | None = None,
        bus_settings=None,
        node_timeout_s: float = 2.0,
        heartbeat_timeout_s: float = p.HEARTBEAT_TIMEOUT_S,
        hold_torque_n_m: float = 0.0,
        master_node_id: int = p.MASTER_NODE_ID,
        master_heartbeat_period_s: float = p.MASTER_HEARTBEAT_PERIOD_MS / 1000.0,
        consumer_time_s: float = p.MASTER_HEARTBEAT_CONSUMER_MS / 1000.0,
        rpdo_timeout_s: float = 0.1,
        quick_stop_decel_rad_s2: float = p.QUICK_STOP_DECEL_MRAD_S2 / 1000.0,
    ) -> None:
        super().__init__()
        if master_node_id in p.ALL_IDS or not 1 <= master_node_id <= 127:
            raise HalConfigurationError(
                f"master node id {master_node_id}: must be 1..127 and not a rig node {p.ALL_IDS}"
            )
        if not 0.0 < master_heartbeat_period_s < consumer_time_s <= 65.535:
            raise HalConfigurationError(
                f"master heartbeat period {master_heartbeat_period_s} s and consumer time "
                f"{consumer_time_s} s: need 0 < period < consumer time <= 65.535 s"
            )
        if not 0.001 <= rpdo_timeout_s <= 65.535 or not quick_stop_decel_rad_s2 > 0:
            raise HalConfigurationError(
                f"RPDO timeout {rpdo_timeout_s} s (0.001..65.535) / quick-stop deceleration "
                f"{quick_stop_decel_rad_s2} rad/s^2 (> 0)"
            )
        self.master_node_id = master_node_id
        self.master_heartbeat_period_s = master_heartbeat_period_s
        self.consumer_time_s = consumer_time_s
        self.rpdo_timeout_s = rpdo_timeout_s
        self.quick_stop_decel_rad_s2 = quick_stop_decel_rad_s2
        self._heartbeat: ThreadBasedCyclicSendTask | None = None
        self.heartbeat_send_errors = 0
        self.drum_radius_m = drum_radius_m
        self.hold_torque_n_m = hold_torque_n_m
        self._bus = bus
        self._own_bus = bus is None
        self._bus_settings = bus_settings
        self.node_timeout_s = node_timeout_s
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.network: canopen.Network | None = None
        self.cache = BusCache()
        self.nodes: dict[int, canopen.RemoteNode] = {}
        self._sync_times = [math.nan] * SYNC_HISTORY
        self._rpdo1 = {i: p.drive_rpdo1(i) for i in p.DRIVE_IDS}
        self._rpdo2 = {i: p.drive_rpdo2(i) for i in p.DRIVE_IDS}
        self._mode_sent = dict.fromkeys(p.DRIVE_IDS, -1)
        self._sync_msg = can.Message(arbitration_id=p.SYNC_COB_ID, data=b"", is_extended_id=False)
        self._rpdo_msgs = {
            i: can.Message(
                arbitration_id=lay.cob_id, data=bytearray(lay.length), is_extended_id=False
            )
            for i, lay in self._rpdo1.items()
        }
        self.active = False
        self.send_errors = 0
        self.last_error = ""

    @classmethod
    def from_rig(cls, rig, bus: can.BusABC | None = None, **kwargs) -> CanBackend:
        """The backend as the rig's config describes it (``hal.bus``).

        The drives' RPDO deadline is RPDO_TIMEOUT_PERIODS control periods, and at least twice
        the supervisor's ``stale_after_s``: a controller stall it notices itself (stale data ->
        FAULT -> SAFE) gets that far first. The quick-stop deceleration is the controller's own
        cable acceleration limit, so the quick stop asks nothing of cables and payload that the
        law could not.
        """
        r = rig.winch.drum_radius_m
        lim = rig.controller.limits
        rpdo_timeout = max(p.RPDO_TIMEOUT_PERIODS / rig.controller.rate_hz, 2 * lim.stale_after_s)
        kwargs.setdefault("rpdo_timeout_s", rpdo_timeout)
        kwargs.setdefault("quick_stop_decel_rad_s2", lim.max_cable_accel_m_s2 / r)
        return cls(
            r,
            bus=bus,
            bus_settings=rig.hal.bus,
            node_timeout_s=rig.hal.node_timeout_s,
            heartbeat_timeout_s=rig.hal.heartbeat_timeout_s,
            hold_torque_n_m=r * lim.t_pre_n,
            **kwargs,
        )

    # --- lifecycle (slow, may raise) ------------------------------------------------------------
    def configure(self) -> None:
        """Open the bus, find and check every node, subscribe the cache.

        :raises HalConfigurationError: a node is missing, has the wrong device type, or does not
            map an object the tick needs.
        """
        if self._bus is None:
            s = self._bus_settings
            self._bus = open_bus(s.interface, s.channel, s.bitrate, s.port, s.options)
        # udp_multicast's loopback echoes our frames marked as received (python-can cannot tell)
        self.cache.echoes_marked_rx = type(self._bus).__name__ == "UdpMulticastBus"
        net = canopen.Network(self._bus)
        # canopen annotates the list by its first item; its Notifier takes any can.Listener
        listeners = cast("list[can.Listener]", net.listeners)
        listeners[0] = StandardFrameListener(net)  # canopen's, without 29-bit frames
        listeners.append(self.cache.monitor())
        for cob_id, handler in self.cache.handlers().items():
            net.subscribe(cob_id, handler)
        net.connect()
        self.network = net
        self._start_heartbeat()
        for nid, kind in NODE_KINDS.items():
            self.nodes[nid] = net.add_node(RigRemoteNode(nid, str(EDS_DIR / f"{kind}.eds")))
        self._nmt("PRE-OPERATIONAL")  # broadcast: every node stops its PDOs
        self._wait_for_nodes()
        for nid, node in self.nodes.items():
            self._check_node(nid, node)
        for nid in p.DRIVE_IDS:
            self._configure_failsafe(nid, self.nodes[nid])

    def _nmt(self, state: str) -> None:
        """Broadcast an NMT command (counted, so its echo is not taken for another master)."""
        assert self.network is not None  # configure() connected it
        self.cache.count_sent(0x000)
        self.network.nmt.state = state

    def _start_heartbeat(self) -> None:
        """The master's heartbeat (NMT state OPERATIONAL), from python-can's thread-based
        cyclic task rather than ``bus.send_periodic``: SocketCAN would use the kernel's CAN_BCM,
        which the vcan guest's kernel lacks; the thread is a daemon and dies with the
        process, as the drives must notice."""
        msg = can.Message(
            arbitration_id=p.HEARTBEAT_BASE + self.master_node_id,
            data=bytes([p.NMT_OPERATIONAL]),
            is_extended_id=False,
        )

        def on_error(exc: Exception) -> bool:
            self.heartbeat_send_errors += 1
            return True  # keep beating: a transient bus error must not stop the drives

        assert self._bus is not None  # configure() opened it
        self._heartbeat = ThreadBasedCyclicSendTask(
            self._bus, threading.Lock(), msg, self.master_heartbeat_period_s, on_error=on_error
        )

    def _configure_failsafe(self, nid: int, node: canopen.RemoteNode) -> None:
        """SDO-write and read back the drive's fail-safe objects (see the module docstring).

        :raises HalConfigurationError: the drive refuses one or reads back another value.
        """
        kind = NODE_KINDS[nid]
        consumer_ms = round(self.consumer_time_s * 1000)
        writes = (
            (
                p.HEARTBEAT_CONSUMER,
                1,
                "heartbeat consumer",
                p.heartbeat_consumer_entry(self.master_node_id, consumer_ms),
            ),
            (0x1400, p.RPDO_EVENT_TIMER_SUB, "RPDO1 deadline", round(self.rpdo_timeout_s * 1000)),
            (p.ABORT_CONNECTION_OPTION, None, "abort connection option", p.ABORT_QUICK_STOP),
            (p.QUICK_STOP_OPTION, None, "quick stop option", p.QUICK_STOP_RAMP_THEN_DISABLED),
            (
                p.QUICK_STOP_DECELERATION,
                None,
                "quick stop deceleration",
                round(self.quick_stop_decel_rad_s2 * 1000),
            ),
        )
        for index, sub, name, value in writes:
            where = f"0x{index:04X}" + ("" if sub is None else f":{sub}")
            try:
                var = node.sdo[index] if sub is None else node.sdo[index][sub]
                var.raw = value
                back = var.raw
            except (SdoError, can.CanError, KeyError) as exc:
                raise HalConfigurationError(
                    f"node {nid} ({kind}): cannot set {name} {where} to {value}: {exc}; "
                    "refusing to start without the drive-side fail-safe"
                ) from exc
            if back != value:
                raise HalConfigurationError(
                    f"node {nid} ({kind}): {name} {where} reads back {back}, wrote {value}"
                )

    def _wait_for_nodes(self) -> None:
        """Wait (up to node_timeout_s) until every node has sent a heartbeat."""
        deadline = time.monotonic() + self.node_timeout_s
        hb = self.cache.heartbeat_wall_s
        while True:
            missing = [nid for nid in p.ALL_IDS if math.isnan(hb[nid])]
            if not missing:
                return
            if time.monotonic() > deadline:
                names = ", ".join(f"{nid} ({NODE_KINDS[nid]})" for nid in missing)
                raise HalConfigurationError(
                    f"no heartbeat within {self.node_timeout_s:g} s from node(s) {names}"
                )
            time.sleep(0.01)

    def _check_node(self, nid: int, node: canopen.RemoteNode) -> None:
        kind = NODE_KINDS[nid]
        node.sdo.RESPONSE_TIMEOUT = self.node_timeout_s
        try:
            device_type = node.sdo[0x1000].raw
        except (SdoError, can.CanError) as exc:
            raise HalConfigurationError(f"node {nid} ({kind}) does not answer SDO: {exc}") from exc
        expected = p.DEVICE_TYPE[DEVICE_TYPE_KIND.get(kind, kind)]
        if device_type != expected:
            raise HalConfigurationError(
                f"node {nid} ({kind}): device type 0x{device_type:08X}, expected 0x{expected:08X}"
            )
        if nid in p.DRIVE_IDS:
            needed = [
                (0x1A00, p.drive_tpdo1(nid)),
                (0x1A01, p.drive_tpdo2(nid)),
                (0x1600, p.drive_rpdo1(nid)),
                (0x1601, p.drive_rpdo2(nid)),
            ]
        else:
            needed = [(0x1A00, p.SENSOR_TPDOS[nid])]
        for index, layout in needed:
            try:
                count = node.sdo[index][0].raw
                entries = [node.sdo[index][k].raw for k in range(1, count + 1)]
                comm = node.sdo[index - 0x200][1].raw & 0x7FF
            except (SdoError, can.CanError, KeyError) as exc:
                raise HalConfigurationError(
                    f"node {nid} ({kind}): cannot read PDO mapping 0x{index:04X}: {exc}"
                ) from exc
            if entries != layout.mapping_entries() or comm != layout.cob_id:
                raise HalConfigurationError(
                    f"node {nid} ({kind}): {layout.name} (0x{index:04X}) maps "
                    f"{[hex(e) for e in entries]} on 0x{comm:03X}; the tick needs "
                    f"{[hex(e) for e in layout.mapping_entries()]} on 0x{layout.cob_id:03X}: "
                    "refusing to start"
                )

    def activate(self, fault_reset: bool = False) -> None:
        """NMT start, cyclic synchronous torque at the hold torque, CiA 402 walk to Operation
        enabled. A drive in FAULT is fault-reset only with *fault_reset* (after an operator's
        ``ppcdm reset``): a start never clears a drive fault by itself.

        :raises HalActivationError: a drive is in FAULT (without *fault_reset*), stays in FAULT
            or does not reach Operation enabled.
        """
        if self.network is None:
            raise HalActivationError("configure() first")
        self._nmt("OPERATIONAL")
        self.cache.arm_nmt()
        for nid in p.DRIVE_IDS:
            sdo = self.nodes[nid].sdo
            sdo[p.MODES_OF_OPERATION].raw = p.MODE_CST
            self._mode_sent[nid] = p.MODE_CST
            # enabled drives hold the pretension torque until the first cyclic command
            sdo[p.TARGET_TORQUE].raw = p.saturate_i16(self.hold_torque_n_m / p.TORQUE_SCALE_N_M)
            if p.cia402_state(sdo[p.STATUSWORD].raw) == "FAULT":
                if not fault_reset:
                    raise HalActivationError(
                        f"drive {nid} is in FAULT: only an operator's `ppcdm reset` allows the "
                        "fault reset"
                    )
                sdo[p.CONTROLWORD].raw = p.CW_FAULT_RESET
            for word, state in (
                (p.CW_SHUTDOWN, "READY TO SWITCH ON"),
                (p.CW_SWITCH_ON, "SWITCHED ON"),
                (p.CW_ENABLE_OPERATION, "OPERATION ENABLED"),
            ):
                sdo[p.CONTROLWORD].raw = word
                self._wait_state(nid, state)
            # what the cyclic data said before this activation (an earlier arm, the drive's
            # FAULT) is stale now: judge the drive on its first TPDO after it
            self.cache.drives[nid].status_sync = -1
        self.active = True

    def _wait_state(self, nid: int, state: str) -> None:
        deadline = time.monotonic() + self.node_timeout_s
        sdo = self.nodes[nid].sdo
        while True:
            now_state = p.cia402_state(sdo[p.STATUSWORD].raw)
            if now_state == state:
                return
            if time.monotonic() > deadline:
                raise HalActivationError(f"drive {nid} stays in {now_state}, expected {state}")
            time.sleep(0.005)

    def deactivate(self) -> None:
        """Disable the drives (brakes hold), then stop PDOs; the bus stays open for status."""
        self.active = False
        if self.network is None:
            return
        for nid in p.DRIVE_IDS:
            try:
                self.nodes[nid].sdo[p.CONTROLWORD].raw = p.CW_SHUTDOWN
            except (SdoError, can.CanError) as exc:
                log.warning("drive %d did not take the shutdown command: %s", nid, exc)
        self.cache.nmt_armed = False  # the nodes leave OPERATIONAL now, as commanded
        self._nmt("PRE-OPERATIONAL")

    def close(self) -> None:
        """Stop the heartbeat, disconnect from the bus (and shut it down if this backend opened
        it). The drives keep their heartbeat consumer: they notice the master is gone."""
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat = None
        if self.network is not None:
            if self.network.notifier is not None:  # connect() started it
                self.network.notifier.stop()
            self.network = None
        if self._own_bus and self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def healthy(self) -> bool:
        """The notifier's receive thread is alive and has not died on an exception, and the
        heartbeat thread runs."""
        net = self.network
        if net is None or net.notifier is None:
            return False
        hb = self._heartbeat
        if hb is None or hb.thread is None or not hb.thread.is_alive():
            return False
        return net.notifier.exception is None and not net.notifier.stopped

    def health(self) -> dict:
        """Per node: kind, NMT state from its heartbeat, heartbeat age, EMCY or fault text;
        and the bus's frame counters (for ``ppcdm status``)."""
        c = self.cache
        wall = time.monotonic()
        nodes = {}
        for nid in p.ALL_IDS:
            age = wall - c.heartbeat_wall_s[nid]
            slot = c.drives.get(nid)
            emcy = f"0x{slot.emcy_code:04X}" if slot is not None and slot.emcy_code else ""
            nodes[str(nid)] = {
                "kind": NODE_KINDS[nid],
                "nmt": NMT_STATE_NAMES.get(c.heartbeat_state[nid], "never heard"),
                "heartbeat_age_ms": None if math.isnan(age) else round(1000 * age, 1),
                "emcy": emcy or c.sensor_emcy.get(nid, ""),
                "fault": c.nmt_fault[nid],
            }
        return {
            "nodes": nodes,
            "frames": {
                "received": c.frames_received,
                "malformed": c.malformed,
                "implausible": c.implausible,
                "unknown": c.unknown,
                "error_frames": c.error_frames,
                "extended": c.extended_frames,
                "foreign_on_our_ids": c.foreign_frames,
                "callback_errors": c.callback_errors,
                "sdo_responses_dropped": self.sdo_responses_dropped,
            },
            "another_master": c.foreign_master,
            "send_errors": self.send_errors,
            "heartbeat_send_errors": self.heartbeat_send_errors,
        }

    @property
    def sdo_responses_dropped(self) -> int:
        """SDO responses dropped because a node's response queue was full (a flood)."""
        return sum(
            ch.dropped
            for node in self.nodes.values()
            for ch in node.sdo_channels
            if isinstance(ch, BoundedSdoClient)
        )

    # --- cyclic (never blocks) -------------------------------------------------------------------
    def _sync_time(self, index: int) -> float:
        if index < 0 or self.cache.sync_index - index >= SYNC_HISTORY:
            return math.nan
        return self._sync_times[index % SYNC_HISTORY]

    def _sensor_time(self, nid: int) -> float:
        """Sample time of a sensor node's values (the SYNC they answered). A node that falls
        silent sends no TPDOs, so its data go stale and the supervisor's staleness rules decide
        (HOLD for the swing sensor, FAULT for the load cells); its heartbeat is not needed."""
        return self._sync_time(self.cache.sensor_sync[nid])

    def _read_internal(self, now_s: float, snap: SensorSnapshot) -> Status:
        c = self.cache
        vals = c.sensor_values
        v = vals.get(p.INCLINOMETER_ID)
        if v is not None:
            snap.swing_t_s = self._sensor_time(p.INCLINOMETER_ID)
            snap.theta_x_rad, snap.theta_y_rad = v[0] * DEG, v[1] * DEG
        v = vals.get(p.LOAD_CELL_ID)
        if v is not None:
            snap.load_t_s = self._sensor_time(p.LOAD_CELL_ID)
            t = snap.tension_n
            t[0], t[1], t[2] = v[0], v[1], v[2]
            snap.lift_tension_n = v[3]
        v = vals.get(p.SHIP_MOTION_ID)
        if v is not None:
            snap.ship_t_s = self._sensor_time(p.SHIP_MOTION_ID)
            snap.roll_rad, snap.pitch_rad = v[0] * DEG, v[1] * DEG
            snap.roll_rate_rad_s, snap.pitch_rate_rad_s = v[2] * DEG, v[3] * DEG
        v = vals.get(p.CRANE_ENCODER_ID)
        if v is not None:
            snap.crane_t_s = self._sensor_time(p.CRANE_ENCODER_ID)
            snap.hoist_m, snap.slew_rad, snap.luff_rad = v[0], v[1] * DEG, v[2] * DEG
        two_pi = 2.0 * math.pi
        newest = -1
        for k, nid in enumerate(p.DRIVE_IDS):
            slot = c.drives[nid]
            snap.drum_angle_rad[k] = slot.position_counts * two_pi / p.ENCODER_COUNTS_PER_REV
            newest = max(newest, slot.position_sync)
        snap.winch_t_s = self._sync_time(newest)
        fault = self._drive_fault()
        snap.drives_ok = not fault
        snap.drive_fault = fault
        self._sensor_fault(snap)
        return Status.ERROR if fault.startswith("bus") else Status.OK

    def _sensor_fault(self, snap: SensorSnapshot) -> None:
        """The first hard sensor-node fault, else the first soft one, else none (the texts
        were made in the receive thread)."""
        c = self.cache
        soft = ""
        for nid in p.SENSOR_IDS:
            nmt = c.nmt_fault[nid]
            if nmt:
                if nid in NMT_HARD_NODES:
                    snap.sensor_fault = SENSOR_FAULT_TEXT[nid] + nmt
                    snap.sensor_fault_hard = True
                    return
                soft = soft or SENSOR_FAULT_TEXT[nid] + nmt
            emcy = c.sensor_emcy[nid]
            if emcy:
                if c.sensor_emcy_hard[nid]:
                    snap.sensor_fault = SENSOR_FAULT_TEXT[nid] + emcy
                    snap.sensor_fault_hard = True
                    return
                soft = soft or SENSOR_FAULT_TEXT[nid] + emcy
        snap.sensor_fault = soft
        snap.sensor_fault_hard = False

    def _drive_fault(self) -> str:
        """Why the drives cannot be trusted now, or '' (judged on cached values only)."""
        if not self.healthy():
            return "bus receive thread stopped"
        if self.last_error:
            return f"bus error: {self.last_error}"
        c = self.cache
        if c.foreign_master:
            return c.foreign_master
        wall = time.monotonic()
        for nid in p.DRIVE_IDS:  # a sensor node's lost heartbeat makes its data stale instead
            age = wall - c.heartbeat_wall_s[nid]
            if not age <= self.heartbeat_timeout_s:
                what = "never received" if math.isnan(age) else f"{1000 * age:.0f} ms old"
                return f"node {nid} ({NODE_KINDS[nid]}) heartbeat lost ({what})"
        if not self.active:
            return ""
        for nid in p.DRIVE_IDS:
            if c.nmt_fault[nid]:
                return f"node {nid} ({NODE_KINDS[nid]}) {c.nmt_fault[nid]}"
            slot = c.drives[nid]
            if slot.emcy_code:
                return f"drive {nid} emergency 0x{slot.emcy_code:04X}"
            state = p.cia402_state(slot.statusword)
            if state != "OPERATION ENABLED" and slot.status_sync >= 0:
                return f"drive {nid} left Operation enabled ({state})"
        return ""

    def _write_internal(self, now_s: float, command: DriveCommand) -> Status:
        net, bus = self.network, self._bus
        if net is None or bus is None:
            return Status.ERROR
        mode = p.MODE_CST if command.mode == DriveMode.TORQUE else p.MODE_CSV
        cw = p.CW_ENABLE_OPERATION if command.enable else p.CW_SWITCH_ON
        r = self.drum_radius_m
        sent = self.cache.sent
        try:
            for k, nid in enumerate(p.DRIVE_IDS):
                if self._mode_sent[nid] != mode:
                    lay2 = self._rpdo2[nid]
                    self.cache.count_sent(lay2.cob_id)
                    bus.send(
                        can.Message(
                            arbitration_id=lay2.cob_id,
                            data=lay2.codec.pack(mode),
                            is_extended_id=False,
                        )
                    )
                    self._mode_sent[nid] = mode
                torque = p.saturate_i16(command.torque_n_m[k] / p.TORQUE_SCALE_N_M)
                vel = p.saturate_i32(command.cable_speed_m_s[k] / r / p.VELOCITY_SCALE_RAD_S)
                msg = self._rpdo_msgs[nid]
                self._rpdo1[nid].codec.pack_into(msg.data, 0, cw, torque, vel)
                sent[msg.arbitration_id] += 1
                bus.send(msg)
            self.cache.sync_index += 1
            self._sync_times[self.cache.sync_index % SYNC_HISTORY] = now_s
            sent[p.SYNC_COB_ID] += 1
            bus.send(self._sync_msg)
        except can.CanError as exc:
            self.send_errors += 1
            self.last_error = str(exc) or type(exc).__name__
            return Status.ERROR
        return Status.OK
