"""Hardware in the loop: the controller's real CAN backend against the emulated rig on a bus.

Composition root of the HIL runs (tests, benchmarks, the demo daemon): it imports the simulator
lazily. Two clockings:

* ``sync`` (lockstep, deterministic, faster than real time): each SYNC advances the physics by
  one control period; the loop's clock waits until every frame the rig sent in answer has been
  decoded by the controller's receive thread before the next tick. One process, python-can's
  ``virtual`` bus.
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

LOCKSTEP_TIMEOUT_S = 0.5
FIRST_ANSWER_TIMEOUT_S = 60.0  # the first SYNC may wait for numba to load the physics kernels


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
    """A simulated clock that, before each wake-up, waits for the rig's answers to arrive."""

    def __init__(
        self,
        rig_bus: CountingBus,
        received: Callable[[], int],
        answered: Callable[[], int],
        syncs_sent: Callable[[], int],
    ) -> None:
        super().__init__()
        self.rig_bus = rig_bus
        self.received = received
        self.answered = answered
        self.syncs_sent = syncs_sent
        self.timeouts = 0

    def sleep_until(self, deadline_s: float) -> None:
        cond = threading.Event()
        limit = FIRST_ANSWER_TIMEOUT_S if self.sleeps < 2 else LOCKSTEP_TIMEOUT_S
        start = time.monotonic()
        while self.answered() < self.syncs_sent() or self.received() < self.rig_bus.sent:
            cond.wait(0.0002)
            if time.monotonic() - start > limit:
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
    inspection in tests); everything is closed before returning.
    """
    from hal.canopen.backend import CanBackend
    from sim_plant.devices.emulated_rig import EmulatedRig

    period = 1.0 / rig.controller.rate_hz
    rig_bus, ctl_bus, _ = virtual_pair(channel)
    counting = CountingBus(rig_bus)
    emu = EmulatedRig(rig_bus, rig, scenario, period, clocking=clocking)
    backend = CanBackend.from_rig(rig, bus=ctl_bus)  # the registry's "can" backend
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
            )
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
