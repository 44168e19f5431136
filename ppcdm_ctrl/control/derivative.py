"""Low-passed derivative of a sampled signal (hoist rate, roll and pitch acceleration, L'')."""

from __future__ import annotations

import math

DERIVATIVE_TIME_CONSTANT_S = 0.03  # low-pass of differentiated encoder / gyro signals


class Derivative:
    """First-order low-passed derivative; a non-finite sample is skipped (and restarts it)."""

    __slots__ = ("prev", "tau", "value")

    def __init__(self, tau_s: float = DERIVATIVE_TIME_CONSTANT_S) -> None:
        self.tau = tau_s
        self.prev = math.nan
        self.value = 0.0

    def update(self, x: float, dt: float) -> float:
        if math.isfinite(self.prev) and dt > 0.0 and math.isfinite(x):
            raw = (x - self.prev) / dt
            a = dt / (self.tau + dt)
            self.value += a * (raw - self.value)
        self.prev = x
        return self.value
