"""Fixed-rate loop on absolute deadlines, with overruns counted and skipped.

The skeleton of ros2_control's ``ros2_control_node``: deadline k is ``t0 + k·period`` on a
monotonic clock (``next += period``, computed from an integer k so that rounding does not
accumulate over hours); when a tick finishes after the next deadline, the cycles whose
deadlines have passed are skipped and counted rather than run late back to back, so the
loop stays on its grid. Per-tick compute time and wake-up latency (wake − deadline) go into
preallocated ring buffers; the tick path neither logs nor allocates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ppcdm_ctrl.runtime.clock import Clock, TickFn

__all__ = ["FixedRateLoop", "LoopStats"]


@dataclass(frozen=True)
class LoopStats:
    """Loop timing summary.

    Percentiles cover the last ``window`` ticks (the ring buffer); maxima and counts cover
    every tick since the loop was built. Times in seconds; nan before the first tick.
    """

    period_s: float
    ticks: int  # ticks run
    overruns: int  # ticks that finished after the next deadline
    skipped_cycles: int  # deadlines skipped because of those overruns
    window: int  # ticks in the percentile window
    latency_p50_s: float
    latency_p99_s: float
    latency_p999_s: float
    latency_max_s: float
    compute_p50_s: float
    compute_p99_s: float
    compute_p999_s: float
    compute_max_s: float


class FixedRateLoop:
    """Call ``tick(t_now, dt_since_last_tick)`` every ``period_s`` until it returns False.

    Any falsy return stops, so a tick that forgets to return runs once, not forever.

    ``t_now`` is the wake-up time read from the clock, ``dt`` the time since the previous
    tick's wake-up (the nominal period for the first tick): give the estimator this dt, not
    the nominal period. An exception from ``tick`` propagates; counters stay valid.

    :param period_s: loop period (s), > 0.
    :param clock: time source; ``SimulatedClock`` in tests, ``MonotonicClock`` on the rig.
    :param tick: the cycle's work; returns False to stop the loop.
    :param history: ring-buffer length for the percentiles (ticks).
    """

    def __init__(
        self, period_s: float, clock: Clock, tick: TickFn, *, history: int = 65_536
    ) -> None:
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period_s must be finite and > 0, got {period_s!r}")
        if history < 1:
            raise ValueError(f"history must be >= 1, got {history}")
        self.period_s = float(period_s)
        self._clock = clock
        self._tick = tick
        self._latency_s = np.zeros(history)
        self._compute_s = np.zeros(history)
        self.ticks = 0
        self.overruns = 0
        self.skipped_cycles = 0
        self._latency_max_s = -math.inf
        self._compute_max_s = -math.inf
        self._stop_requested = False

    def request_stop(self) -> None:
        """Ask the loop to return before its next tick (safe from another thread)."""
        self._stop_requested = True

    def run(self, max_ticks: int | None = None) -> int:
        """Run from now on a fresh deadline grid; return the number of ticks run.

        Returns when ``tick`` returns False, after ``max_ticks`` ticks, or after
        ``request_stop()``. The first tick is due immediately.
        """
        clock, tick, period = self._clock, self._tick, self.period_s
        lat_buf, comp_buf = self._latency_s, self._compute_s
        cap = lat_buf.shape[0]
        limit = math.inf if max_ticks is None else max_ticks
        self._stop_requested = False
        n_run = 0
        t0 = clock.now()
        k = 0  # index of the next deadline on the grid t0 + k * period
        t_prev = t0 - period
        while n_run < limit and not self._stop_requested:
            deadline = t0 + k * period
            clock.sleep_until(deadline)
            t_wake = clock.now()
            keep_going = tick(t_wake, t_wake - t_prev)
            t_done = clock.now()
            t_prev = t_wake
            latency = t_wake - deadline
            compute = t_done - t_wake
            i = self.ticks % cap
            lat_buf[i] = latency
            comp_buf[i] = compute
            if latency > self._latency_max_s:
                self._latency_max_s = latency
            if compute > self._compute_max_s:
                self._compute_max_s = compute
            self.ticks += 1
            n_run += 1
            k += 1
            behind = t_done - (t0 + k * period)
            if behind > 0.0:
                missed = math.ceil(behind / period)
                k += missed
                self.overruns += 1
                self.skipped_cycles += missed
            if not keep_going:
                break
        return n_run

    def _window(self, buf: np.ndarray) -> np.ndarray:
        cap = buf.shape[0]
        if self.ticks <= cap:
            return buf[: self.ticks].copy()
        i = self.ticks % cap
        return np.concatenate((buf[i:], buf[:i]))

    def latencies_s(self) -> np.ndarray:
        """Wake-up latencies (s) of the ticks in the window, oldest first (a copy)."""
        return self._window(self._latency_s)

    def compute_times_s(self) -> np.ndarray:
        """Compute times (s) of the ticks in the window, oldest first (a copy)."""
        return self._window(self._compute_s)

    def _recent(self, buf: np.ndarray, n: int) -> np.ndarray:
        """The newest *n* entries of *buf* (fewer before that many ticks), oldest first."""
        cap = buf.shape[0]
        count = min(self.ticks, cap, n)
        end = self.ticks % cap
        start = end - count
        if start >= 0:
            return buf[start:end].copy()
        return np.concatenate((buf[start:], buf[:end]))

    def stats(self, last: int | None = None) -> LoopStats:
        """Percentiles, maxima and counts; allocates, so call it outside the tick.

        *last*: the percentiles over the newest *last* ticks only (the live stream's once a
        second figures: a percentile of the whole window holds the GIL for milliseconds)."""
        if last is None:
            lat = self.latencies_s()
            comp = self.compute_times_s()
        else:
            lat = self._recent(self._latency_s, last)
            comp = self._recent(self._compute_s, last)
        if lat.size:
            lp = np.percentile(lat, (50.0, 99.0, 99.9))
            cp = np.percentile(comp, (50.0, 99.0, 99.9))
            lat_max, comp_max = self._latency_max_s, self._compute_max_s
        else:
            lp = cp = (math.nan,) * 3
            lat_max = comp_max = math.nan
        return LoopStats(
            period_s=self.period_s,
            ticks=self.ticks,
            overruns=self.overruns,
            skipped_cycles=self.skipped_cycles,
            window=int(lat.size),
            latency_p50_s=float(lp[0]),
            latency_p99_s=float(lp[1]),
            latency_p999_s=float(lp[2]),
            latency_max_s=float(lat_max),
            compute_p50_s=float(cp[0]),
            compute_p99_s=float(cp[1]),
            compute_p999_s=float(cp[2]),
            compute_max_s=float(comp_max),
        )
