"""The clock CANopen heartbeats run on: when they are produced and how old they are judged.

Both ends of a heartbeat take it from one :class:`HeartbeatClock`: the producer (the master's
heartbeat in :class:`~hal.canopen.backend.CanBackend`, every emulated node's in
:mod:`sim_plant.devices.node`) asks it for a periodic frame, the consumer (the master's
"heartbeat lost" check, the drives' 0x1016 consumer) stamps each heartbeat with ``now()`` and
judges ``now() - stamp``.

* :data:`WALL_CLOCK` (the default everywhere): python-can's thread-based cyclic task and
  ``time.monotonic()``. The rig, the vcan tier, ``ppcdm run`` and the ``realtime`` HIL runs use
  it: a killed controller stops beating in real time and the drives stop in real time.
* :class:`SteppedClock`: simulated time for lockstep runs (``ppcdm_ctrl/tools/hil.py``,
  ``clocking="sync"``), set by whoever steps the simulation (:meth:`SteppedClock.advance_to`,
  the emulated rig's physics at each SYNC). A periodic frame goes out when the simulated time
  passes its due time, from the thread that advances it. A lockstep run then judges
  heartbeats on the time it simulates, so a wall-clock stall of the process (a loaded machine)
  is not a lost heartbeat, and a run faster than real time does not stretch the periods.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol

import can
from can.broadcastmanager import ThreadBasedCyclicSendTask

OnError = Callable[[Exception], bool]  # python-can's: True keeps the task sending


class PeriodicFrame(Protocol):
    """A frame sent every period until stopped (what canopen's ``send_periodic`` returns)."""

    def update(self, data: bytes | Sequence[int]) -> None:
        """Send *data* from the next frame on."""

    def stop(self) -> None:
        """Send no more frames."""

    @property
    def alive(self) -> bool:
        """The task still sends (not stopped, its thread, if any, running)."""


class HeartbeatClock(Protocol):
    """Where heartbeat times come from (see the module docstring)."""

    def now(self) -> float:
        """The time, in seconds, heartbeats are stamped and judged with."""

    def start_periodic(
        self,
        bus: can.BusABC,
        can_id: int,
        data: bytes | Sequence[int],
        period_s: float,
        on_error: OnError | None = None,
    ) -> PeriodicFrame:
        """Send the frame now and then every *period_s* on *bus*; *on_error* as python-can's
        (absent: the task stops on a send error)."""


def _message(can_id: int, data: bytes | Sequence[int]) -> can.Message:
    return can.Message(arbitration_id=can_id, data=bytes(data), is_extended_id=False)


class _ThreadPeriodic:
    """A periodic frame sent by python-can's thread-based task, not the kernel's CAN_BCM.

    python-can's SocketCAN ``send_periodic`` needs the can-bcm module, which some kernels (the
    user-mode-linux guest of the vcan tier among them) lack. The thread is a daemon: it dies
    with the process, as the consumers must notice.
    """

    def __init__(
        self,
        bus: can.BusABC,
        can_id: int,
        data: bytes | Sequence[int],
        period_s: float,
        on_error: OnError | None,
    ) -> None:
        self.msg = _message(can_id, data)
        self.task = ThreadBasedCyclicSendTask(
            bus, threading.Lock(), self.msg, period_s, on_error=on_error
        )

    def update(self, data: bytes | Sequence[int]) -> None:
        if bytes(data) != bytes(self.msg.data):
            self.msg = _message(self.msg.arbitration_id, data)
            self.task.modify_data(self.msg)

    def stop(self) -> None:
        self.task.stop()

    @property
    def alive(self) -> bool:
        thread = self.task.thread
        return not self.task.stopped and thread is not None and thread.is_alive()


class WallClock:
    """Heartbeats on the wall clock: ``time.monotonic()`` and a sending thread."""

    now = staticmethod(time.monotonic)

    def start_periodic(
        self,
        bus: can.BusABC,
        can_id: int,
        data: bytes | Sequence[int],
        period_s: float,
        on_error: OnError | None = None,
    ) -> PeriodicFrame:
        return _ThreadPeriodic(bus, can_id, data, period_s, on_error)


WALL_CLOCK = WallClock()


class _SteppedPeriodic:
    """A periodic frame on a :class:`SteppedClock`: the first now, then one whenever the
    clock has passed the next multiple of the period since the start (several periods passed
    in one advance send one frame: the latest state, as a late producer would)."""

    def __init__(
        self,
        clock: SteppedClock,
        bus: can.BusABC,
        can_id: int,
        data: bytes | Sequence[int],
        period_s: float,
        on_error: OnError | None,
    ) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, not {period_s!r}")
        self._clock = clock
        self._bus = bus
        self.msg = _message(can_id, data)
        self.period_s = period_s
        self._on_error = on_error
        self._start_s = clock.now()
        self._beats = 0  # periods since the start that were sent for
        self.stopped = False
        self.sent = 0
        self.errors = 0

    def due(self, t_s: float) -> None:
        """The clock reached *t_s*: send if a period has passed since the last frame."""
        if self.stopped:
            return
        beats = math.floor((t_s - self._start_s) / self.period_s + 1e-9)
        if beats > self._beats:
            self._beats = beats
            self.send()

    def send(self) -> None:
        try:
            self._bus.send(self.msg)
        except can.CanError as exc:
            self.errors += 1
            if self._on_error is None or not self._on_error(exc):
                self.stop()
            return
        self.sent += 1

    def update(self, data: bytes | Sequence[int]) -> None:
        if bytes(data) != bytes(self.msg.data):
            self.msg = _message(self.msg.arbitration_id, data)

    def stop(self) -> None:
        self.stopped = True
        self._clock._remove(self)

    @property
    def alive(self) -> bool:
        return not self.stopped


class SteppedClock:
    """Simulated time for lockstep runs: :meth:`advance_to` sets it and sends the periodic
    frames that became due (see the module docstring).

    ``now()`` is one attribute read (the master's tick calls it); the task list is replaced,
    never changed in place, so :meth:`advance_to` iterates it without a lock or a copy.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)
        self._tasks: tuple[_SteppedPeriodic, ...] = ()
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._t

    def advance_to(self, t_s: float) -> None:
        """Simulated time is *t_s* now (never earlier than before); send what became due."""
        if t_s < self._t:
            raise ValueError(f"the stepped clock runs forward: {t_s!r} s < now {self._t!r} s")
        self._t = t_s
        for task in self._tasks:
            task.due(t_s)

    def start_periodic(
        self,
        bus: can.BusABC,
        can_id: int,
        data: bytes | Sequence[int],
        period_s: float,
        on_error: OnError | None = None,
    ) -> PeriodicFrame:
        task = _SteppedPeriodic(self, bus, can_id, data, period_s, on_error)
        with self._lock:
            self._tasks = (*self._tasks, task)
        task.send()
        return task

    def _remove(self, task: _SteppedPeriodic) -> None:
        with self._lock:
            self._tasks = tuple(t for t in self._tasks if t is not task)

    @property
    def tasks(self) -> int:
        """How many periodic frames are running."""
        return len(self._tasks)
