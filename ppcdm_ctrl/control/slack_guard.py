"""Slack guard: the allocation's limits tightened by what the load cells show the cables carry.

The allocation bounds the *targets*: every cable within [t_min, t_max], the three cables'
vertical pull ez·T within lift_max. The tension loop follows the targets with an error (a tick
of latency on every target step, the drums' inertia and friction: 4-6 N RMS, peaks of 20-27 N
measured with ACAT), and the lifting cable's own dynamics (the payload's vertical acceleration)
come on top; so true tensions broke the bounds the targets kept (docs/control.md, "Slack
margins"). Two margins close that gap, both from the load cells, both peak-held and decaying
over ``guard_hold_s`` so a margin once needed stays for a swing period:

* the **vertical-pull excess** ez·(T_measured − T_target of the last tick), when positive:
  lift_max is lowered by it, so the limit holds for the true pull, not only for the targets;
* the **lifting-cable shortfall** (lift_floor_fraction + lift_margin_fraction)·m g minus the
  measured lifting-cable tension, when positive: lift_max is lowered by it too, so the
  cables give back vertical pull before the lifting cable nears slack (DNV-RP-H103's sling
  criterion: >= 10 % of the static weight).

The anti-swing floor is a fixed margin, ``floor_headroom_n`` above t_min (like ``headroom_n``
below t_max): the targets never go below t_min + floor_headroom_n, so the tracking undershoot
leaves the true tensions above t_min. Pure arithmetic on values in memory; one small limits
object per tick (as the tension assist makes).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ppcdm_ctrl.control.allocation import AllocationLimits
from ppcdm_ctrl.model.params import Controller

Vec3 = tuple[float, float, float]
# lift_max is never cut below this share of the weight (the pretension's own vertical pull must
# stay possible; the allocator then gives up the demand, not the pretension)
MIN_LIFT_FRACTION = 0.15
# the floor (and the pretension with it) is raised by at most this much (N)
MAX_RAISE_N = 10.0


class SlackGuard:
    """The peak-held margins (:attr:`excess_n`, :attr:`shortfall_n`) and the limits they give."""

    def __init__(self, cfg: Controller, weight_n: float) -> None:
        self.cfg = cfg
        self.weight_n = weight_n
        self.excess_n = 0.0
        self.shortfall_n = 0.0
        self.undershoot_n = 0.0

    def reset(self) -> None:
        self.excess_n = self.shortfall_n = self.undershoot_n = 0.0

    @property
    def cut_n(self) -> float:
        """How far lift_max is lowered now (N)."""
        return self.excess_n + self.shortfall_n

    def limits(
        self,
        base: AllocationLimits,
        ez: Vec3,
        measured: Sequence[float],
        last_target: Vec3,
        lift_tension_n: float,
        dt: float,
        lost: int = -1,
    ) -> AllocationLimits:
        """Update the margins from this tick's load cells; *base* tightened by them. The cable
        *lost* (DEGRADED: braked, not tension-controlled) is left out of the floor's raise."""
        lim = self.cfg.limits
        decay = math.exp(-dt / lim.guard_hold_s)
        pull = ez[0] * measured[0] + ez[1] * measured[1] + ez[2] * measured[2]
        wanted = ez[0] * last_target[0] + ez[1] * last_target[1] + ez[2] * last_target[2]
        excess = pull - wanted
        if not math.isfinite(excess):
            excess = 0.0
        self.excess_n = max(excess, decay * self.excess_n, 0.0)
        goal = (lim.lift_floor_fraction + lim.lift_margin_fraction) * self.weight_n
        short = goal - lift_tension_n if math.isfinite(lift_tension_n) else 0.0
        self.shortfall_n = max(short, decay * self.shortfall_n, 0.0)
        floor = lim.t_min_n + lim.floor_headroom_n
        low = min(t for i, t in enumerate(measured) if i != lost)
        under = floor - low if math.isfinite(low) else 0.0
        self.undershoot_n = min(max(under, decay * self.undershoot_n, 0.0), MAX_RAISE_N)
        floor += self.undershoot_n
        lift_max = max(base.lift_max_n - self.cut_n, MIN_LIFT_FRACTION * self.weight_n)
        if lift_max >= base.lift_max_n and floor <= base.t_min_n:
            return base
        return AllocationLimits(
            t_min_n=max(base.t_min_n, floor),
            t_max_n=base.t_max_n,
            lift_max_n=min(lift_max, base.lift_max_n),
            t_pre_n=max(base.t_pre_n, floor),
            pretension=base.pretension,
        )
