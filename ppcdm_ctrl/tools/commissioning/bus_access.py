"""The bus the commissioning commands listen on, the daemon's lock, and what they hear.

A ``--bus`` spec takes the forms ``ppcdm plant --bus`` accepts (its parser,
:func:`sim_plant.devices.cli.parse_bus`: ``virtual[:CHANNEL]``, ``socketcan:IFACE``,
``udp_multicast:GROUP``, ``udp_multicast:[GROUP]:PORT``) and, beyond them, any python-can
interface as ``INTERFACE:CHANNEL`` (``pcan:PCAN_USBBUS1``, ``slcan:/dev/ttyACM0``, ...) with the
bitrate given apart. Without ``--bus`` the rig file's ``hal.bus`` is used.

The bus is opened as the daemon opens it (:func:`hal.canopen.backend.open_bus`, own frames
echoed back); :class:`Observer` tells the echoes (``is_rx`` False) from the other nodes' frames.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import can
import canopen

from hal.canopen import profile as p
from hal.canopen.backend import open_bus
from hal.errors import HalConfigurationError
from ppcdm_ctrl.model.params import UDP_MULTICAST_PORT, Rig
from ppcdm_ctrl.runtime.latch import StateDir
from sim_plant.devices.cli import parse_bus

DEFAULT_BITRATE = 1_000_000
NOTIFIER_CYCLE_S = 0.1  # the receive thread's timeout: how long its stop may take


class CommissioningError(RuntimeError):
    """The command cannot do its job (bus cannot be opened, daemon holds the rig, silent bus):
    one line for the user, exit 1."""


@dataclass(frozen=True)
class BusTarget:
    """Where to listen: python-can's interface, channel, bitrate (and udp_multicast's port)."""

    interface: str
    channel: str
    bitrate: int = DEFAULT_BITRATE
    port: int = UDP_MULTICAST_PORT

    @property
    def label(self) -> str:
        if self.interface == "udp_multicast":
            return f"udp_multicast:[{self.channel}]:{self.port}"
        return f"{self.interface}:{self.channel}"


def parse_bus_spec(spec: str, bitrate: int = DEFAULT_BITRATE) -> BusTarget:
    """A ``--bus`` spec -> :class:`BusTarget`.

    :raises ValueError: a spec neither ``ppcdm plant --bus`` nor python-can knows (the message
        lists the forms and python-can's interfaces).
    """
    try:
        args = parse_bus(spec)
    except ValueError as exc:
        kind, _, channel = spec.partition(":")
        if kind in ("virtual", "socketcan", "udp_multicast") or kind not in can.VALID_INTERFACES:
            others = ", ".join(sorted(can.VALID_INTERFACES))
            raise ValueError(
                f"{exc}; or INTERFACE:CHANNEL with INTERFACE one of python-can's: {others}"
            ) from None
        if not channel:
            raise ValueError(f"--bus: {spec!r}: write {kind}:CHANNEL") from None
        return BusTarget(kind, channel, bitrate)
    port = args.get("port", UDP_MULTICAST_PORT)
    return BusTarget(args["interface"], args["channel"], bitrate, port)


def target_from_rig(rig: Rig) -> BusTarget:
    """The bus of the rig file's ``hal.bus``."""
    s = rig.hal.bus
    return BusTarget(s.interface, s.channel, s.bitrate, s.port)


def open_target(target: BusTarget) -> can.BusABC:
    """Open the bus.

    :raises CommissioningError: it cannot be opened (no such interface, driver missing).
    """
    try:
        return open_bus(target.interface, target.channel, target.bitrate, target.port)
    except HalConfigurationError as exc:
        raise CommissioningError(str(exc)) from None
    except ImportError as exc:  # a python-can interface whose vendor library is missing
        raise CommissioningError(
            f"cannot open CAN bus {target.label}: its driver is not installed ({exc})"
        ) from None
    except Exception as exc:  # python-can's vendor wrappers fail in their own ways (kvaser
        # without canlib raises NameError): at this boundary every failure is "cannot open"
        raise CommissioningError(
            f"cannot open CAN bus {target.label}: {type(exc).__name__}: {exc} (is the "
            "adapter's vendor library installed?)"
        ) from None


def state_dir_of(rig: Rig) -> str:
    """The daemon's state directory (its lock), as ``ppcdm run`` and ``ppcdm reset`` find it."""
    d = rig.daemon
    return d.state_dir if d.state_dir is not None else d.record_dir


def refuse_if_daemon_owns(rig: Rig, what: str) -> None:
    """Refuse while a daemon holds the rig's state directory lock (it owns the bus: a second
    master's SDO requests or SYNC would disturb it, and its supervision takes them for
    another master).

    :raises CommissioningError: naming the daemon's pid and the lock's directory.
    """
    path = state_dir_of(rig)
    holder = StateDir.holder_pid(path)
    if holder is not None:
        pid = "?" if holder < 0 else str(holder)
        raise CommissioningError(
            f"a ppcdm daemon (pid {pid}) holds {path}: it owns the bus; not running {what} "
            "beside it (stop it first: systemctl stop ppcdm, or end `ppcdm run`)"
        )


@dataclass
class Heard:
    """One node's heartbeats: the last NMT state byte, how many, when."""

    state: int
    count: int = 1
    first_s: float = math.nan
    last_s: float = math.nan
    gaps_s: list[float] = field(default_factory=list)

    def period_ms(self) -> float | None:
        """The median gap between its heartbeats, or None with fewer than two."""
        if not self.gaps_s:
            return None
        gaps = sorted(self.gaps_s)
        return 1000.0 * gaps[len(gaps) // 2]


FrameSink = Callable[[can.Message], None]


class Observer(can.Listener):
    """What the other nodes send (own echoes are told apart): heartbeats per node, foreign and
    own SYNCs, and every frame to an optional *sink* (called in the receive thread)."""

    def __init__(self, sink: FrameSink | None = None) -> None:
        self.lock = threading.Lock()
        self.heard: dict[int, Heard] = {}
        self.foreign_syncs = 0
        self.sdo_answers: set[int] = set()  # nodes that sent an SDO response (0x580 + id)
        self.frames = 0
        self.sink = sink

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_extended_id or msg.is_remote_frame:
            return
        cob = msg.arbitration_id
        if not msg.is_rx:  # our own frame, echoed
            if cob == p.SYNC_COB_ID and self.sink is not None:
                self.sink(msg)
            return
        self.frames += 1
        if p.HEARTBEAT_BASE < cob <= p.HEARTBEAT_BASE + 127 and len(msg.data) == 1:
            self._heartbeat(cob - p.HEARTBEAT_BASE, msg.data[0] & 0x7F, msg.timestamp)
        elif cob == p.SYNC_COB_ID:
            self.foreign_syncs += 1
        elif p.SDO_TX_BASE < cob <= p.SDO_TX_BASE + 127:
            self.sdo_answers.add(cob - p.SDO_TX_BASE)
        if self.sink is not None:
            self.sink(msg)

    def _heartbeat(self, nid: int, state: int, t: float) -> None:
        with self.lock:
            h = self.heard.get(nid)
            if h is None:
                self.heard[nid] = Heard(state, first_s=t, last_s=t)
                return
            if len(h.gaps_s) < 1000 and state != 0 and h.state != 0:  # boot-up: no period
                h.gaps_s.append(t - h.last_s)
            h.state, h.count, h.last_s = state, h.count + 1, t

    def snapshot(self) -> dict[int, Heard]:
        with self.lock:
            return {
                nid: Heard(h.state, h.count, h.first_s, h.last_s, list(h.gaps_s))
                for nid, h in self.heard.items()
            }


def nmt_name(state: int | None) -> str:
    """The NMT state a heartbeat byte says, or ``-`` (never heard)."""
    if state is None:
        return "-"
    return p.NMT_STATE_NAMES.get(state, f"0x{state:02X}?")


def listen(bus: can.BusABC, observer: Observer) -> canopen.Network:
    """A canopen network on *bus* (for SDO reads) with *observer* hearing every frame, its
    receive thread started; end it with :func:`stop_listening` (the bus stays open)."""
    network = canopen.Network(bus)
    network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
    # canopen annotates the list by its first item; its Notifier takes any can.Listener
    cast("list[can.Listener]", network.listeners).append(observer)
    network.connect()
    return network


def stop_listening(network: canopen.Network) -> None:
    """Stop the network's receive thread (not the bus: the caller opened it)."""
    if network.notifier is not None:
        network.notifier.stop(1.0)
