"""``ppcdm bus monitor``: the rig's PDOs decoded in SI units, one line per SYNC cycle.

The rig's PDOs are synchronous: a node sends them when it receives SYNC. On a live rig the
master (the daemon) produces SYNC and the monitor only listens; each SYNC it sees closes the
previous cycle's line. With nobody producing SYNC (no daemon), nothing flows: the monitor says
so after ``timeout_s`` and ends (exit 1). ``sync_hz`` makes the monitor produce SYNC itself,
for a rig whose nodes are OPERATIONAL without a master (after commissioning by hand): it first
listens ``SYNC_GUARD_S`` and refuses if another node already sends SYNC (two producers break
CiA 301, and the daemon would take the second for another master and FAULT), and stops at once
if one appears later. SYNC alone moves nothing: the drives act on RPDOs, which the monitor never
sends. It sends no NMT command: nodes in PRE-OPERATIONAL send no PDOs, and the timeout message
names them.

Values are shown as people read them: angles in deg (a drum's position in revolutions), rates
in deg/s, drum speeds in rad/s, torques in N m, tensions in N, lengths in m, and a drive's
statusword as its CiA 402 state name.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can
import canopen
from can.broadcastmanager import ThreadBasedCyclicSendTask

from hal.canopen import profile as p
from ppcdm_ctrl.tools.commissioning.bus_access import (
    CommissioningError,
    Observer,
    listen,
    nmt_name,
    stop_listening,
)
from ppcdm_ctrl.tools.commissioning.expected import (
    RATED_TORQUE,
    ExpectedNode,
    ExpectedPdo,
    ExpectedRig,
    MappedField,
)
from ppcdm_ctrl.tools.commissioning.sdo_read import SdoReader

SYNC_GUARD_S = 0.5
DRAIN_S = 0.05  # after the end: the last SYNC's PDOs still on their way
FRAME_QUEUE = 20_000
DEG = 180.0 / math.pi


@dataclass(frozen=True)
class Display:
    """How one field is shown: its key in JSON, its unit, its SI -> shown factor, format."""

    key: str
    unit: str
    factor: float
    fmt: str


def display_of(role: str, f: MappedField) -> Display:
    """Angles in deg (a drum's position in rev), rates in deg/s (a drum's speed in rad/s)."""
    drum = role == "winch_drive"
    if f.dimension == "angle":
        if drum:
            return Display(f"{f.signal}_rev", "rev", 1 / (2 * math.pi), ".3f")
        return Display(f"{f.signal}_deg", "deg", DEG, ".3f")
    if f.dimension == "angular_velocity":
        if drum:
            return Display(f"{f.signal}_rad_s", "rad/s", 1.0, ".3f")
        return Display(f"{f.signal}_deg_s", "deg/s", DEG, ".3f")
    unit, key, fmt = {
        "torque": ("N m", "n_m", ".3f"),
        "force": ("N", "n", ".2f"),
        "length": ("m", "m", ".4f"),
    }.get(f.dimension, ("", "", "d"))
    return Display(f"{f.signal}_{key}" if key else f.signal, unit, 1.0, fmt)


@dataclass(frozen=True)
class _Decoder:
    """One PDO's decoding: its node, struct, and per field the display and SI factor."""

    node: ExpectedNode
    pdo: ExpectedPdo
    codec: object  # struct.Struct
    fields: tuple[tuple[MappedField, Display, float], ...]

    def decode(self, data: bytes) -> dict[str, float | int | str] | None:
        codec = self.codec
        if len(data) != codec.size:  # type: ignore[attr-defined]
            return None
        raw = codec.unpack(data)  # type: ignore[attr-defined]
        out: dict[str, float | int | str] = {}
        for (f, d, factor), value in zip(self.fields, raw, strict=True):
            if f.signal == "statusword":
                out["state"] = p.cia402_state(value)
            elif f.dimension == "raw":
                out[f.signal] = value
            else:
                out[d.key] = round((value * factor + f.offset) * d.factor, 9)
        return out


def decoders(rig: ExpectedRig, rated_torque_mnm: dict[int, int]) -> dict[int, _Decoder]:
    """COB-ID -> decoder for every PDO of *rig* (per mille torques scaled by the rated torque
    read from the drive, where the layout needs it)."""
    out = {}
    for node in rig.nodes:
        for pdo in node.pdos:
            codec = pdo.codec()
            fields = []
            for f in pdo.fields:
                factor = f.factor
                if math.isnan(factor) and not math.isnan(f.per_rated_n_m):
                    rated = rated_torque_mnm.get(node.node_id)
                    factor = math.nan if rated is None else rated * 1e-3 * f.per_rated_n_m
                fields.append((f, display_of(node.role, f), factor))
            out[pdo.cob_id] = _Decoder(node, pdo, codec, tuple(fields))
    return out


@dataclass
class Cycle:
    """What arrived between two SYNCs: per node name, its decoded values."""

    index: int
    t_s: float
    nodes: dict[str, dict[str, float | int | str]]

    def json(self) -> dict:
        """As JSON (a value that cannot be scaled, NaN, is null)."""
        nodes = {
            name: {
                k: None if isinstance(v, float) and not math.isfinite(v) else v
                for k, v in values.items()
            }
            for name, values in self.nodes.items()
        }
        return {"sync": self.index, "t_s": round(self.t_s, 6), "nodes": nodes}


class CycleFormat:
    """``sync N +T s | node key=value unit ... | ...``, in the rig's node order."""

    def __init__(self, rig: ExpectedRig, decs: dict[int, _Decoder]) -> None:
        self.rig = rig
        self.shown = {d.key: (f.signal, d) for dec in decs.values() for f, d, _ in dec.fields}

    def __call__(self, cycle: Cycle) -> str:
        parts = [f"sync {cycle.index:6d} {cycle.t_s:+9.3f} s"]
        for node in self.rig.nodes:
            values = cycle.nodes.get(node.name)
            if not values:
                continue
            items = []
            for key, v in values.items():
                if key == "state":
                    items.append(str(v))
                    continue
                label, d = self.shown.get(key, (key, None))
                if d is None or not isinstance(v, float):
                    items.append(f"{label}={v}")
                else:
                    items.append(f"{label}={v:{d.fmt}}" + (f" {d.unit}" if d.unit else ""))
            parts.append(f"{node.name}: " + " ".join(items))
        return " | ".join(parts)


class Monitor:
    """Listen on *bus* and hand every SYNC cycle to *emit* until *duration_s* (None: until
    :meth:`stop`)."""

    def __init__(
        self,
        bus: can.BusABC,
        label: str,
        rig: ExpectedRig,
        emit: Callable[[Cycle], None],
        sync_hz: float | None = None,
        timeout_s: float = 2.0,
        every: int = 1,
    ) -> None:
        self.bus = bus
        self.label = label
        self.rig = rig
        self.emit = emit
        self.sync_hz = sync_hz
        self.timeout_s = timeout_s
        self.every = max(1, every)
        self.frames: queue.Queue[can.Message] = queue.Queue(FRAME_QUEUE)
        self.dropped = 0
        self.observer = Observer(self._put)
        self.cycles = 0
        self.decoders: dict[int, _Decoder] = {}
        self._stop = threading.Event()
        self._sync_task: ThreadBasedCyclicSendTask | None = None
        self._cycle: Cycle | None = None
        self._syncs = 0
        self._t0 = math.nan

    def _put(self, msg: can.Message) -> None:
        try:
            self.frames.put_nowait(msg)
        except queue.Full:
            self.dropped += 1

    def stop(self) -> None:
        self._stop.set()

    def run(self, duration_s: float | None = None) -> int:
        """Monitor; returns the number of cycles emitted.

        :raises CommissioningError: no SYNC within the timeout, or another SYNC producer.
        """
        network = listen(self.bus, self.observer)
        try:
            self.decoders = decoders(self.rig, self._rated_torques(network))
            if self.sync_hz is not None:
                self._start_sync()
            return self._loop(duration_s)
        finally:
            if self._sync_task is not None:
                self._sync_task.stop()
            stop_listening(network)

    def _rated_torques(self, network: canopen.Network) -> dict[int, int]:
        wanted = [n for n in self.rig.nodes if n.reads_rated_torque]
        if not wanted:
            return {}
        reader = SdoReader(network)
        out = {}
        for n in wanted:
            value = reader.read(n.node_id, RATED_TORQUE).unsigned()
            if value:
                out[n.node_id] = value
        return out

    def _start_sync(self) -> None:
        assert self.sync_hz is not None
        time.sleep(SYNC_GUARD_S)
        if self.observer.foreign_syncs:
            raise CommissioningError(
                f"another node sends SYNC on {self.label} ({self.observer.foreign_syncs} in "
                f"{SYNC_GUARD_S:g} s: a master is running): not producing a second one; run "
                "without --sync to follow its cycles"
            )
        msg = can.Message(arbitration_id=self.rig.sync_cob_id, data=b"", is_extended_id=False)
        self._sync_task = ThreadBasedCyclicSendTask(
            self.bus, threading.Lock(), msg, 1.0 / self.sync_hz
        )

    def _loop(self, duration_s: float | None) -> int:
        start = time.monotonic()
        end = math.inf if duration_s is None else start + duration_s
        foreign_at_start = self.observer.foreign_syncs
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= end:
                break
            if self._syncs == 0 and now - start > self.timeout_s:
                raise CommissioningError(self._no_sync_text(self.timeout_s))
            if self._sync_task is not None and self.observer.foreign_syncs > foreign_at_start:
                self._sync_task.stop()
                self._sync_task = None
                raise CommissioningError(
                    f"another node started sending SYNC on {self.label}: stopped producing it"
                )
            try:
                self._take(self.frames.get(timeout=min(0.05, max(0.0, end - now))))
            except queue.Empty:
                continue
        if self._sync_task is not None:  # no SYNC after the end, so the last line is whole
            self._sync_task.stop()
            self._sync_task = None
        drain_end = time.monotonic() + DRAIN_S
        while (left := drain_end - time.monotonic()) > 0:
            try:
                self._take(self.frames.get(timeout=left))
            except queue.Empty:
                break
        if self._syncs == 0 and not self._stop.is_set():
            raise CommissioningError(self._no_sync_text(time.monotonic() - start))
        self._emit()
        return self.cycles

    def _take(self, msg: can.Message) -> None:
        """One frame: a SYNC closes the cycle, a PDO of the rig adds its values."""
        cob = msg.arbitration_id
        if cob == self.rig.sync_cob_id and not msg.data:
            self._emit()
            self._syncs += 1
            if math.isnan(self._t0):
                self._t0 = msg.timestamp
            self._cycle = Cycle(self._syncs, msg.timestamp - self._t0, {})
            return
        dec = self.decoders.get(cob)
        if dec is None or self._cycle is None or not msg.is_rx:
            return
        values = dec.decode(bytes(msg.data))
        if values is not None:
            self._cycle.nodes.setdefault(dec.node.name, {}).update(values)

    def _emit(self) -> None:
        cycle = self._cycle
        if cycle is not None and cycle.nodes and cycle.index % self.every == 0:
            self.emit(cycle)
            self.cycles += 1
        self._cycle = None

    def _no_sync_text(self, waited_s: float) -> str:
        heard = self.observer.snapshot()
        pre = [
            f"{n.node_id} ({n.name})"
            for n in self.rig.nodes
            if n.node_id in heard and heard[n.node_id].state != p.NMT_OPERATIONAL
        ]
        silent = [f"{n.node_id}" for n in self.rig.nodes if n.node_id not in heard]
        text = (
            f"no SYNC on {self.label} within {waited_s:.3g} s: the rig's PDOs are "
            "synchronous (sent on SYNC) and nobody produces it (no master running); with the "
            "nodes OPERATIONAL, --sync HZ produces it"
        )
        if pre:
            states = {nmt_name(heard[int(s.split()[0])].state) for s in pre}
            text += f"; node(s) {', '.join(pre)} are {'/'.join(sorted(states))}: no PDOs"
        if silent and len(silent) == len(self.rig.nodes):
            text += "; no heartbeat heard from any node either: is the bus connected?"
        elif silent:
            text += f"; no heartbeat from node(s) {', '.join(silent)}"
        return text
