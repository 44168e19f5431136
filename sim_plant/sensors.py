"""Sensors as the rig has them: sample rate, white noise, quantisation, transport delay, faults.

A :class:`SampledSensor` is offered the true values at every physics step; when its next sample
is due it takes one (noise from a pre-drawn block of a seeded generator, then quantisation, then
any active fault), and the sample becomes readable ``delay_s`` later. Systematic errors
(``scenario.sensor_errors``: scale, bias, drift) act on the truth before the noise. Faults:
``dropout`` (no new
samples), ``freeze`` (the last good value repeats, with fresh timestamps, as a stuck sensor
does), ``spike`` (one sample offset by ``magnitude``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ppcdm_ctrl.model.params import SensorSpec
from sim_plant.scenario import Fault, SensorError

NOISE_BLOCK = 4096
TIME_EPS_S = 1e-9  # times closer than this are the same instant (physics steps are >= 10 us)


class Reading(NamedTuple):
    """One sample of a sensor: when it was taken (plant time, s) and its values."""

    t_sample_s: float
    values: tuple[float, ...]


class SampledSensor:
    """A multi-channel sensor sampled at a fixed rate."""

    def __init__(
        self,
        name: str,
        n_channels: int,
        spec: SensorSpec,
        rng: np.random.Generator,
        faults: Sequence[Fault] = (),
        clock: Callable[[], float] | None = None,
        errors: Sequence[SensorError] = (),
    ) -> None:
        self.name = name
        self._scale = [1.0] * n_channels
        self._bias = [0.0] * n_channels
        self._drift = [0.0] * n_channels
        self.has_errors = False
        for e in errors:
            if e.sensor != name:
                continue
            mask = e.channel_mask()
            if len(mask) != n_channels:
                raise ValueError(f"sensor {name!r} has {n_channels} channels, not {len(mask)}")
            for i, on in enumerate(mask):
                if on:  # several errors on one channel compose: scale multiplies, offsets add
                    self._scale[i] *= e.scale
                    self._bias[i] = self._bias[i] * e.scale + e.bias
                    self._drift[i] = self._drift[i] * e.scale + e.drift_per_s
                    self.has_errors = True
        # with a clock, deliveries happen when someone reads (latest()), not on every offer:
        # the plant then only calls the sensor at its sample times
        self._clock = clock
        self.n = n_channels
        self.noise = spec.noise_std
        self.resolution = spec.resolution
        self.period_s = 1.0 / spec.rate_hz
        self.delay_s = spec.delay_s
        self.rng = rng
        self.faults = [f for f in faults if f.sensor == name]
        self._spikes_done: set[int] = set()
        self._k_next = 0  # index of the next sample on the grid k * period (no drift)
        self._pending: deque[tuple[float, Reading]] = deque()
        self._latest: Reading | None = None
        self._last_good: tuple[float, ...] | None = None
        self._block = np.empty((0, n_channels))
        self._k = 0
        self.samples_taken = 0

    def _noise_row(self) -> list[float]:
        if self._k >= len(self._block):
            self._block = self.rng.standard_normal((NOISE_BLOCK, self.n)) * self.noise
            self._k = 0
        row = self._block[self._k]
        self._k += 1
        return row.tolist()

    def _active(self, t: float, kind: str) -> Fault | None:
        for i, f in enumerate(self.faults):
            if f.kind != kind:
                continue
            if kind == "spike":
                if t >= f.start_s and i not in self._spikes_done:
                    self._spikes_done.add(i)
                    return f
            elif f.start_s <= t < f.start_s + f.duration_s:
                return f
        return None

    @property
    def next_event_s(self) -> float:
        """Plant time of the next thing this sensor must be offered values for."""
        t = self._k_next * self.period_s
        if self._clock is None and self._pending and self._pending[0][0] < t:
            return self._pending[0][0]
        return t

    def due(self, t: float) -> bool:
        """Whether offering values at *t* would do anything (a sample due or one arriving)."""
        return t + TIME_EPS_S >= self.next_event_s

    def offer(self, t: float, truth: Sequence[float]) -> None:
        """Give the sensor the true values at plant time *t*; it samples when due."""
        if t + TIME_EPS_S >= self._k_next * self.period_s:
            self._k_next = math.floor((t + TIME_EPS_S) / self.period_s) + 1
            self._sample(t, truth)
        if self._clock is None:
            self._deliver(t)

    def _deliver(self, t: float) -> None:
        pending = self._pending
        while pending and pending[0][0] <= t + TIME_EPS_S:
            self._latest = pending.popleft()[1]

    def _sample(self, t: float, truth: Sequence[float]) -> None:
        if self.faults and self._active(t, "dropout") is not None:
            return
        if self.has_errors:
            truth = [
                k * v + b + d * t
                for v, k, b, d in zip(truth, self._scale, self._bias, self._drift, strict=True)
            ]
        if self.noise > 0.0:
            values = [v + e for v, e in zip(truth, self._noise_row(), strict=True)]
        else:
            values = list(truth)
        q = self.resolution
        if q > 0.0:
            values = [q * math.floor(v / q + 0.5) for v in values]
        if self.faults:
            if self._active(t, "freeze") is not None and self._last_good is not None:
                values = list(self._last_good)
            else:
                self._last_good = tuple(values)
            spike = self._active(t, "spike")
            if spike is not None:
                values = [v + spike.magnitude for v in values]
        self.samples_taken += 1
        self._pending.append((t + self.delay_s, Reading(t, tuple(values))))

    def latest(self) -> Reading | None:
        """The newest sample that has reached the controller, or None before the first."""
        if self._clock is not None:
            self._deliver(self._clock())
        return self._latest
