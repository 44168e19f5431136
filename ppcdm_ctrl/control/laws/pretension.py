"""Pretension only: no anti-swing demand; the cables hold their pretension while ACTIVE.

The law for a rig's first powered run (commissioning): the drives, the tension loop, the load
cells and the supervision all run as in service, but the payload is left to swing as it would
without the anti-swing cables' damping. It is also the baseline a tuning run compares a law
against on the real rig, where ``ppcdm sim --controller none`` has no counterpart.
"""

from __future__ import annotations

from ppcdm_ctrl.control.allocation import allocate_min_norm
from ppcdm_ctrl.control.laws.base import Law, LawInputs, Vec2

ZERO: Vec2 = (0.0, 0.0)


def force(x: LawInputs) -> Vec2:
    """No deck-plane demand: the min-norm allocation then keeps every cable at its pretension."""
    return ZERO


LAW = Law(force=force, allocate=allocate_min_norm)
