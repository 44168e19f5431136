"""Clocks for the fixed-rate loop: a real monotonic one and a simulated one for tests.

The loop only needs ``now()`` and ``sleep_until(deadline)`` on absolute monotonic seconds
(ros2_control's ``sleeping_policies``); injecting the clock lets tests step the loop without
sleeping.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "MonotonicClock", "SimulatedClock", "TickFn"]

TickFn = Callable[[float, float], bool]


@runtime_checkable
class Clock(Protocol):
    """Monotonic time source that can wait for an absolute deadline."""

    def now(self) -> float:
        """Monotonic time (s)."""
        ...

    def sleep_until(self, deadline_s: float) -> None:
        """Return at or after deadline_s (s, same time base as ``now()``)."""
        ...


class MonotonicClock:
    """``time.monotonic`` with a sleep that ends in a busy-wait for a punctual wake-up.

    Sleeps (``time.sleep`` on the remaining time, which Python 3.11 turns into an absolute
    ``clock_nanosleep``) until ``spin_s`` before the deadline, then spins on the clock. The
    kernel wakes a sleeping thread 50-180 µs late at the median on these VMs; the spin removes
    that at the price of up to ``spin_s`` of CPU per cycle (see docs/daemon.md).
    ``spin_s=0`` gives a plain sleeping clock.
    """

    def __init__(self, spin_s: float = 200e-6) -> None:
        if not (math.isfinite(spin_s) and spin_s >= 0.0):
            raise ValueError(f"spin_s must be finite and >= 0, got {spin_s!r}")
        self.spin_s = spin_s

    def now(self) -> float:
        """Monotonic time (s)."""
        return time.monotonic()

    def sleep_until(self, deadline_s: float) -> None:
        """Sleep until spin_s before deadline_s, then busy-wait until it."""
        mono = time.monotonic
        remaining = deadline_s - mono() - self.spin_s
        if remaining > 0.0:
            time.sleep(remaining)
        while mono() < deadline_s:
            pass


class SimulatedClock:
    """Clock whose time moves only through ``sleep_until()`` and ``advance()``.

    :param start_s: initial time (s).
    :param wake_latency_s: optional hook ``f(n) -> s`` giving the extra lateness of the n-th
        wake-up (n counts ``sleep_until`` calls from 0), to emulate a late scheduler.
    """

    def __init__(
        self, start_s: float = 0.0, wake_latency_s: Callable[[int], float] | None = None
    ) -> None:
        self._t = float(start_s)
        self._wake_latency_s = wake_latency_s
        self.sleeps = 0  # number of sleep_until calls

    def now(self) -> float:
        """Current simulated time (s)."""
        return self._t

    def sleep_until(self, deadline_s: float) -> None:
        """Jump to deadline_s (if in the future), plus the wake-latency hook's value."""
        n = self.sleeps
        self.sleeps = n + 1
        if deadline_s > self._t:
            self._t = deadline_s
        if self._wake_latency_s is not None:
            self._t += self._wake_latency_s(n)

    def advance(self, dt_s: float) -> None:
        """Move time forward by dt_s >= 0 (s)."""
        if not dt_s >= 0.0:
            raise ValueError(f"time only moves forward; dt_s={dt_s!r}")
        self._t += dt_s

    def simulate_compute(self, tick: TickFn, compute_s: Callable[[int], float]) -> TickFn:
        """Wrap a loop tick so that its n-th call (from 0) takes compute_s(n) seconds."""
        count = 0

        def timed_tick(t_now: float, dt: float) -> bool:
            nonlocal count
            keep_going = tick(t_now, dt)
            self.advance(compute_s(count))
            count += 1
            return keep_going

        return timed_tick
