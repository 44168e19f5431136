"""What a run's own loop figures let a wall-clock test conclude.

Two jobs, shared by every test that runs the loop on a real clock:

* ``LoopFigures``: the fixed-rate loop's counts and worst times, from a ``FixedRateLoop``
  (in-process runs) or from the daemon's closing ``loop: ...`` log line (daemon processes).
  Timing bounds are built from them (the longest gap between two ticks the loop can have had),
  so a busy machine widens the bound by what the loop measured instead of failing the test.
* The starvation rule of the vcan tier (tests/hil/test_vcan.py, measured there): a run may be
  called starved (skipped, or run again) only when it failed on a timing cause *and* its loop
  skipped at least STARVED_SKIPPED_FRACTION of its cycles. One late cycle is not starvation.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import pytest

#: a failed run whose loop skipped this share of its cycles (skipped / (ticks + skipped)) had
#: a starved CPU: the vcan tier's passing runs skipped far less, its starved ones more
STARVED_SKIPPED_FRACTION = 0.05
#: first-fault causes a starved CPU produces: stale data, a lost heartbeat, or a cable the late
#: commands let go slack (as on a rig whose computer stalled)
TIMING_CAUSES = ("stale", "heartbeat lost", "slack")

_LOOP_LINE = re.compile(
    r"loop: (\d+) ticks, (\d+) overruns \((\d+) cycles skipped\), wake-up p50 (\d+) us, "
    r"p99 (\d+) us, max (\d+) us; tick p50 (\d+) us, max (\d+) us"
)


@dataclass(frozen=True)
class LoopFigures:
    """A loop's counts and worst wake-up latency / tick compute time (s)."""

    period_s: float
    ticks: int
    overruns: int
    skipped_cycles: int
    latency_max_s: float
    compute_max_s: float

    @classmethod
    def of_loop(cls, loop) -> LoopFigures:
        """From a ``FixedRateLoop`` after its run."""
        st = loop.stats()
        return cls(
            st.period_s, st.ticks, st.overruns, st.skipped_cycles, st.latency_max_s,
            st.compute_max_s,
        )  # fmt: skip

    @classmethod
    def from_log(cls, log: str, rate_hz: float) -> LoopFigures:
        """From the daemon's closing ``loop: ...`` line in *log* (its loop ran at *rate_hz*);
        AssertionError with the log's tail when the line is missing."""
        hit = _LOOP_LINE.search(log)
        assert hit, f"no closing 'loop: ...' line in the daemon's log:\n{log[-3000:]}"
        ticks, overruns, skipped, _, _, lat_max, _, comp_max = (int(g) for g in hit.groups())
        return cls(1.0 / rate_hz, ticks, overruns, skipped, lat_max * 1e-6, comp_max * 1e-6)

    @property
    def skipped_fraction(self) -> float:
        """Share of the control cycles the loop skipped."""
        return self.skipped_cycles / max(self.ticks + self.skipped_cycles, 1)

    def span_s(self) -> float:
        """The time from the loop's first deadline to its last: every cycle of its grid, run
        or skipped."""
        return max(self.ticks + self.skipped_cycles - 1, 0) * self.period_s

    def max_tick_gap_s(self) -> float:
        """An upper bound on the time between two consecutive ticks' wake-ups: one period, plus
        every skipped cycle (they may all have been one stall), plus the worst wake-up
        latency and one tick's compute time."""
        return (1 + self.skipped_cycles) * self.period_s + self.latency_max_s + self.compute_max_s

    def describe(self) -> str:
        return (
            f"{self.ticks} ticks at {1.0 / self.period_s:g} Hz, {self.overruns} overruns "
            f"({self.skipped_cycles} cycles skipped, {100 * self.skipped_fraction:.1f} %), "
            f"wake-up max {1e3 * self.latency_max_s:.1f} ms, tick max "
            f"{1e3 * self.compute_max_s:.1f} ms"
        )


def is_timing_cause(cause: str) -> bool:
    """Whether a fault's *cause* is one a starved CPU produces (TIMING_CAUSES)."""
    return any(word in cause for word in TIMING_CAUSES)


def starved(figures: LoopFigures, first_fault_cause: str) -> bool:
    """The vcan tier's rule: the run failed on a timing cause (*first_fault_cause*, '' when it
    did not fail) and its loop skipped >= STARVED_SKIPPED_FRACTION of its cycles."""
    return (
        is_timing_cause(first_fault_cause) and figures.skipped_fraction >= STARVED_SKIPPED_FRACTION
    )


def skip_if_starved(figures: LoopFigures, first_fault_cause: str, context: str = "") -> None:
    """``pytest.skip`` (loudly, with the figures) a wall-clock run that ``starved``; a failed
    run that was not starved goes on to fail its assertions."""
    if starved(figures, first_fault_cause):
        pytest.skip(
            f"CPU starved (>= {100 * STARVED_SKIPPED_FRACTION:g} % of cycles skipped, timing "
            f"fault {first_fault_cause!r}): {figures.describe()}; {context}"
        )
