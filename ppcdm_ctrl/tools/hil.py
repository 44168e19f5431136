"""Hardware in the loop: the controller's real CAN backend against the emulated rig on a bus.

Composition root of the HIL runs (tests, benchmarks, the demo daemon): it imports the simulator
lazily. Two clockings:

* ``sync`` (lockstep, deterministic, faster than real time): each SYNC advances the physics by
  one control period; the loop's clock waits until every frame the rig sent in answer has been
  decoded by the controller's receive thread before the next tick. One process, python-can's
  ``virtual`` bus. The heartbeats run on simulated time too: the backend and the emulated rig
  share one :class:`~hal.canopen.heartbeat_clock.SteppedClock`, which the rig advances with the
  plant; the master's heartbeat and the devices' go out as it passes their periods, and both
  the master's "heartbeat lost" check and the drives' consumers judge ages on it. A wall-clock
  stall of the process (a loaded machine) is no lost heartbeat then, and the wait for the
  rig's answer does not time out while the rig is busy answering or the process was stalled.
* ``realtime``: the physics runs in its own thread paced by the wall clock and the loop runs on
  the monotonic clock, exactly as on the rig (``virtual`` bus in one process, or SocketCAN).
"""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Callable
from typing import TYPE_CHECKING

import can
import numpy as np

from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.runtime.clock import Clock, MonotonicClock, SimulatedClock
from ppcdm_ctrl.tools.offline import ClosedLoopRun, ProgressHook, run_loop

if TYPE_CHECKING:
    from sim_plant.devices.emulated_rig import Clocking

LOCKSTEP_TIMEOUT_S = 0.5  # polling for an answer that does not come (the rig idle)
FIRST_ANSWER_TIMEOUT_S = 60.0  # the first SYNC may wait for numba to load the physics kernels
STALL_S = 0.05  # one poll this late: the process (or the GIL) was taken away, not counted
HUNG_S = 300.0  # waiting this long in all, however busy the rig: it is hung, go on


class CountingBus:
    """Wraps a python-can bus and counts the frames sent through it (thread-safe)."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.sent = 0
        self._lock = threading.Lock()
        original = bus.send

        def send(msg: can.Message, timeout: float | None = None) -> None:
            original(msg, timeout)
            with self._lock:
                self.sent += 1

        # on the bus object itself: the emulated rig holds the bus, not this wrapper
        bus.send = send  # type: ignore[method-assign]


class LockstepClock(SimulatedClock):
    """A simulated clock that, before each wake-up, waits for the rig's answers to arrive.

    The wait gives up (counted in :attr:`timeouts`) after polling LOCKSTEP_TIMEOUT_S for an
    answer while the rig was idle (a SYNC that never reached it). Time in which the rig was
    busy answering (*answering*), and polls that came back more than STALL_S late (the process
    was not running), do not count: a loaded machine slows a lockstep run but does not change
    it.
    """

    def __init__(
        self,
        rig_bus: CountingBus,
        received: Callable[[], int],
        answered: Callable[[], int],
        syncs_sent: Callable[[], int],
        answering: Callable[[], bool] = lambda: False,
    ) -> None:
        super().__init__()
        self.rig_bus = rig_bus
        self.received = received
        self.answered = answered
        self.syncs_sent = syncs_sent
        self.answering = answering
        self.timeouts = 0
        self.stalls = 0  # polls that came back more than STALL_S late
        self._event = threading.Event()

    def sleep_until(self, deadline_s: float) -> None:
        limit = FIRST_ANSWER_TIMEOUT_S if self.sleeps < 2 else LOCKSTEP_TIMEOUT_S
        start = last = time.monotonic()
        idle = 0.0
        while self.answered() < self.syncs_sent() or self.received() < self.rig_bus.sent:
            self._event.wait(0.0002)
            now = time.monotonic()
            step, last = now - last, now
            if step > STALL_S:
                self.stalls += 1
            elif not self.answering():
                idle += step
            if idle > limit or now - start > HUNG_S:
                self.timeouts += 1
                break
        super().sleep_until(deadline_s)


def virtual_pair(channel: str | None = None) -> tuple[can.BusABC, can.BusABC, str]:
    """Two python-can ``virtual`` buses on one (fresh) channel: (rig side, controller side)."""
    name = channel or f"ppcdm-hil-{uuid.uuid4().hex[:8]}"
    rig_bus = can.Bus(interface="virtual", channel=name)
    ctl_bus = can.Bus(interface="virtual", channel=name, receive_own_messages=True)
    return rig_bus, ctl_bus, name


def run_hil(
    rig: Rig,
    scenario,
    law: str,
    clocking: Clocking = "sync",
    progress: ProgressHook | None = None,
    on_tick: Callable[[int, float], None] | None = None,
    keep: dict | None = None,
    channel: str | None = None,
) -> ClosedLoopRun:
    """The closed loop through the CAN backend and the emulated rig on a virtual bus.

    *keep*, when given, receives the backend and the emulated rig (for fault injection and
    inspection in tests), and with ``sync`` clocking the loop's :class:`LockstepClock`;
    everything is closed before returning.
    """
    from hal.canopen.backend import CanBackend
    from hal.canopen.heartbeat_clock import WALL_CLOCK, HeartbeatClock, SteppedClock
    from sim_plant.devices.emulated_rig import EmulatedRig

    period = 1.0 / rig.controller.rate_hz
    rig_bus, ctl_bus, _ = virtual_pair(channel)
    counting = CountingBus(rig_bus)
    # lockstep: one simulated heartbeat clock for both ends; otherwise the wall clock, as on the rig
    beat: HeartbeatClock = SteppedClock() if clocking == "sync" else WALL_CLOCK
    emu = EmulatedRig(rig_bus, rig, scenario, period, clocking=clocking, heartbeat_clock=beat)
    # the registry's "can" backend
    backend = CanBackend.from_rig(rig, bus=ctl_bus, heartbeat_clock=beat)
    if keep is not None:
        keep.update(backend=backend, emulated=emu)
    try:
        backend.configure()
        backend.activate()
        clock: Clock
        if clocking == "sync":
            clock = LockstepClock(
                counting,
                lambda: backend.cache.frames_received,
                lambda: emu.answered,
                lambda: backend.cache.sync_index + 1,
                lambda: emu.answering,
            )
            if keep is not None:
                keep["clock"] = clock
        else:
            clock = MonotonicClock()
            emu.start()

        def finish() -> np.ndarray:
            if clocking == "sync":
                emu.advance(max(0.0, scenario.duration_s - emu.plant.t))
            else:  # the physics thread may be a step or two behind the loop's last tick
                emu.finished.wait(2.0)
            return emu.record()

        return run_loop(rig, scenario, law, backend, clock, finish, progress, on_tick=on_tick)
    finally:
        backend.close()
        emu.close()
        rig_bus.shutdown()
        ctl_bus.shutdown()
