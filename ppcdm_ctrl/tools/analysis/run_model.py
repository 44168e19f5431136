"""What one run is, whatever its source: time, named series in SI units and radians, and what
is known about them (``run_data`` loads runs, ``run_metrics`` computes their figures)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEG = math.pi / 180.0
CABLES = (1, 2, 3)

# The canonical series every loader fills in as far as it can (SI units, radians).
SERIES = (
    "theta_x_rad theta_y_rad x_deck_m y_deck_m L1_m L2_m L3_m L1_rate_m_s L2_rate_m_s "
    "L3_rate_m_s T1_N T2_N T3_N T_lift_N roll_rad pitch_rad H_m slew_rad luff_rad state "
    "latency_s compute_s"
).split()


@dataclass(eq=False)  # runs are compared by identity (they hold arrays)
class RunData:
    """One run, whatever its source: time, series (SI, radians) and what is known about it."""

    label: str  # the legend's name for it
    path: Path  # the file or directory given
    kind: str  # "sim" or "recording"
    t_s: np.ndarray  # from the run's first sample
    series: dict[str, np.ndarray] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)  # series -> where it came from
    weight_n: float | None = None  # payload weight m g
    weight_source: str = ""
    controller: str | None = None  # law name, "none" = without PP-PCDM
    meta: dict = field(default_factory=dict)  # the sim sidecar, if any
    metrics: dict = field(default_factory=dict)
    metrics_source: str = ""
    notes: list[str] = field(default_factory=list)
    details: dict[str, str] = field(default_factory=dict)  # shown in the page's run list

    def has(self, *names: str) -> bool:
        """Whether every named series is there with at least one finite value."""
        for n in names:
            a = self.series.get(n)
            if a is None or not np.isfinite(a).any():
                return False
        return True

    def missing(self, *names: str) -> list[str]:
        return [n for n in names if not self.has(n)]
