"""Crane joint trajectories (hoist length H, slew alpha, luff beta) as the scenario prescribes.

Each move is cycloidal, q = q0 + delta (tau - sin(2 pi tau) / (2 pi)), tau = (t - t0) / d, so speed
and acceleration are zero at both ends and the payload sees no impulse. Moves of one joint may
follow each other; overlapping moves add.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_plant.scenario import JointMove

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class JointTrajectory:
    """One joint's position, speed and acceleration over time (units of ``initial``)."""

    initial: float
    moves: tuple[tuple[float, float, float], ...]  # (start_s, duration_s, delta)

    @classmethod
    def from_moves(cls, initial: float, moves: Sequence[JointMove], scale: float = 1.0):
        """Build from scenario moves; *scale* converts the file's unit (deg -> rad)."""
        return cls(initial, tuple((m.start_s, m.duration_s, m.delta * scale) for m in moves))

    @property
    def moving(self) -> bool:
        return bool(self.moves)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q_dot, q_ddot at times *t* (array)."""
        t = np.asarray(t, dtype=float)
        q = np.full_like(t, self.initial)
        qd = np.zeros_like(t)
        qdd = np.zeros_like(t)
        for t0, d, delta in self.moves:
            tau = np.clip((t - t0) / d, 0.0, 1.0)
            inside = (t > t0) & (t < t0 + d)
            q += delta * (tau - np.sin(TWO_PI * tau) / TWO_PI)
            qd += np.where(inside, delta * (1.0 - np.cos(TWO_PI * tau)) / d, 0.0)
            qdd += np.where(inside, delta * TWO_PI * np.sin(TWO_PI * tau) / d**2, 0.0)
        return q, qd, qdd

    def extremes(self) -> tuple[float, float]:
        """The smallest and largest value the joint reaches (cycloids are monotone per move)."""
        values = [self.initial]
        level = self.initial
        for _t0, _d, delta in sorted(self.moves):
            level += delta
            values.append(level)
        return min(values), max(values)
