"""What the bound sees of a scenario: the rig's limits, the hold geometry and the deck's motion.

The bound asks what *any* controller could do within the rig's limits, so it works on the
physics, not on a law: the scenario's ship motion (known in full, as a ship-motion sensor and a
wave predictor would know it at best), the crane's fixed geometry and the limits the cables,
the winches and the lifting cable set. Ship frame S and units as in docs/model.md.

Perfect hold keeps the payload at the ship-fixed hold point s0 = E + H (0, 0, -1), straight
below the boom tip along the deck normal (the point position hold aims at). There the lifting
cable pulls along +z_S only, so the deck-plane force the three cables must give, and the
lifting-cable tension that is left, follow from Newton's law in the ship frame:

    sum_i T_i e_i = m (Q^T Q'' s0 + g Q^T e_z) - F_push - T_L e_z_S,

its x_S, y_S rows the demand ``force_n`` and its z_S row the lifting cable's share ``normal_n``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import cast

import numpy as np

from ppcdm_ctrl.control.slack_guard import lift_margin
from ppcdm_ctrl.model import rotation
from ppcdm_ctrl.model.geometry import ArmGeometry, crane_points
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.model.rotation import deck_rotation
from sim_plant.crane import JointTrajectory
from sim_plant.kinematics import Kinematics
from sim_plant.scenario import Scenario
from sim_plant.ship_factory import build_ship

# DNV-RP-H103's slack-sling criterion: the lifting cable keeps at least this share of the
# payload's static weight (issue 14, item 3).
SLACK_SLING_FRACTION = 0.10
# the margins the controller's targets keep, by name: ``headroom`` (limits.headroom_n below
# t_max), and the slack guard's ``floor`` (floor_headroom_n above t_min), ``pull``
# (pull_margin_n below the vertical-pull limit) and ``lift`` (the guard's lifting-cable margin,
# at zero swing lift_margin_small_fraction, on the lifting cable's floor)
MARGINS = ("headroom", "floor", "pull", "lift")


@dataclass(frozen=True)
class BoundLimits:
    """The limits any controller must keep (N, m/s, kg).

    ``t_max_n`` is the rig's own tension limit; a controller keeps its targets ``headroom_n``
    below it for tracking overshoot, and with the slack guard ``floor_headroom_n`` above
    t_min, ``pull_margin_n`` below the vertical-pull limit and a lifting cable of
    (lift_floor_fraction + the guard's margin at zero swing) m g. :meth:`from_rig` applies
    those margins only when asked, since an ideal tension actuator needs none: with them, the
    bound is the best a controller can do whose targets keep today's margins. ``lift_max_n`` is the
    allocation's limit on the cables' (inertial) vertical pull, ``lift_floor_n`` the lowest
    lifting-cable tension allowed.
    ``cable_speed_m_s`` and ``cable_force_n`` (the drive's torque limit at the drum radius) and
    ``winch_mass_kg`` (J / r^2) are what the winches allow; the bound checks its trajectory
    against them.
    """

    t_min_n: float
    t_max_n: float
    lift_max_n: float
    lift_floor_n: float
    t_pre_n: float
    cable_speed_m_s: float
    cable_force_n: float
    winch_mass_kg: float

    def __post_init__(self) -> None:
        if not 0.0 <= self.t_min_n < self.t_max_n:
            raise ValueError(
                f"bound limits: need 0 <= t_min_n < t_max_n, got t_min_n {self.t_min_n}, "
                f"t_max_n {self.t_max_n}"
            )
        if not self.lift_max_n > 0.0 or not self.lift_floor_n >= 0.0:
            raise ValueError(
                f"bound limits: need lift_max_n > 0 and lift_floor_n >= 0, got "
                f"{self.lift_max_n} and {self.lift_floor_n}"
            )

    @classmethod
    def from_rig(cls, rig: Rig, margins: bool | Iterable[str] = False) -> BoundLimits:
        """The limits of *rig*'s config (``controller.limits``, ``winch``); with *margins*, as
        the controller's targets keep them (its headroom, and the slack guard's margins when
        ``limits.slack_guard`` is on). *margins* True applies all of :data:`MARGINS`, a
        collection of their names only those (the others at the ideal limits), so each
        margin's cost can be measured alone.

        :raises ValueError: a name not in :data:`MARGINS`.
        """
        lim, w = rig.controller.limits, rig.winch
        on = margin_set(margins)
        guard = lim.slack_guard
        lift_floor = SLACK_SLING_FRACTION
        if guard and "lift" in on:
            # perfect hold does not swing: the guard's small-swing margin
            lift_floor = lim.lift_floor_fraction + lift_margin(lim, 0.0, 0.0)
        return cls(
            t_min_n=lim.t_min_n + (lim.floor_headroom_n if guard and "floor" in on else 0.0),
            t_max_n=lim.t_max_n - (lim.headroom_n if "headroom" in on else 0.0),
            lift_max_n=lim.lift_fraction * rig.weight_n
            - (lim.pull_margin_n if guard and "pull" in on else 0.0),
            lift_floor_n=lift_floor * rig.weight_n,
            t_pre_n=lim.t_pre_n,
            cable_speed_m_s=min(lim.max_cable_speed_m_s, w.speed_limit_rad_s * w.drum_radius_m),
            cable_force_n=w.torque_limit_n_m / w.drum_radius_m,
            winch_mass_kg=w.inertia_kg_m2 / w.drum_radius_m**2,
        )


def margin_set(margins: bool | Iterable[str]) -> frozenset[str]:
    """The margin names *margins* selects: all of :data:`MARGINS` for True, none for False.

    :raises ValueError: a name not in :data:`MARGINS` (a bare string is refused too: it would
        read as its letters).
    """
    if isinstance(margins, bool):
        return frozenset(MARGINS) if margins else frozenset()
    if isinstance(margins, str):
        raise ValueError(
            f"bound margins: give a collection of names, not the string {margins!r}; "
            f"allowed: {', '.join(MARGINS)}"
        )
    names = frozenset(margins)
    unknown = sorted(names - set(MARGINS))
    if unknown:
        raise ValueError(
            f"bound margins: unknown margin {unknown[0]!r}; allowed: {', '.join(MARGINS)}"
        )
    return names


@dataclass(frozen=True)
class HoldGeometry:
    """The crane's ship-frame points and the cables seen from the hold point (static crane)."""

    boom_tip_m: np.ndarray  # E, (3,)
    arm_tips_m: np.ndarray  # N1..N3, (3, 3), one row per cable
    hold_point_m: np.ndarray  # s0 = E + H (0, 0, -1)
    directions: np.ndarray  # e_i, (3, 3): unit vectors hold point -> arm tip, one row per cable
    lengths_m: np.ndarray  # |N_i - s0|
    hoist_m: float

    @property
    def a_matrix(self) -> np.ndarray:
        """A (2, 3): the deck-plane (x_S, y_S) parts of e_i, one column per cable."""
        return self.directions[:, :2].T

    @property
    def normal(self) -> np.ndarray:
        """The z_S parts of e_i (3,): the cables' pull along the deck normal per newton."""
        return self.directions[:, 2]


def hold_geometry(rig: Rig, base_z_m: float) -> HoldGeometry:
    """The hold point and cable directions of *rig* with its crane base *base_z_m* above R."""
    c = rig.crane
    e, n1, n2, n3 = crane_points(ArmGeometry.from_params(c), c.slew_rad, c.luff_rad, base_z_m)
    h = rig.payload.hoist_length_m
    s0 = np.asarray(e, dtype=float) + np.array([0.0, 0.0, -h])
    tips = np.array([n1, n2, n3], dtype=float)
    d = tips - s0
    lengths = np.linalg.norm(d, axis=1)
    return HoldGeometry(np.asarray(e, dtype=float), tips, s0, d / lengths[:, None], lengths, h)


@dataclass(frozen=True)
class DeckMotion:
    """The deck's rotation and the push at times ``t_s`` (n,): Q, Q', Q'' (n, 3, 3), push in ship
    axes (n, 3), N."""

    t_s: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    q_ddot: np.ndarray
    push_n: np.ndarray


@dataclass(frozen=True)
class HoldDemand:
    """What perfect hold asks at each time (n samples), ship frame.

    ``force_n`` (n, 2): the deck-plane force the cables must give; ``normal_n`` (n,): the
    deck-normal force the lifting cable and the cables share (T_L + e_z_S . T = normal_n);
    ``lift_rows`` (n, 3): the inertial vertical part of each e_i (the allocation's ez).
    """

    t_s: np.ndarray
    force_n: np.ndarray
    normal_n: np.ndarray
    lift_rows: np.ndarray


class World:
    """A scenario's world for the bound: ship motion, push, fixed crane, the rig's limits.

    :raises ValueError: the scenario moves the crane (hoist, slew or luff), which the bound
        does not model; the message names the scenario and the key.
    """

    def __init__(self, rig: Rig, scenario: Scenario, margins: bool | Iterable[str] = False) -> None:
        cm = scenario.crane_motion
        moving = [k for k in ("hoist", "slew", "luff") if getattr(cm, k)]
        if moving:
            raise ValueError(
                f"scenario {scenario.name!r}: crane_motion.{moving[0]} is not allowed here: the "
                f"bound models a fixed crane (use a scenario without crane_motion)"
            )
        self.rig = rig
        self.scenario = scenario
        self.mass_kg = rig.payload.mass_kg
        self.g_m_s2 = rig.gravity_m_s2
        self.limits = BoundLimits.from_rig(rig, margins)
        self.geometry = hold_geometry(rig, scenario.base_height_m)
        self.base_z_m = scenario.base_height_m
        self.ship = build_ship(scenario.ship, scenario.seed)
        c = rig.crane
        self._kinematics = Kinematics(
            self.ship,
            ArmGeometry.from_params(c),
            scenario.base_height_m,
            JointTrajectory(rig.payload.hoist_length_m, ()),
            JointTrajectory(c.slew_rad, ()),
            JointTrajectory(c.luff_rad, ()),
            scenario.push,
        )

    def deck(self, t_s: np.ndarray) -> DeckMotion:
        """The deck's rotation and the push at *t_s*."""
        t = np.asarray(t_s, dtype=float)
        # the ship's angles are a frozen dataclass; rotation's protocol declares plain attributes
        angles = cast(rotation.ShipAngles, self.ship.angles(t))
        q, qd, qdd = deck_rotation(angles)
        return DeckMotion(t, q, qd, qdd, self._kinematics.push_force(t))

    def hold_demand(self, t_s: np.ndarray, with_push: bool = True) -> HoldDemand:
        """What perfect hold asks at *t_s*; *with_push*: the push is known (else left out)."""
        d = self.deck(t_s)
        s0 = self.geometry.hold_point_m
        # per unit mass, ship axes: Q^T Q'' s0 + g Q^T e_z (Q^T e_z is row 2 of Q)
        acc = np.einsum("nji,nj->ni", d.q, np.einsum("nij,j->ni", d.q_ddot, s0))
        specific = acc + self.g_m_s2 * d.q[:, 2, :]
        need = self.mass_kg * specific
        if with_push:
            need = need - d.push_n
        lift_rows = np.einsum("nj,ij->ni", d.q[:, 2, :], self.geometry.directions)
        return HoldDemand(d.t_s, need[:, :2], need[:, 2], lift_rows)

    def time_grid(self, step_s: float) -> np.ndarray:
        """0, step, ... up to the scenario's duration (inclusive when it divides)."""
        n = math.floor(self.scenario.duration_s / step_s + 1e-9)
        return step_s * np.arange(n + 1)
