"""ACAT, the paper's law (eqs. 42-43, 52): F = -m g [k_x theta_x', k_y theta_y'].

Magnitude k m g |theta'| on each axis, always opposing the swing rate. It is a damper on the
swing rate relative to the deck, so it leaves a residual swing of the order of the deck tilt.
The demand goes to the (at most two) cables that bracket it.
"""

from __future__ import annotations

from ppcdm_ctrl.control.allocation import allocate_bracketing
from ppcdm_ctrl.control.laws.base import Law, LawInputs, Vec2


def acat_force(
    mass_kg: float, g_m_s2: float, k_x_s: float, k_y_s: float, rate_x: float, rate_y: float
) -> Vec2:
    """ACAT demand (N): -k m g theta' per axis."""
    w = mass_kg * g_m_s2
    return (-k_x_s * w * rate_x, -k_y_s * w * rate_y)


def force(x: LawInputs) -> Vec2:
    """The ACAT demand from the swing-rate estimate and the tuning in force."""
    a, est = x.cfg.acat, x.estimate
    assert est is not None  # the controller fills it before any law runs
    return acat_force(x.mass_kg, x.g_m_s2, a.k_x_s, a.k_y_s, est.rate_x_rad_s, est.rate_y_rad_s)


LAW = Law(force=force, allocate=allocate_bracketing)
