"""The CAN backend: CANopen CiA 402 winch drives and sensor nodes through python-can + canopen.

Everything node- and PDO-specific comes from the compiled bus layout (a bus file,
docs/bus-file.md; :mod:`hal.canopen.bus_layout`); :mod:`hal.canopen.profile` keeps the CiA 301 /
402 constants. Lifecycle (docs/architecture.md, HAL): ``configure()`` opens the bus, finds every
node, and per node (:mod:`hal.canopen.node_setup`) checks its identity and device profile,
writes the PDO mappings the bus file asks it to write, reads back and checks every mapping (it
refuses to start on any mismatch), applies the bus file's SDO writes and reads the rated torque
of a drive whose torques are per mille of it; it subscribes the latest-value cache; ``activate()``
starts the nodes (NMT), selects cyclic synchronous torque and walks each drive's CiA 402 state
machine to Operation enabled over SDO. The cyclic ``read()`` only copies the cache; ``write()``
sends one RPDO per drive and then SYNC, so the devices sample and answer before the next tick.
No SDO, no waiting and no logging in the cyclic calls.

Drive-side fail-safe: from ``configure()`` on the master produces a heartbeat (node
``master_node_id``, 0x7F by default, every ``master_heartbeat_period_s``) from its own thread,
independent of the tick; it dies with the process. ``configure()`` writes to each drive, over
SDO, a heartbeat consumer entry for it (0x1016 sub ``failsafe.consumer_sub``,
``consumer_time_s``, 3 periods by default: see ``profile.MASTER_HEARTBEAT_CONSUMER_MS``), the
deadline of the RPDO carrying the controlword (its sub 5, ``rpdo_timeout_s``), the abort
connection option 0x6007 (3 by default: quick stop), the quick stop option 0x605A (2 by
default: quick-stop ramp, then SWITCH ON DISABLED: the holding brake keeps the cable length)
and the quick-stop deceleration 0x6085, as the bus file's ``failsafe`` says, and reads them
back. So a controller that is killed (no heartbeat) or hangs (no RPDO / SYNC) leaves drums at
rest and braked, not pulling.

Heartbeat clock (:mod:`hal.canopen.heartbeat_clock`): the master's heartbeat is produced, and
the nodes' heartbeats are stamped and judged (``heartbeat_timeout_s``), on ``heartbeat_clock``:
the wall clock by default (the rig, real-time runs), a lockstep run's simulated time when the
HIL tool passes its :class:`~hal.canopen.heartbeat_clock.SteppedClock`.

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

import dataclasses
import logging
import math
import queue
import time
from pathlib import Path
from typing import cast

import can
import canopen
from canopen.sdo import SdoClient
from canopen.sdo.exceptions import SdoError

from hal.base import RigInterface
from hal.canopen import profile as p
from hal.canopen.bus_layout import BusLayout, NodeLayout, load_bus_layout
from hal.canopen.bus_open import open_bus
from hal.canopen.cache import BusCache, StandardFrameListener
from hal.canopen.drive_rpdo import DriveOutput
from hal.canopen.heartbeat_clock import WALL_CLOCK, HeartbeatClock, PeriodicFrame
from hal.canopen.node_setup import setup_node
from hal.errors import HalActivationError, HalConfigurationError
from hal.types import DriveCommand, DriveMode, SensorSnapshot, Status
from ppcdm_ctrl.model.bus_schema import default_bus_file
from ppcdm_ctrl.model.config_loader import ConfigError

log = logging.getLogger(__name__)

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


def load_layout(path: str | Path) -> BusLayout:
    """A compiled bus file, its problems as one :class:`HalConfigurationError`."""
    try:
        return load_bus_layout(path)
    except ConfigError as exc:
        raise HalConfigurationError(f"bus file: {exc}") from None


class CanBackend(RigInterface):
    """The rig's devices over CANopen, as the compiled bus *layout* describes them.

    :param drum_radius_m: converts the tick's cable units to drum units.
    :param bus: an open python-can bus (tests) or None to open one from *bus_settings*.
    :param layout: the compiled bus; None: the shipped scale rig's (``config/bus/``).
    :param master_node_id: the controller's node id (None: the layout's).
    :param master_heartbeat_period_s: the master's heartbeat period; *consumer_time_s* the
        drives' timeout for it (> the period); *rpdo_timeout_s* the drives' RPDO deadline;
        *quick_stop_decel_rad_s2* the drums' quick-stop deceleration.
    :param heartbeat_clock: produces the master's heartbeat and times the nodes' (default: the
        wall clock; a lockstep run passes its simulated one).
    """

    def __init__(
        self,
        drum_radius_m: float,
        bus: can.BusABC | None = None,
        bus_settings=None,
        node_timeout_s: float = 2.0,
        heartbeat_timeout_s: float = p.HEARTBEAT_TIMEOUT_S,
        hold_torque_n_m: float = 0.0,
        master_node_id: int | None = None,
        master_heartbeat_period_s: float = p.MASTER_HEARTBEAT_PERIOD_MS / 1000.0,
        consumer_time_s: float = p.MASTER_HEARTBEAT_CONSUMER_MS / 1000.0,
        rpdo_timeout_s: float = 0.1,
        quick_stop_decel_rad_s2: float = p.QUICK_STOP_DECEL_MRAD_S2 / 1000.0,
        layout: BusLayout | None = None,
        heartbeat_clock: HeartbeatClock = WALL_CLOCK,
    ) -> None:
        super().__init__()
        if layout is None:
            layout = load_layout(default_bus_file())
        if master_node_id is None:
            master_node_id = layout.master_node_id
        if master_node_id in layout.node_ids or not 1 <= master_node_id <= 127:
            raise HalConfigurationError(
                f"master node id {master_node_id}: must be 1..127 and not a rig node "
                f"{layout.node_ids}"
            )
        if master_node_id != layout.master_node_id:
            layout = dataclasses.replace(layout, master_node_id=master_node_id)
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
        self.layout = layout
        self.master_node_id = master_node_id
        self.master_heartbeat_period_s = master_heartbeat_period_s
        self.consumer_time_s = consumer_time_s
        self.rpdo_timeout_s = rpdo_timeout_s
        self.quick_stop_decel_rad_s2 = quick_stop_decel_rad_s2
        self.heartbeat_clock = heartbeat_clock
        self._heartbeat_now = heartbeat_clock.now  # bound once: the tick calls it
        self._heartbeat: PeriodicFrame | None = None
        self.heartbeat_send_errors = 0
        self.drum_radius_m = drum_radius_m
        self.hold_torque_n_m = hold_torque_n_m
        self._bus = bus
        self._own_bus = bus is None
        self._bus_settings = bus_settings
        self.node_timeout_s = node_timeout_s
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.network: canopen.Network | None = None
        self.cache = BusCache(layout, heartbeat_clock.now)
        self.nodes: dict[int, canopen.RemoteNode] = {}
        self._sync_times = [math.nan] * SYNC_HISTORY
        # prepared from the layout: ids in cable order, labels, the sensor roles' node ids
        self._drive_ids = tuple(d.node_id for d in layout.drives)
        self._sensor_ids = tuple(n.node_id for n in layout.sensors.values())
        self._label = {n.node_id: n.label for n in layout.nodes}  # configure's messages
        # the runtime fault texts name node and role, as operators and the fault matrix know them
        self._short = {n.node_id: f"node {n.node_id} ({n.role})" for n in layout.nodes}
        self._fault_text = {nid: self._short[nid] + " " for nid in self._sensor_ids}
        roles = {role: n.node_id for role, n in layout.sensors.items()}
        self._incl_id = roles["inclinometer"]
        self._load_id = roles["load_cell"]
        self._ship_id = roles["ship_motion"]
        self._crane_id = roles["crane_encoder"]
        self._outputs = tuple(DriveOutput(d, drum_radius_m) for d in layout.drives)
        self._drive_slots = tuple(self.cache.drives[nid] for nid in self._drive_ids)
        self._sync_msg = can.Message(
            arbitration_id=layout.sync_cob_id, data=b"", is_extended_id=False
        )
        self.active = False
        self.send_errors = 0
        self.last_error = ""

    @classmethod
    def from_rig(
        cls, rig, bus: can.BusABC | None = None, layout: BusLayout | None = None, **kwargs
    ) -> CanBackend:
        """The backend as the rig's config describes it (``hal.bus``; the bus file
        ``hal.bus_file``, which ``load_rig`` made absolute, else the shipped scale rig's).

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
        if layout is None:
            f = rig.hal.bus_file
            layout = load_layout(default_bus_file() if f is None else Path(f))
        return cls(
            r,
            bus=bus,
            bus_settings=rig.hal.bus,
            node_timeout_s=rig.hal.node_timeout_s,
            heartbeat_timeout_s=rig.hal.heartbeat_timeout_s,
            hold_torque_n_m=r * lim.t_pre_n,
            layout=layout,
            **kwargs,
        )

    def _take_rated_torques(self, rated_n_m: dict[int, float]) -> None:
        """Fill in the per-mille torque scales (node id -> rated torque in N m) everywhere the
        layout is prepared: the cache's decoders and the drives' RPDO packers."""
        self.layout = self.layout.with_rated_torques(rated_n_m)
        self.cache.set_scales(self.layout)
        for out, node in zip(self._outputs, self.layout.drives, strict=True):
            out.set_scales(node, self.drum_radius_m)

    # --- lifecycle (slow, may raise) ------------------------------------------------------------
    def configure(self) -> None:
        """Open the bus, find every node and set it up as the bus layout says, subscribe the
        cache, set up the drives' fail-safe.

        :raises HalConfigurationError: a node is missing, is not the device the bus file names
            (identity, profile), refuses a mapping or SDO write, reads back another value than
            the one written or wanted, or lacks a rated torque.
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
        for n in self.layout.nodes:
            self.nodes[n.node_id] = net.add_node(RigRemoteNode(n.node_id, str(n.eds_path)))
        self._nmt("PRE-OPERATIONAL")  # broadcast: every node stops its PDOs
        self._wait_for_nodes()
        rated: dict[int, float] = {}
        for n in self.layout.nodes:
            node = self.nodes[n.node_id]
            node.sdo.RESPONSE_TIMEOUT = self.node_timeout_s
            torque = setup_node(node, n)
            if torque is not None:
                rated[n.node_id] = torque
        if rated:
            self._take_rated_torques(rated)
        for n in self.layout.drives:
            self._configure_failsafe(n, self.nodes[n.node_id])

    def _nmt(self, state: str) -> None:
        """Broadcast an NMT command (counted, so its echo is not taken for another master)."""
        assert self.network is not None  # configure() connected it
        self.cache.count_sent(0x000)
        self.network.nmt.state = state

    def _start_heartbeat(self) -> None:
        """The master's heartbeat (NMT state OPERATIONAL) on the heartbeat clock: on the wall
        clock from python-can's thread-based cyclic task rather than ``bus.send_periodic``
        (SocketCAN would use the kernel's CAN_BCM, which the vcan guest's kernel lacks); the
        thread is a daemon and dies with the process, as the drives must notice."""

        def on_error(exc: Exception) -> bool:
            self.heartbeat_send_errors += 1
            return True  # keep beating: a transient bus error must not stop the drives

        assert self._bus is not None  # configure() opened it
        self._heartbeat = self.heartbeat_clock.start_periodic(
            self._bus,
            p.HEARTBEAT_BASE + self.master_node_id,
            bytes([p.NMT_OPERATIONAL]),
            self.master_heartbeat_period_s,
            on_error=on_error,
        )

    def _configure_failsafe(self, n: NodeLayout, node: canopen.RemoteNode) -> None:
        """SDO-write and read back the drive's fail-safe objects (see the module docstring),
        those the bus file's ``failsafe`` keeps.

        :raises HalConfigurationError: the drive refuses one or reads back another value.
        """
        fs = n.failsafe
        assert fs is not None  # a winch drive's layout has one
        consumer_ms = round(self.consumer_time_s * 1000)
        writes: list[tuple[int, int, str, int]] = [
            (
                p.HEARTBEAT_CONSUMER,
                fs.consumer_sub,
                "heartbeat consumer",
                p.heartbeat_consumer_entry(self.master_node_id, consumer_ms),
            )
        ]
        deadline = n.deadline_rpdo
        if fs.rpdo_deadline and deadline is not None:
            writes.append(
                (
                    deadline.comm_index,
                    p.RPDO_EVENT_TIMER_SUB,
                    f"{deadline.name.upper()} deadline",
                    round(self.rpdo_timeout_s * 1000),
                )
            )
        if fs.abort_connection_option is not None:
            abort = fs.abort_connection_option
            writes.append((p.ABORT_CONNECTION_OPTION, 0, "abort connection option", abort))
        if fs.quick_stop_option is not None:
            writes.append((p.QUICK_STOP_OPTION, 0, "quick stop option", fs.quick_stop_option))
            writes.append(
                (
                    p.QUICK_STOP_DECELERATION,
                    0,
                    "quick stop deceleration",
                    round(self.quick_stop_decel_rad_s2 * 1000),
                )
            )
        for index, sub, name, value in writes:
            where = f"0x{index:04X}" + ("" if not sub else f":{sub}")
            try:
                var = node.sdo.get_variable(index, sub)
                if var is None:
                    raise KeyError(f"no {where} in {n.eds_path.name}")
                var.raw = value
                back = var.raw
            except (SdoError, can.CanError, KeyError) as exc:
                raise HalConfigurationError(
                    f"{n.label}: cannot set {name} {where} to {value}: {exc}; "
                    "refusing to start without the drive-side fail-safe"
                ) from exc
            if back != value:
                raise HalConfigurationError(
                    f"{n.label}: {name} {where} reads back {back}, wrote {value}"
                )

    def _wait_for_nodes(self) -> None:
        """Wait (up to node_timeout_s) until every node has sent a heartbeat."""
        deadline = time.monotonic() + self.node_timeout_s
        hb = self.cache.heartbeat_s
        while True:
            missing = [nid for nid in self.layout.node_ids if math.isnan(hb[nid])]
            if not missing:
                return
            if time.monotonic() > deadline:
                names = ", ".join(self._label[nid] for nid in missing)
                raise HalConfigurationError(
                    f"no heartbeat within {self.node_timeout_s:g} s from {names}"
                )
            time.sleep(0.01)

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
        for n, out in zip(self.layout.drives, self._outputs, strict=True):
            nid = n.node_id
            controlword = self._drive_var(n, "controlword")
            self._drive_var(n, "mode").raw = p.MODE_CST
            out.mode_sent = p.MODE_CST
            # enabled drives hold the pretension torque until the first cyclic command
            hold = out.sat_torque((self.hold_torque_n_m - out.torque_offset) * out.torque_inv)
            self._drive_var(n, "target_torque").raw = hold
            if p.cia402_state(self._drive_var(n, "statusword").raw) == "FAULT":
                if not fault_reset:
                    raise HalActivationError(
                        f"drive {nid} is in FAULT: only an operator's `ppcdm reset` allows the "
                        "fault reset"
                    )
                controlword.raw = p.CW_FAULT_RESET
            for word, state in (
                (p.CW_SHUTDOWN, "READY TO SWITCH ON"),
                (p.CW_SWITCH_ON, "SWITCHED ON"),
                (p.CW_ENABLE_OPERATION, "OPERATION ENABLED"),
            ):
                controlword.raw = word
                self._wait_state(n, state)
            # what the cyclic data said before this activation (an earlier arm, the drive's
            # FAULT) is stale now: judge the drive on its first TPDO after it
            self.cache.drives[nid].status_sync = -1
        self.active = True

    def _drive_var(self, n: NodeLayout, signal: str):
        """The SDO variable of a drive's *signal* (the object the bus file maps it from: a
        multi-axis drive's second axis sits at 0x68xx, not 0x60xx)."""
        e = n.signals[signal].entry
        var = self.nodes[n.node_id].sdo.get_variable(e.index, e.sub)
        if var is None:  # bus_layout checked the EDS: only a changed file gets here
            raise HalActivationError(f"{n.label}: no 0x{e.index:04X}:{e.sub} ({signal})")
        return var

    def _wait_state(self, n: NodeLayout, state: str) -> None:
        deadline = time.monotonic() + self.node_timeout_s
        statusword = self._drive_var(n, "statusword")
        while True:
            now_state = p.cia402_state(statusword.raw)
            if now_state == state:
                return
            if time.monotonic() > deadline:
                raise HalActivationError(
                    f"drive {n.node_id} stays in {now_state}, expected {state}"
                )
            time.sleep(0.005)

    def deactivate(self) -> None:
        """Disable the drives (brakes hold), then stop PDOs; the bus stays open for status."""
        self.active = False
        if self.network is None:
            return
        for n in self.layout.drives:
            try:
                self._drive_var(n, "controlword").raw = p.CW_SHUTDOWN
            except (SdoError, can.CanError, HalActivationError) as exc:
                log.warning("drive %d did not take the shutdown command: %s", n.node_id, exc)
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
        if hb is None or not hb.alive:
            return False
        return net.notifier.exception is None and not net.notifier.stopped

    def health(self) -> dict:
        """Per node: kind, NMT state from its heartbeat, heartbeat age, EMCY or fault text;
        and the bus's frame counters (for ``ppcdm status``)."""
        c = self.cache
        now = self._heartbeat_now()
        nodes = {}
        for n in self.layout.nodes:
            nid = n.node_id
            age = now - c.heartbeat_s[nid]
            slot = c.drives.get(nid)
            emcy = f"0x{slot.emcy_code:04X}" if slot is not None and slot.emcy_code else ""
            nodes[str(nid)] = {
                "kind": n.role,
                "name": n.name,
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
        vals = c.sensor_values  # per sensor node, SI units in cache.SENSOR_ORDER
        v = vals.get(self._incl_id)
        if v is not None:
            snap.swing_t_s = self._sensor_time(self._incl_id)
            snap.theta_x_rad, snap.theta_y_rad = v
        v = vals.get(self._load_id)
        if v is not None:
            snap.load_t_s = self._sensor_time(self._load_id)
            t = snap.tension_n
            t[0], t[1], t[2], snap.lift_tension_n = v
        v = vals.get(self._ship_id)
        if v is not None:
            snap.ship_t_s = self._sensor_time(self._ship_id)
            snap.roll_rad, snap.pitch_rad, snap.roll_rate_rad_s, snap.pitch_rate_rad_s = v
        v = vals.get(self._crane_id)
        if v is not None:
            snap.crane_t_s = self._sensor_time(self._crane_id)
            snap.hoist_m, snap.slew_rad, snap.luff_rad = v
        newest = -1
        angles = snap.drum_angle_rad
        for k, slot in enumerate(self._drive_slots):
            angles[k] = slot.position_rad
            newest = max(newest, slot.position_sync)
        snap.winch_t_s = self._sync_time(newest)
        fault, lost = self._drive_fault()
        snap.drives_ok = not fault
        snap.drive_fault = fault
        snap.lost_drive = lost
        self._sensor_fault(snap)
        return Status.ERROR if fault.startswith("bus") else Status.OK

    def _sensor_fault(self, snap: SensorSnapshot) -> None:
        """The first hard sensor-node fault, else the first soft one, else none (the texts
        were made in the receive thread)."""
        c = self.cache
        soft = ""
        for nid in self._sensor_ids:
            nmt = c.nmt_fault[nid]
            if nmt:
                if nid in c.nmt_hard_nodes:
                    snap.sensor_fault = self._fault_text[nid] + nmt
                    snap.sensor_fault_hard = True
                    return
                soft = soft or self._fault_text[nid] + nmt
            emcy = c.sensor_emcy[nid]
            if emcy:
                if c.sensor_emcy_hard[nid]:
                    snap.sensor_fault = self._fault_text[nid] + emcy
                    snap.sensor_fault_hard = True
                    return
                soft = soft or self._fault_text[nid] + emcy
        snap.sensor_fault = soft
        snap.sensor_fault_hard = False

    def _drive_fault(self) -> tuple[str, int]:
        """Why the drives cannot be trusted now, or '' (judged on cached values only), and the
        cable index of the drive at fault when it is the only drive at fault and the bus itself
        is sound (-1 otherwise): what a degraded mode may go on without."""
        if not self.healthy():
            return "bus receive thread stopped", -1
        if self.last_error:
            return f"bus error: {self.last_error}", -1
        c = self.cache
        if c.foreign_master:
            return c.foreign_master, -1
        now = self._heartbeat_now()
        first, lost, n = "", -1, 0
        for k, nid in enumerate(self._drive_ids):
            why = self._one_drive_fault(k, nid, now)
            if why:
                n += 1
                if not first:
                    first, lost = why, k
        return first, (lost if n == 1 else -1)

    def _one_drive_fault(self, k: int, nid: int, now: float) -> str:
        """What is wrong with drive *nid* (cable index *k*), or '' (*now* on the heartbeat
        clock)."""
        c = self.cache
        age = now - c.heartbeat_s[nid]
        if not age <= self.heartbeat_timeout_s:
            what = "never received" if math.isnan(age) else f"{1000 * age:.0f} ms old"
            return f"{self._short[nid]} heartbeat lost ({what})"
        if not self.active:
            return ""
        slot = self._drive_slots[k]
        if c.nmt_fault[nid]:
            return f"{self._short[nid]} {c.nmt_fault[nid]}"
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
        torques, speeds = command.torque_n_m, command.cable_speed_m_s
        sent = self.cache.sent
        try:
            for k, out in enumerate(self._outputs):
                torque = out.sat_torque((torques[k] - out.torque_offset) * out.torque_inv)
                vel = out.sat_velocity(speeds[k] * out.velocity_inv - out.velocity_offset)
                direct = out.direct
                if direct is not None and out.mode_sent == mode:  # the common layout
                    msg, codec = direct  # one RPDO: controlword, target torque and velocity
                    codec.pack_into(msg.data, 0, cw, torque, vel)
                    sent[msg.arbitration_id] += 1
                    bus.send(msg)
                    continue
                values = out.values
                values[0], values[1], values[2], values[3] = cw, torque, vel, mode
                if out.mode_sent != mode:
                    for msg, codec, get in out.on_change:
                        codec.pack_into(msg.data, 0, *get(values))
                        sent[msg.arbitration_id] += 1
                        bus.send(msg)
                    out.mode_sent = mode
                for msg, codec, get in out.cyclic:
                    codec.pack_into(msg.data, 0, *get(values))
                    sent[msg.arbitration_id] += 1
                    bus.send(msg)
            self.cache.sync_index += 1
            self._sync_times[self.cache.sync_index % SYNC_HISTORY] = now_s
            sent[self._sync_msg.arbitration_id] += 1
            bus.send(self._sync_msg)
        except can.CanError as exc:
            self.send_errors += 1
            self.last_error = str(exc) or type(exc).__name__
            return Status.ERROR
        return Status.OK
