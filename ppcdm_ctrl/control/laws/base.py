"""What every anti-swing law is: a demand from the tick's inputs, and the allocator it wants.

A law is a :class:`Law`: ``force(inputs)`` gives the horizontal (deck-plane) force, in newtons
along x_S and y_S, that the cables should put on the payload; ``allocate`` turns it into cable
tensions. Laws are pure functions of :class:`LawInputs`, which the controller fills in place
every tick (no allocation on the hot path).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from ppcdm_ctrl.control.allocation import AllocationLimits, AllocationResult
from ppcdm_ctrl.control.cable_geometry import CableGeometry
from ppcdm_ctrl.control.estimator import EstimateView
from ppcdm_ctrl.model.params import Controller

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


@dataclass(slots=True)
class LawInputs:
    """Everything a law may use this tick (ship angles already made finite, rates may be NaN)."""

    mass_kg: float
    g_m_s2: float
    cfg: Controller  # the controller tuning in force (gains of every law)
    estimate: EstimateView | None = None
    geometry: CableGeometry | None = None
    roll_rad: float = 0.0
    roll_rate_rad_s: float = math.nan
    roll_acc_rad_s2: float = 0.0
    pitch_rad: float = 0.0
    pitch_rate_rad_s: float = math.nan
    pitch_acc_rad_s2: float = 0.0
    hoist_m: float = math.nan  # the hoist length measured this tick (NaN: not yet)
    state: Any = None  # the law's own state between ticks (``Law.new_state``), else None


class Law(NamedTuple):
    """One anti-swing law: its demand and the allocation that suits it.

    ``new_state`` (optional) builds the law's own state for one controller (e.g. a solver
    workspace kept for warm starts); the controller puts it in ``LawInputs.state``.
    ``floor_margin_n`` (optional) raises the allocation's t_min by the law's own margin.
    ``engage`` (optional) is called with the state on entering ACTIVE or DEGRADED (clear what
    an earlier engagement left); ``applied`` with the state, A and each tick's targets there
    (the tensions actually commanded, after the engage ramp, the allocation and the shaping).
    """

    force: Callable[[LawInputs], Vec2]
    allocate: Callable[[Any, Any, Vec2, AllocationLimits], AllocationResult]
    new_state: Callable[[LawInputs], Any] | None = None
    # the law's own margin above t_min for the allocation's targets (N, from the tuning), or
    # None: the predictive law keeps its targets where its plan keeps the tensions
    floor_margin_n: Callable[[Controller], float] | None = None
    engage: Callable[[Any], None] | None = None
    applied: Callable[[Any, Any, Any], None] | None = None


def finite2(v: Vec2) -> bool:
    """Both components finite (PX4_ISFINITE)."""
    return math.isfinite(v[0]) and math.isfinite(v[1])
