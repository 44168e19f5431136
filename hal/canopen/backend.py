"""The CAN backend: CANopen CiA 402 winch drives and sensor nodes through python-can + canopen.

Lifecycle (STYLE items 3 and 5): ``configure()`` opens the bus, finds every node, checks its
device type and that every object the tick needs is PDO-mapped as ``hal.canopen.profile``
says (it refuses to start otherwise), and subscribes the latest-value cache; ``activate()``
starts the nodes (NMT), selects cyclic synchronous torque and walks each drive's CiA 402 state
machine to Operation enabled over SDO. The cyclic ``read()`` only copies the cache; ``write()``
sends one RPDO per drive and then SYNC, so the devices sample and answer before the next tick.
No SDO, no waiting and no logging in the cyclic calls.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import can
import canopen
from canopen.sdo.exceptions import SdoError

from hal.base import RigInterface
from hal.canopen import profile as p
from hal.canopen.cache import BusCache
from hal.canopen.udp_bus import open_udp_multicast
from hal.errors import HalActivationError, HalConfigurationError
from hal.types import DriveCommand, DriveMode, SensorSnapshot, Status

log = logging.getLogger(__name__)

EDS_DIR = Path(__file__).resolve().parent / "eds"
NODE_KINDS = {
    **dict.fromkeys(p.DRIVE_IDS, "winch_drive"),
    p.INCLINOMETER_ID: "inclinometer",
    p.LOAD_CELL_ID: "load_cell",
    p.SHIP_MOTION_ID: "ship_motion",
    p.CRANE_ENCODER_ID: "crane_encoder",
}
DEVICE_TYPE_KIND = {"winch_drive": "drive"}
DEG = math.pi / 180.0
SYNC_HISTORY = 1024


def open_bus(interface: str, channel: str, bitrate: int, port: int = 0) -> can.BusABC:
    """A python-can bus from config (*port*: ``udp_multicast`` only).

    :raises HalConfigurationError: when the interface cannot be opened (e.g. no vcan0).
    """
    try:
        # own frames come back to the receive thread, so the CAN log has both directions; the
        # cache does not count them (BusCache.monitor)
        if interface == "virtual":
            return can.Bus(interface="virtual", channel=channel, receive_own_messages=True)
        if interface == "udp_multicast":
            return open_udp_multicast(channel, port)
        return can.Bus(
            interface=interface, channel=channel, bitrate=bitrate, receive_own_messages=True
        )
    except (can.CanError, OSError, ValueError) as exc:
        raise HalConfigurationError(f"cannot open CAN bus {interface}:{channel}: {exc}") from exc


class CanBackend(RigInterface):
    """The rig's devices over CANopen.

    :param drum_radius_m: converts the tick's cable units to drum units.
    :param bus: an open python-can bus (tests) or None to open one from *bus_settings*.
    """

    def __init__(
        self,
        drum_radius_m: float,
        bus: can.BusABC | None = None,
        bus_settings=None,
        node_timeout_s: float = 2.0,
        heartbeat_timeout_s: float = p.HEARTBEAT_TIMEOUT_S,
        hold_torque_n_m: float = 0.0,
    ) -> None:
        super().__init__()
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
        """The backend as the rig's config describes it (``hal.bus``)."""
        return cls(
            rig.winch.drum_radius_m,
            bus=bus,
            bus_settings=rig.hal.bus,
            node_timeout_s=rig.hal.node_timeout_s,
            heartbeat_timeout_s=rig.hal.heartbeat_timeout_s,
            hold_torque_n_m=rig.winch.drum_radius_m * rig.controller.limits.t_pre_n,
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
            self._bus = open_bus(s.interface, s.channel, s.bitrate, s.port)
        net = canopen.Network(self._bus)
        net.listeners.append(self.cache.monitor())
        for cob_id, handler in self.cache.handlers().items():
            net.subscribe(cob_id, handler)
        net.connect()
        self.network = net
        for nid, kind in NODE_KINDS.items():
            self.nodes[nid] = net.add_node(nid, str(EDS_DIR / f"{kind}.eds"))
        net.nmt.state = "PRE-OPERATIONAL"  # broadcast: every node stops its PDOs
        self._wait_for_nodes()
        for nid, node in self.nodes.items():
            self._check_node(nid, node)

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

    def activate(self) -> None:
        """NMT start, cyclic synchronous torque at the hold torque, CiA 402 walk to Operation
        enabled.

        :raises HalActivationError: a drive stays in FAULT or does not reach Operation enabled.
        """
        if self.network is None:
            raise HalActivationError("configure() first")
        self.network.nmt.state = "OPERATIONAL"
        for nid in p.DRIVE_IDS:
            sdo = self.nodes[nid].sdo
            sdo[p.MODES_OF_OPERATION].raw = p.MODE_CST
            self._mode_sent[nid] = p.MODE_CST
            # enabled drives hold the pretension torque until the first cyclic command
            sdo[p.TARGET_TORQUE].raw = p.saturate_i16(self.hold_torque_n_m / p.TORQUE_SCALE_N_M)
            if p.cia402_state(sdo[p.STATUSWORD].raw) == "FAULT":
                sdo[p.CONTROLWORD].raw = p.CW_FAULT_RESET
            for word, state in (
                (p.CW_SHUTDOWN, "READY TO SWITCH ON"),
                (p.CW_SWITCH_ON, "SWITCHED ON"),
                (p.CW_ENABLE_OPERATION, "OPERATION ENABLED"),
            ):
                sdo[p.CONTROLWORD].raw = word
                self._wait_state(nid, state)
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
        self.network.nmt.state = "PRE-OPERATIONAL"

    def close(self) -> None:
        """Disconnect from the bus (and shut it down if this backend opened it)."""
        if self.network is not None:
            self.network.notifier.stop()
            self.network = None
        if self._own_bus and self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def healthy(self) -> bool:
        """The notifier's receive thread is alive and has not died on an exception."""
        net = self.network
        if net is None or net.notifier is None:
            return False
        return net.notifier.exception is None and not net.notifier.stopped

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
        return Status.ERROR if fault.startswith("bus") else Status.OK

    def _drive_fault(self) -> str:
        """Why the drives cannot be trusted now, or '' (judged on cached values only)."""
        if not self.healthy():
            return "bus receive thread stopped"
        if self.last_error:
            return f"bus error: {self.last_error}"
        wall = time.monotonic()
        c = self.cache
        for nid in p.DRIVE_IDS:  # a sensor node's lost heartbeat makes its data stale instead
            age = wall - c.heartbeat_wall_s[nid]
            if not age <= self.heartbeat_timeout_s:
                what = "never received" if math.isnan(age) else f"{1000 * age:.0f} ms old"
                return f"node {nid} ({NODE_KINDS[nid]}) heartbeat lost ({what})"
        if not self.active:
            return ""
        for nid in p.DRIVE_IDS:
            slot = c.drives[nid]
            if slot.emcy_code:
                return f"drive {nid} emergency 0x{slot.emcy_code:04X}"
            state = p.cia402_state(slot.statusword)
            if state != "OPERATION ENABLED" and slot.status_sync >= 0:
                return f"drive {nid} left Operation enabled ({state})"
        return ""

    def _write_internal(self, now_s: float, command: DriveCommand) -> Status:
        net = self.network
        if net is None:
            return Status.ERROR
        mode = p.MODE_CST if command.mode == DriveMode.TORQUE else p.MODE_CSV
        cw = p.CW_ENABLE_OPERATION if command.enable else p.CW_SWITCH_ON
        r = self.drum_radius_m
        try:
            for k, nid in enumerate(p.DRIVE_IDS):
                if self._mode_sent[nid] != mode:
                    lay2 = self._rpdo2[nid]
                    self._bus.send(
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
                self._bus.send(msg)
            self.cache.sync_index += 1
            self._sync_times[self.cache.sync_index % SYNC_HISTORY] = now_s
            self._bus.send(self._sync_msg)
        except can.CanError as exc:
            self.send_errors += 1
            self.last_error = str(exc) or type(exc).__name__
            return Status.ERROR
        return Status.OK
