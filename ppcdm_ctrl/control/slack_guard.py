"""Slack guard: the allocation's limits tightened by fixed and model-based margins.

The allocation bounds the *targets*: every cable within [t_min, t_max], the three cables'
vertical pull ez·T within lift_max. The tension loop follows the targets with an error (each
tick's target step reaches the cable through the drum's inertia and friction and the cable's
spring; the loop's predictor leads most of it, 1.2-2.5 N RMS are left), and the lifting cable
carries what gravity puts along it minus what the cables pull along it, which is not the
vertical pull once the payload swings; so true tensions broke the bounds the targets kept
(docs/control.md, "Slack margins"). Three margins close that gap. None of them reads a load
cell, so the direct backend and the bus (whose samples are quantised and one SYNC older) get
the same limits from the same estimate (the measured-feedback guard this replaces did not):

* the **pull margin** ``pull_margin_n``: the targets' vertical pull stays that far below
  lift_fraction·m g, so the true pull (targets plus the loop's tracking excess) stays within
  the allocation's vertical-pull limit;
* the **lifting-cable budget**: the cables' pull *along the lifting cable* must leave it
  (lift_floor_fraction + margin)·m g of the static weight gravity puts along it (m g cos of
  the swing angle from the inertial vertical), the margin ``lift_margin_small_fraction``
  below a swing of ``lift_margin_small_swing_deg``, else ``lift_margin_fraction``
  (:func:`lift_margin`). With the law's horizontal demand F (ship frame) known before the
  allocation, that is a bound on the vertical pull: ez·T <= (budget - max(0, h·F)) · q_zz /
  cos, h the along-cable share of a horizontal force (derived in :func:`rod_lift_limit`);
  max(0, ·) because the allocator realises gamma·F with gamma in [0, 1];
* the **floor headroom** ``floor_headroom_n``: the anti-swing targets never go below
  t_min + floor_headroom_n (as ``headroom_n`` keeps them below t_max), so the tracking
  undershoot leaves the true tensions above t_min.

Pure arithmetic on values in memory; one small limits object per tick (as the tension assist
makes).
"""

from __future__ import annotations

import math

from ppcdm_ctrl.control.allocation import AllocationLimits
from ppcdm_ctrl.model.params import Controller, Limits

Vec2 = tuple[float, float]
# lift_max is never cut below this share of the weight (the pretension's own vertical pull must
# stay possible; the allocator then gives up the demand, not the pretension)
MIN_LIFT_FRACTION = 0.15
# DEGRADED (one drum braked): the floor is raised by this much more. The braked cable cannot
# follow the payload, so the two healthy ones see its swing as a disturbance: with the floor
# headroom alone ACAT's table4-10deg run slackened cable 3 at 2.9 s after the loss (SAFE); the
# measured-feedback guard this replaces raised the floor by up to 10 N there
DEGRADED_RAISE_N = 10.0


def rod_lift_limit(
    budget_n: float,
    force_n: Vec2,
    theta_x: float,
    theta_y: float,
    roll: float,
    pitch: float,
) -> float:
    """The largest inertial vertical pull V = ez·T (N) that keeps the cables' pull along the
    lifting cable P <= *budget_n*, for the horizontal demand *force_n* (ship frame).

    u = (sin tx, cos tx sin ty, -cos tx cos ty) is the lifting cable's downward direction in
    the ship frame (the swing angles are relative to the deck), q2 the inertial vertical in the
    ship frame (row 2 of Q = R_y(pitch) R_x(roll)). The cables' net force f = (Fx, Fy, Fz)
    (ship frame) has V = q2·f and P = -u·f; eliminating Fz:
    P = h·(Fx, Fy) + V (-u_z / q2_z), h = (-u_x + u_z q2_x / q2_z, -u_y + u_z q2_y / q2_z).
    """
    sx, cx = math.sin(theta_x), math.cos(theta_x)
    sy, cy = math.sin(theta_y), math.cos(theta_y)
    ux, uy, uz = sx, cx * sy, -cx * cy
    sp, cp = math.sin(pitch), math.cos(pitch)
    sr, cr = math.sin(roll), math.cos(roll)
    qx, qy, qz = -sp, cp * sr, cp * cr
    hx = -ux + uz * qx / qz
    hy = -uy + uz * qy / qz
    side = hx * force_n[0] + hy * force_n[1]
    return (budget_n - (0.0 if side <= 0.0 else side)) * qz / -uz  # a NaN stays NaN


def down_share(theta_x: float, theta_y: float, roll: float, pitch: float) -> float:
    """cos of the lifting cable's angle from the inertial vertical: the share of m g along it."""
    sx, cx = math.sin(theta_x), math.cos(theta_x)
    sy, cy = math.sin(theta_y), math.cos(theta_y)
    sp, cp = math.sin(pitch), math.cos(pitch)
    sr, cr = math.sin(roll), math.cos(roll)
    return sp * sx - cp * sr * cx * sy + cp * cr * cx * cy


def lift_margin(lim: Limits, theta_x: float, theta_y: float) -> float:
    """The lifting-cable margin (x weight) at the swing estimate (rad): the small one while the
    swing's magnitude is below ``lift_margin_small_swing_deg``, else ``lift_margin_fraction``.

    Why two: the budget's model is static (the weight's share along the cable), and its error
    grows with the swing: ACAT on sea-state-3, swung to 14.8 deg, took its true vertical pull past
    the limit with 0.04, while hold and mpc (below 5 deg) kept >= 16 % of m g on the lifting
    cable and the pull within 99.1 % with 0.03 (docs/control.md). A NaN swing takes the large
    margin."""
    if math.hypot(theta_x, theta_y) < math.radians(lim.lift_margin_small_swing_deg):
        return lim.lift_margin_small_fraction
    return lim.lift_margin_fraction


class SlackGuard:
    """The guarded allocation limits; holds no state (every margin is fixed or from the model)."""

    def __init__(self, cfg: Controller, weight_n: float) -> None:
        self.cfg = cfg
        self.weight_n = weight_n
        self.cut_n = 0.0  # how far lift_max was lowered at the last call (telemetry, tests)

    def limits(
        self,
        base: AllocationLimits,
        force_n: Vec2,
        theta_x: float,
        theta_y: float,
        roll: float,
        pitch: float,
        degraded: bool = False,
        swing_trusted: bool = True,
    ) -> AllocationLimits:
        """*base* tightened by the pull margin, the lifting-cable budget and the floor headroom
        (when *degraded*: the floor plus :data:`DEGRADED_RAISE_N`), for the law's horizontal
        demand *force_n* and the swing estimate / deck tilt (rad). The small lifting-cable margin
        (:func:`lift_margin`) only when *swing_trusted* (ACTIVE) and not *degraded*: it is
        chosen on the swing estimate, and was measured only there."""
        lim = self.cfg.limits
        w = self.weight_n
        # the full margin in HOLD (the swing estimate is not trusted) and DEGRADED (a braked
        # cable: not the swing the small margin was measured on)
        small = swing_trusted and not degraded
        margin = lift_margin(lim, theta_x, theta_y) if small else lim.lift_margin_fraction
        keep = lim.lift_floor_fraction + margin
        budget = w * (down_share(theta_x, theta_y, roll, pitch) - keep)
        rod = rod_lift_limit(budget, force_n, theta_x, theta_y, roll, pitch)
        # a non-finite model (never reached: the controller refuses a non-finite demand
        # first) gives the smallest limit, not the largest (min() would drop a NaN)
        lift_max = min(base.lift_max_n - lim.pull_margin_n, rod) if math.isfinite(rod) else 0.0
        lift_max = min(max(lift_max, MIN_LIFT_FRACTION * w), base.lift_max_n)
        self.cut_n = base.lift_max_n - lift_max
        floor = lim.t_min_n + lim.floor_headroom_n + (DEGRADED_RAISE_N if degraded else 0.0)
        return AllocationLimits(
            t_min_n=max(base.t_min_n, floor),
            t_max_n=base.t_max_n,
            lift_max_n=lift_max,
            t_pre_n=max(base.t_pre_n, floor),
            pretension=base.pretension,
        )
