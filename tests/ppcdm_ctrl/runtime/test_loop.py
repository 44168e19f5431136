"""Fixed-rate loop on a simulated clock: deadlines, overrun skipping, stopping, statistics.
The MonotonicClock test is a smoke test only: no timing assertions on shared machines."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from ppcdm_ctrl.runtime.clock import Clock, MonotonicClock, SimulatedClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop

PERIOD_S = 0.005
T0_S = 100.0


class Recorder:
    """Tick that records (t_now, dt) and stops after `stop_after` calls if given."""

    def __init__(self, stop_after: int | None = None) -> None:
        self.calls: list[tuple[float, float]] = []
        self.stop_after = stop_after

    def __call__(self, t_now: float, dt: float) -> bool:
        self.calls.append((t_now, dt))
        return self.stop_after is None or len(self.calls) < self.stop_after


def test_ticks_at_exact_deadlines() -> None:
    clock = SimulatedClock(T0_S)
    rec = Recorder()
    loop = FixedRateLoop(PERIOD_S, clock, rec)
    assert loop.run(max_ticks=1000) == 1000
    times = np.array([t for t, _ in rec.calls])
    dts = np.array([dt for _, dt in rec.calls])
    np.testing.assert_allclose(times, T0_S + np.arange(1000) * PERIOD_S, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dts, PERIOD_S, rtol=0, atol=1e-12)  # first tick: nominal
    s = loop.stats()
    assert (s.ticks, s.overruns, s.skipped_cycles, s.window) == (1000, 0, 0, 1000)
    assert s.latency_max_s == 0.0 and s.compute_max_s == 0.0
    assert clock.sleeps == 1000


@pytest.mark.parametrize(
    ("compute_s", "skipped"),
    [(0.004, 0), (0.006, 1), (0.0099, 1), (0.0101, 2), (0.014, 2), (0.021, 4)],
)
def test_slow_tick_skips_and_counts_missed_cycles(compute_s: float, skipped: int) -> None:
    clock = SimulatedClock(T0_S)
    rec = Recorder()
    slow = 3
    tick = clock.simulate_compute(rec, lambda n: compute_s if n == slow else 0.0)
    loop = FixedRateLoop(PERIOD_S, clock, tick)
    loop.run(max_ticks=10)
    s = loop.stats()
    assert s.ticks == 10
    assert s.overruns == (1 if skipped else 0)
    assert s.skipped_cycles == skipped
    # the loop stays on its grid: the tick after the slow one runs at the next free deadline
    times = np.array([t for t, _ in rec.calls]) - T0_S
    expected_k = [k if k <= slow else k + skipped for k in range(10)]
    np.testing.assert_allclose(times, np.array(expected_k) * PERIOD_S, atol=1e-12)
    assert rec.calls[slow + 1][1] == pytest.approx((1 + skipped) * PERIOD_S, abs=1e-12)
    assert s.compute_max_s == pytest.approx(compute_s, abs=1e-12)
    assert s.latency_max_s == pytest.approx(0.0, abs=1e-12)


def test_late_wakeup_counts_as_overrun_and_latency() -> None:
    late = {2: 0.0072, 6: 0.001}
    clock = SimulatedClock(T0_S, wake_latency_s=lambda n: late.get(n, 0.0))
    loop = FixedRateLoop(PERIOD_S, clock, Recorder())
    loop.run(max_ticks=10)
    s = loop.stats()
    # 7.2 ms late at a 5 ms period: the next deadline has passed as well
    assert (s.overruns, s.skipped_cycles) == (1, 1)
    assert s.latency_max_s == pytest.approx(0.0072, abs=1e-12)
    lat = loop.latencies_s()
    assert np.count_nonzero(lat > 1e-9) == 2


def test_stop_on_false() -> None:
    clock = SimulatedClock(T0_S)
    rec = Recorder(stop_after=5)
    loop = FixedRateLoop(PERIOD_S, clock, rec)
    assert loop.run() == 5
    assert loop.ticks == 5
    assert clock.now() == pytest.approx(T0_S + 4 * PERIOD_S, abs=1e-12)
    # a second run continues the counters on a fresh grid
    rec.stop_after = 8
    assert loop.run() == 3
    assert loop.stats().ticks == 8


def test_request_stop_from_tick() -> None:
    clock = SimulatedClock()
    loop: FixedRateLoop

    def tick(t_now: float, dt: float) -> bool:
        if loop.ticks >= 6:
            loop.request_stop()
        return True

    loop = FixedRateLoop(PERIOD_S, clock, tick)
    assert loop.run(max_ticks=100) == 7


def test_exception_propagates_and_counters_stay_valid() -> None:
    clock = SimulatedClock()
    calls = 0

    def tick(t_now: float, dt: float) -> bool:
        nonlocal calls
        calls += 1
        if calls == 4:
            raise RuntimeError("boom")
        return True

    loop = FixedRateLoop(PERIOD_S, clock, clock.simulate_compute(tick, lambda n: 0.001))
    with pytest.raises(RuntimeError, match="boom"):
        loop.run()
    s = loop.stats()
    assert s.ticks == 3
    assert s.compute_max_s == pytest.approx(0.001)


def test_stats_consistent_and_ring_wraps() -> None:
    compute = [1e-4 * ((7 * n) % 23) for n in range(50)]  # < period, no overrun
    wake = [1e-5 * ((3 * n) % 11) for n in range(50)]
    clock = SimulatedClock(wake_latency_s=lambda n: wake[n])
    tick = clock.simulate_compute(Recorder(), lambda n: compute[n])
    loop = FixedRateLoop(PERIOD_S, clock, tick, history=16)
    loop.run(max_ticks=50)
    s = loop.stats()
    assert (s.ticks, s.window, s.overruns, s.skipped_cycles) == (50, 16, 0, 0)
    np.testing.assert_allclose(loop.compute_times_s(), compute[-16:], atol=1e-12)
    np.testing.assert_allclose(loop.latencies_s(), wake[-16:], atol=1e-12)
    assert s.compute_p50_s == pytest.approx(float(np.median(compute[-16:])), abs=1e-12)
    assert s.latency_p99_s == pytest.approx(float(np.percentile(wake[-16:], 99)), abs=1e-12)
    # maxima cover every tick, percentiles the window
    assert s.compute_max_s == pytest.approx(max(compute), abs=1e-12)
    assert s.latency_max_s == pytest.approx(max(wake), abs=1e-12)
    for p in ("latency", "compute"):
        vals = [getattr(s, f"{p}_{k}_s") for k in ("p50", "p99", "p999", "max")]
        assert vals == sorted(vals)


@pytest.mark.parametrize("ticks", [5, 16, 20, 50])
def test_stats_over_the_newest_ticks_only(ticks: int) -> None:
    wake = [1e-5 * ((5 * n) % 13) for n in range(ticks)]
    clock = SimulatedClock(wake_latency_s=lambda n: wake[n])
    loop = FixedRateLoop(PERIOD_S, clock, Recorder(), history=16)
    loop.run(max_ticks=ticks)
    for last in (1, 7, 16, 100):
        s = loop.stats(last=last)
        newest = wake[-min(last, 16, ticks) :]
        assert s.window == len(newest)
        assert s.latency_p50_s == pytest.approx(float(np.median(newest)), abs=1e-12)
        assert s.latency_max_s == pytest.approx(max(wake), abs=1e-12)  # maxima: every tick


def test_tick_path_does_not_grow_memory() -> None:
    """Buffers are preallocated: running 20x more ticks keeps the same footprint."""
    clock = SimulatedClock()
    loop = FixedRateLoop(PERIOD_S, clock, lambda t, dt: True, history=64)
    loop.run(max_ticks=100)  # warm up
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        loop.run(max_ticks=2000)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert grown < 4096
    assert loop.ticks == 2100


def test_stats_before_first_tick() -> None:
    s = FixedRateLoop(PERIOD_S, SimulatedClock(), Recorder()).stats()
    assert s.ticks == 0 and s.window == 0
    assert math.isnan(s.latency_p50_s) and math.isnan(s.compute_max_s)


@pytest.mark.parametrize("period", [0.0, -1.0, math.nan, math.inf])
def test_bad_period(period: float) -> None:
    with pytest.raises(ValueError, match="period_s"):
        FixedRateLoop(period, SimulatedClock(), Recorder())


def test_simulated_clock_only_moves_forward() -> None:
    clock = SimulatedClock(5.0)
    clock.sleep_until(4.0)
    assert clock.now() == 5.0
    clock.advance(0.5)
    assert clock.now() == 5.5
    with pytest.raises(ValueError):
        clock.advance(-0.1)


@pytest.mark.parametrize("spin_s", [200e-6, 0.0])
def test_monotonic_clock_smoke(spin_s: float) -> None:
    """Runs for real; asserts only what holds whatever the machine's timing."""
    clock = MonotonicClock(spin_s=spin_s)
    assert isinstance(clock, Clock)
    rec = Recorder()
    loop = FixedRateLoop(0.001, clock, rec)
    assert loop.run(max_ticks=20) == 20
    s = loop.stats()
    assert s.ticks == 20
    assert np.all(loop.latencies_s() >= 0.0)  # sleep_until never returns early
    assert all(dt > 0.0 for _, dt in rec.calls)
    t = clock.now()
    clock.sleep_until(t - 1.0)  # a past deadline returns at once
    assert clock.now() >= t
