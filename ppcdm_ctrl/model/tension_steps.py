"""How finely the tension predictor must step its drum-and-cable model: pure arithmetic on the
rig's cable and winch, shared by the schema (which refuses a rig the predictor cannot step) and
the predictor itself (:mod:`ppcdm_ctrl.control.tension_predictor`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ppcdm_ctrl.model.params import Cable, Controller, Winch

MAX_SUBSTEP_S = 0.001  # Euler steps of the prediction: at most this long (5 a tick at 200 Hz)
MAX_SUBSTEPS = 100  # enough for a 0.1 s tick (the controller clamps its dt to 0.05 s)
MIN_LENGTH_M = 0.05  # the stiffness uses at least this length (the stiffest the model gets)
COULOMB_WIDTH_RAD_S = 0.05  # tanh width of the drum's Coulomb friction (as the feed-forward's)
# the sub-step keeps 2 h (c + d) / m + h^2 k / m at most this (the step is stable below 4)
STABILITY_MARGIN = 2.0


def stable_substep_s(winch: Winch, cable: Cable, length_m: float) -> float:
    """The longest Euler sub-step (s, at most ``MAX_SUBSTEP_S``) that steps the model of a
    cable *length_m* long stably, with margin.

    The linearised step (m the drum's inertia at the cable, k = EA / L, c the cable's damping,
    d the drum's viscous friction plus the Coulomb tanh's steepest slope) has determinant
    1 - h (c + d) / m and trace 2 - h (c + d) / m - h^2 k / m: stable while
    2 h (c + d) / m + h^2 k / m < 4. The sub-step solves it equal to ``STABILITY_MARGIN``:
    the time scales sqrt(m / k) and m / (c + d) in one formula.
    """
    r = winch.drum_radius_m
    m = winch.inertia_kg_m2 / (r * r)
    d = winch.viscous_friction_n_m_s / (r * r) + (winch.coulomb_friction_n_m / r) / (
        r * COULOMB_WIDTH_RAD_S
    )
    s = (cable.damping_n_s_m + d) / m
    kk = cable.axial_stiffness_n / max(length_m, MIN_LENGTH_M) / m
    h = STABILITY_MARGIN / (s + math.sqrt(s * s + STABILITY_MARGIN * kk))
    return min(MAX_SUBSTEP_S, h)


def steppable_problem(winch: Winch, cable: Cable, rate_hz: float) -> str:
    """Why the tension predictor cannot step the stiffest cable of this rig stably over one
    control period within ``MAX_SUBSTEPS`` sub-steps ('' if it can), naming the keys."""
    h = stable_substep_s(winch, cable, MIN_LENGTH_M)
    period = 1.0 / rate_hz
    if math.ceil(period / h - 1e-9) <= MAX_SUBSTEPS:
        return ""
    return (
        f"controller.tension_loop.predictive: the tension model of cable.axial_stiffness_n "
        f"{cable.axial_stiffness_n:g}, cable.damping_n_s_m {cable.damping_n_s_m:g} and "
        f"winch.inertia_kg_m2 {winch.inertia_kg_m2:g} (with the drum's friction) needs "
        f"sub-steps of {h:.3g} s, more than {MAX_SUBSTEPS} a control period of "
        f"{period:g} s (controller.rate_hz {rate_hz:g}); use a softer or less damped cable "
        f"model, a larger inertia, a higher rate, or set predictive: false"
    )


def predictor_problem(cfg: Controller, winch: Winch, cable: Cable) -> str:
    """:func:`steppable_problem` where the predictor runs (torque mode, ``predictive`` on),
    else '': the one condition the schema and the tension loop both refuse on."""
    tl = cfg.tension_loop
    if tl.mode != "torque" or not tl.predictive:
        return ""
    narrowest = winch.drum_radius_m * COULOMB_WIDTH_RAD_S
    if not tl.friction_speed_width_m_s >= narrowest * (1.0 - 1e-9):
        # the sub-step is sized for the drum's own (steepest) friction slope, no steeper
        return (
            f"controller.tension_loop.friction_speed_width_m_s "
            f"{tl.friction_speed_width_m_s:g} is narrower than the drum's own Coulomb width "
            f"{narrowest:g} m/s (winch.drum_radius_m {winch.drum_radius_m:g} x "
            f"{COULOMB_WIDTH_RAD_S} rad/s), which the predictor's sub-step is sized for"
        )
    return steppable_problem(winch, cable, cfg.rate_hz)
