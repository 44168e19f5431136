"""The software rig as CANopen devices on a bus: the plant behind three drives and four sensors.

``EmulatedRig(network, rig, scenario, control_period_s, clocking)`` builds the plant (cables
attached, drives braked until enabled), and the devices of the rig's bus file (``hal.bus_file``,
else the shipped scale rig's; or the compiled ``layout`` given): one
:class:`~sim_plant.devices.drive.DriveNode` per winch drive and one
:class:`~sim_plant.devices.sensor_nodes.SensorNode` per sensor node, each with the node id,
object dictionary (its EDS or DCF), PDOs and scaling the file gives it, all on the
given canopen ``Network`` (or python-can bus), boots them (boot-up frame, PRE-OPERATIONAL,
heartbeat) and answers every SYNC: pending synchronous RPDOs take effect, then (``clocking=
"sync"``) the physics advances by ``control_period_s``, then the due TPDOs go out. The plant's
truth is recorded every physics step, as :class:`~sim_plant.backend.DirectPlantBackend` does.

``clocking="sync"`` is lockstep and deterministic (tests): the master's SYNC is the clock;
:meth:`EmulatedRig.wait_answered` waits until SYNC n has been answered. ``clocking="realtime"``:
:meth:`EmulatedRig.start` runs the physics in a thread paced by ``time.monotonic()`` (in chunks
when late, counting the late episodes); SYNC only samples and transmits.

Device faults: the scenario's ``device_faults`` at their start times (plant time), and at run
time :meth:`~EmulatedRig.silence`, :meth:`~EmulatedRig.emergency`,
:meth:`~EmulatedRig.bus_quiet` and :meth:`~EmulatedRig.restore`.

Communication supervision: a thread calls every node's
:meth:`~sim_plant.devices.node.DeviceNode.supervise` every ``SUPERVISE_PERIOD_S`` (the drives'
heartbeat consumer of the master and their RPDO deadline). A real device's receive path never
waits for its application; here seven devices and the physics share one receive thread, so
time in which that thread was answering a SYNC, or in which the supervision thread itself
could not run for ``STALL_S`` (the process stalled: the lock held by the physics, the CPU
taken), is not counted against the master: a frame may still be queued behind it. With
``clocking="sync"`` the RPDO deadline runs on the plant's clock: lockstep runs on simulated
time, the wall-clock gaps between a healthy master's RPDOs are whatever the test process
makes them, and a master that stops sending also stops the physics.

Heartbeats: on the wall clock by default. A lockstep rig given a
:class:`~hal.canopen.heartbeat_clock.SteppedClock` (``heartbeat_clock``; the master's backend
gets the same one) advances it to the plant's time after each physics advance, which sends the
heartbeats that became due (the devices' and the master's), and judges its devices' heartbeat
consumers and RPDO deadlines at each SYNC on that time, not in the supervision thread: a
wall-clock stall of the process is then no lost heartbeat, and a lost one is found at the same
SYNC in every run.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from pathlib import Path
from typing import Literal

import can
import canopen
import numpy as np

from hal.canopen.bus_layout import BusLayout, load_bus_layout
from hal.canopen.heartbeat_clock import WALL_CLOCK, HeartbeatClock, SteppedClock
from ppcdm_ctrl.model.bus_schema import default_bus_file
from ppcdm_ctrl.model.params import Rig
from sim_plant.devices.drive import DriveNode
from sim_plant.devices.node import DeviceNode
from sim_plant.devices.sensor_nodes import SensorNode
from sim_plant.observe import TruthRecord
from sim_plant.plant import REALTIME_CHUNK_STEPS, Plant
from sim_plant.scenario import DeviceFault, Scenario

Clocking = Literal["sync", "sync-wall", "realtime"]
MAX_SYNC_GAP_PERIODS = 10  # sync-wall: a longer gap between SYNCs advances at most this much
CHUNK_S = 0.002  # realtime: physics stepped per lock hold
LATE_S = 0.005  # realtime: a backlog beyond this is a late episode
NOTIFIER_CYCLE_S = 0.1  # receive timeout of a network made here (bounds close())
SUPERVISE_PERIOD_S = 0.01  # the devices' communication supervision (heartbeat, RPDO deadline)
STALL_S = 0.03  # a supervision cycle this late: the process stalled, restart the deadlines


def rig_bus_layout(rig: Rig) -> BusLayout:
    """The compiled bus file of *rig*: ``hal.bus_file`` (absolute, as ``load_rig`` leaves it;
    a relative one is taken from the working directory), else the shipped scale rig's.

    :raises ConfigError: the bus file or one of its EDS files is not valid.
    """
    f = rig.hal.bus_file
    return load_bus_layout(default_bus_file() if f is None else Path(f))


class EmulatedRig:
    """The rig's seven CANopen devices around one plant.

    :param network: a canopen ``Network`` (connected, i.e. with a notifier) or a python-can bus
        (then a network is made and connected here, and disconnected by :meth:`close`).
    :param control_period_s: the SYNC period; ``sync`` clocking advances the physics this much
        per SYNC.
    :param record: keep the truth of every physics step (:meth:`record`).
    :param layout: the compiled bus to emulate (default: :func:`rig_bus_layout` of *rig*).
    :param heartbeat_clock: the devices' heartbeat clock (default: the wall clock); a
        :class:`~hal.canopen.heartbeat_clock.SteppedClock` (``sync`` clocking only) is advanced
        with the plant (see the module docstring).
    """

    def __init__(
        self,
        network: canopen.Network | can.BusABC,
        rig: Rig,
        scenario: Scenario,
        control_period_s: float,
        clocking: Clocking = "sync",
        record: bool = True,
        layout: BusLayout | None = None,
        heartbeat_clock: HeartbeatClock = WALL_CLOCK,
    ) -> None:
        if clocking not in ("sync", "sync-wall", "realtime"):
            raise ValueError(
                f"clocking must be 'sync', 'sync-wall' or 'realtime', not {clocking!r}"
            )
        stepped = heartbeat_clock if isinstance(heartbeat_clock, SteppedClock) else None
        if stepped is not None and clocking != "sync":
            raise ValueError(
                f"a stepped heartbeat clock needs clocking='sync' (simulated time), not "
                f"{clocking!r}: with {clocking!r} the heartbeats run on the wall clock"
            )
        if not control_period_s > 0:
            raise ValueError(f"control_period_s must be > 0, not {control_period_s!r}")
        self.layout = layout if layout is not None else rig_bus_layout(rig)
        ids = self.layout.node_ids
        bad = [f for f in scenario.device_faults if f.node is not None and f.node not in ids]
        if bad:
            nodes = ", ".join(str(f.node) for f in bad)
            raise ValueError(f"device_faults name node(s) {nodes} not on the bus {ids}")
        self._own_network = isinstance(network, can.BusABC)
        if isinstance(network, can.BusABC):
            network = canopen.Network(network)
            network.NOTIFIER_CYCLE = NOTIFIER_CYCLE_S
            network.connect()
        self.network: canopen.Network = network
        self.rig = rig
        self.scenario = scenario
        self.control_period_s = control_period_s
        self.clocking: Clocking = clocking
        self._last_sync_wall: float | None = None
        self.lock = threading.RLock()
        self.plant = Plant(
            rig,
            scenario,
            cables_attached=True,
            drive_mode="velocity",
            chunk_steps=REALTIME_CHUNK_STEPS,  # a device answers SYNC within a few ms
        )
        for i in range(len(self.layout.drives)):
            self.plant.set_drive(i, "brake", 0.0)
        self.dt = scenario.physics_dt_s
        self._record = TruthRecord(scenario.duration_s, self.dt) if record else None
        self._append()
        self._t_target = self.plant.t
        self.drives = [DriveNode(d, self.plant, self.lock) for d in self.layout.drives]
        self.sensors = [SensorNode(n, self.plant, self.lock) for n in self.layout.sensors.values()]
        self.nodes: dict[int, DeviceNode] = {n.id: n for n in (*self.drives, *self.sensors)}
        self.heartbeat_clock = heartbeat_clock
        self._stepped = stepped
        if stepped is not None:
            stepped.advance_to(self.plant.t)
        for node in self.nodes.values():
            node.heartbeat_clock = heartbeat_clock
            if clocking == "sync":
                node.rpdo_clock = self._plant_time
        self._faults = list(scenario.device_faults)
        self._fault_state = ["pending"] * len(self._faults)
        self.quiet = False
        self.syncs = 0
        self._answered = 0
        self._answered_cond = threading.Condition()
        self.late_episodes = 0
        self.max_lag_s = 0.0
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._in_sync = False
        self._supervised_since = time.monotonic()
        self._stop_supervision = threading.Event()
        self.stall_restarts: list[tuple[float, float]] = []  # (monotonic, stall s), bounded
        for node in self.nodes.values():
            self.network.add_node(node)
        self.network.subscribe(self.layout.sync_cob_id, self._on_sync)
        with self.lock:
            self._check_faults()
        for node in self.nodes.values():
            node.boot()
        self._supervisor = threading.Thread(
            target=self._supervise, name="emulated-rig-supervision", daemon=True
        )
        self._supervisor.start()

    # --- physics ---------------------------------------------------------------------------
    def _append(self) -> None:
        if self._record is not None:
            self._record.append(self.plant.truth())

    def record(self) -> np.ndarray:
        """The truth of every physics step so far (rows in TRUTH_COLUMNS order)."""
        if self._record is None:
            raise RuntimeError("this rig was built with record=False")
        with self.lock:
            return self._record.view().copy()

    def _step(self) -> None:
        self.plant.step()
        self._append()

    def advance(self, seconds: float) -> None:
        """Step the physics by *seconds* (to the nearest step; under the lock)."""
        with self.lock:
            self._t_target = min(self._t_target + seconds, self.scenario.duration_s)
            half = 0.5 * self.dt
            while self.plant.t < self._t_target - half:
                self._step()
            self._after_physics()
            if self._stepped is not None:
                self._stepped.advance_to(self.plant.t)  # sends the heartbeats now due
            if self.plant.t >= self.scenario.duration_s - half:
                self.finished.set()  # the scenario's end (sync clocking: physics stops here)

    def _plant_time(self) -> float:
        return self.plant.t

    def _after_physics(self) -> None:
        """The physics advanced (under the lock): scheduled faults, quick-stop ramps."""
        self._check_faults()
        for drive in self.drives:
            drive.update_quick_stop()

    # --- communication supervision -----------------------------------------------------------
    def _supervise(self) -> None:
        previous = time.monotonic()
        while not self._stop_supervision.wait(SUPERVISE_PERIOD_S):
            with self.lock:
                now = time.monotonic()
                if self._in_sync or now - previous > STALL_S:
                    self._supervised_since = now
                    if not self._in_sync and len(self.stall_restarts) < 10_000:
                        self.stall_restarts.append((now, now - previous))
                previous = now
                if self._in_sync or self._stepped is not None:
                    continue  # a stepped clock's supervision runs at each SYNC
                for node in self.nodes.values():
                    node.supervise(now, self._supervised_since)

    # --- SYNC ------------------------------------------------------------------------------
    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        try:
            self._in_sync = True
            self._answer_sync()
        finally:
            self._supervised_since = time.monotonic()
            self._in_sync = False

    def _answer_sync(self) -> None:
        out = []
        with self.lock:
            self.syncs += 1
            for node in self.nodes.values():
                node.sync_apply()
            if self.clocking == "sync":
                self.advance(self.control_period_s)
                if self._stepped is not None:
                    now = self._stepped.now()
                    for node in self.nodes.values():
                        node.supervise(now, -math.inf)
            elif self.clocking == "sync-wall":
                # the physics follows the wall clock between SYNCs, so a late or missed SYNC
                # (an overrun of the controller) is seen by the payload as in real life
                now = time.monotonic()
                gap = (
                    self.control_period_s
                    if self._last_sync_wall is None
                    else now - self._last_sync_wall
                )
                self._last_sync_wall = now
                self.advance(min(gap, MAX_SYNC_GAP_PERIODS * self.control_period_s))
            for node in self.nodes.values():
                out.append((node, node.sync_frames()))
        for node, frames in out:
            node.transmit(frames)
        with self._answered_cond:
            self._answered += 1
            self._answered_cond.notify_all()

    @property
    def answering(self) -> bool:
        """The rig is answering a SYNC now (physics, TPDOs)."""
        return self._in_sync

    @property
    def answered(self) -> int:
        """How many SYNCs the rig has answered (physics advanced, TPDOs sent)."""
        return self._answered

    def wait_answered(self, n: int, timeout: float = 1.0) -> bool:
        """Wait until SYNC number *n* (counting from 1) has been answered."""
        with self._answered_cond:
            return self._answered_cond.wait_for(lambda: self._answered >= n, timeout)

    # --- realtime --------------------------------------------------------------------------
    def start(self) -> None:
        """``realtime`` clocking: run the physics in a thread, paced by ``time.monotonic()``."""
        if self.clocking != "realtime":
            raise RuntimeError("start() is for clocking='realtime'; SYNC drives 'sync' clocking")
        if self._thread is not None:
            raise RuntimeError("already started")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="emulated-rig-physics", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the physics thread (the devices keep answering)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None

    def _run(self) -> None:
        dt = self.dt
        plant = self.plant
        chunk = max(1, round(CHUNK_S / dt))
        late_steps = max(2, round(LATE_S / dt))
        end_step = round(self.scenario.duration_s / dt)
        t0 = time.monotonic() - plant.step_index * dt
        behind = False
        while not self._stop.is_set():
            due = min(int((time.monotonic() - t0) / dt), end_step) - plant.step_index
            if due > 0:
                if due > late_steps:
                    if not behind:
                        self.late_episodes += 1
                        behind = True
                    self.max_lag_s = max(self.max_lag_s, due * dt)
                else:
                    behind = False
                with self.lock:
                    for _ in range(min(due, chunk)):
                        self._step()
                    self._t_target = plant.t
                    self._after_physics()
                continue
            if plant.step_index >= end_step:
                self.finished.set()
                return
            deadline = t0 + (plant.step_index + 1) * dt
            wait = deadline - time.monotonic()
            if wait > 0:
                time.sleep(wait)

    # --- device faults ---------------------------------------------------------------------
    def _check_faults(self) -> None:
        t = self.plant.t + 1e-9
        for k, f in enumerate(self._faults):
            state = self._fault_state[k]
            if state == "pending" and t >= f.start_s:
                if t < f.start_s + f.duration_s:
                    self._activate(f, True)
                    self._fault_state[k] = "active"
                else:
                    self._fault_state[k] = "done"
            elif state == "active" and t >= f.start_s + f.duration_s:
                self._activate(f, False)
                self._fault_state[k] = "done"

    def _activate(self, f: DeviceFault, on: bool) -> None:
        if f.kind == "bus_quiet":
            self._set_quiet(on)
            return
        assert f.node is not None  # DeviceFault requires it for every kind but bus_quiet
        node = self.nodes[f.node]
        if f.kind == "silent":
            node.set_silenced(on)
        elif on:
            node.emergency()
        else:
            node.clear_emergency()

    def _set_quiet(self, on: bool) -> None:
        self.quiet = on
        for node in self.nodes.values():
            node.set_quiet(on)

    def _node(self, node_id: int) -> DeviceNode:
        try:
            return self.nodes[node_id]
        except KeyError:
            raise ValueError(f"node {node_id} is not on the bus {self.layout.node_ids}") from None

    def silence(self, node_id: int) -> None:
        """The node falls silent: no PDO, no heartbeat, no SDO answer; it hears nothing."""
        self._node(node_id).set_silenced(True)

    def emergency(self, node_id: int, code: int = 0x2310) -> None:
        """The node raises an emergency (EMCY); a drive goes to FAULT and brakes. The cause
        stays until :meth:`restore`; a drive then needs a fault reset."""
        self._node(node_id).emergency(code)

    def bus_quiet(self) -> None:
        """Nothing is transmitted at all (the devices still hear the bus)."""
        self._set_quiet(True)

    def restore(self) -> None:
        """End every device fault (run-time and scheduled ones that have started)."""
        with self.lock:
            for k, state in enumerate(self._fault_state):
                if state == "active":
                    self._fault_state[k] = "done"
        self._set_quiet(False)
        for node in self.nodes.values():
            node.set_silenced(False)
            node.clear_emergency()

    # --- status ----------------------------------------------------------------------------
    def stats(self) -> dict[str, float | int]:
        """Counters for a status line."""
        nodes = self.nodes.values()
        return {
            "t_s": self.plant.t,
            "syncs": self.syncs,
            "tpdos_sent": sum(n.tpdos_sent for n in nodes),
            "tpdos_skipped": sum(n.tpdos_skipped for n in nodes),
            "rpdos_received": sum(n.rpdos_received for n in nodes),
            "rpdos_bad": sum(n.rpdos_bad_length + n.rpdos_rejected for n in nodes),
            "frames_dropped": sum(n.frames_dropped for n in nodes),
            "send_errors": sum(n.send_errors for n in nodes),
            "late_episodes": self.late_episodes,
            "max_lag_s": self.max_lag_s,
        }

    # --- lifetime --------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the physics, take the nodes off the network (and disconnect one made here)."""
        self.stop()
        self._stop_supervision.set()
        self._supervisor.join(5.0)
        net = self.network
        with contextlib.suppress(KeyError, ValueError):
            net.unsubscribe(self.layout.sync_cob_id, self._on_sync)
        for node_id in list(self.nodes):
            self.nodes[node_id].shutdown()
            if node_id in net:
                del net[node_id]
        if self._own_network and net.notifier is not None:
            net.notifier.stop()

    def __enter__(self) -> EmulatedRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
