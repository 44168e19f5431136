"""A model of each anti-swing cable's tension under a torque-controlled drum, for the tension loop.

Why: in torque mode the motor torque acts on the drum, not on the cable. The tension changes only
as the drum turns and stretches the cable (T = k q + c q', q the stretch, k = EA / L), so a step
of the commanded force reaches the cable through the drum's inertia and the cable's spring and
damper: on the rig a 12-19 Hz mode, some 20 ms to settle, while the targets step every tick.
That lag, and the drum's Coulomb friction, which flips with the drum's own speed (not with the
cable's length rate the feed-forward sees), made most of the loop's tracking error.

What: per cable an observer of the tension T and the stretch rate w = L' - l' (the drum's
inertia m = J / r^2 between the model force u and the cable, the drum's friction f(l') at its
speed l' = L' - w, as the plant's but with the Coulomb tanh as wide as the tension loop's
(:meth:`TensionPredictor.set_friction_width`; L' is the estimated length rate, too noisy for the
drum's own width near zero speed); the inertia feed-forward is assumed to cancel the payload's
L'' and the integral the steady biases):

    w' = (u - T + f(L' - w)) / m,        T' = k w + c w',

stepped over the time that really elapsed in semi-implicit Euler steps of at most
``MAX_SUBSTEP_S`` and short enough for the model's own time scales (sqrt(m / k), m / c:
:func:`stable_substep_s`; a rig that would need more than ``MAX_SUBSTEPS`` a control period is
refused by the schema: :func:`~ppcdm_ctrl.model.tension_steps.steppable_problem`), corrected at
each tick from the load cell with small gains (the sample is a millisecond or more old; the
robustness runs add 20 ms, and larger gains oscillate there). An estimate that leaves [-t_max, 2
t_max] is dropped and re-primed from the load cells. The loop asks
:meth:`TensionPredictor.correction` for the extra force (at most ``CORRECTION_LIMIT_N``) that
brings the predicted tension over the coming control period (the nominal one, 1 / rate_hz: the
drive holds the command that long, however short this tick was) closest to the target (least
squares over the sub-steps, with the linear step response): more force just after a target step,
less while the drum still moves toward it. The step response depends only on k, c, m and the
period, so it is recomputed only when the cable length or the period changes by more than
``RECOMPUTE_FRACTION``. Floats only, no allocation per tick."""

from __future__ import annotations

import math

from ppcdm_ctrl.model.params import Cable, Winch
from ppcdm_ctrl.model.tension_steps import (
    COULOMB_WIDTH_RAD_S,
    MAX_SUBSTEP_S,
    MAX_SUBSTEPS,
    MIN_LENGTH_M,
    stable_substep_s,
)

RECOMPUTE_FRACTION = 0.01  # the gains follow the stiffness and the tick past this change
CORRECTION_LIMIT_N = 50.0  # |correction()| at most this: a lead, never the whole command
PLAUSIBLE_LOW_FACTOR = -1.0  # an estimate outside [this, PLAUSIBLE_HIGH_FACTOR] x t_max ...
PLAUSIBLE_HIGH_FACTOR = 2.0  # ... is dropped and re-primed from the next load-cell sample


class TensionPredictor:
    """Observer + one-tick predictive correction of the three cables' tensions (torque mode)."""

    def __init__(self, winch: Winch, cable: Cable, friction_width_m_s: float | None = None) -> None:
        self._winch, self._cable = winch, cable
        r = winch.drum_radius_m
        self._m = winch.inertia_kg_m2 / (r * r)
        self._c = cable.damping_n_s_m
        # the stretch-rate correction is scaled by 1 / c; an undamped cable model gets none
        self._inv_c = 1.0 / self._c if self._c > 0.0 else 0.0
        self._ea = cable.axial_stiffness_n
        self._visc = winch.viscous_friction_n_m_s / (r * r)
        self._coul = winch.coulomb_friction_n_m / r
        # the Coulomb tanh's width (cable speed, m/s): the drum's own unless told otherwise
        self._width = r * COULOMB_WIDTH_RAD_S
        if friction_width_m_s is not None:
            self.set_friction_width(friction_width_m_s)
        self._t = [math.nan, math.nan, math.nan]  # tension estimate, N (nan: not primed)
        self._w = [0.0, 0.0, 0.0]  # stretch-rate estimate, m/s
        self._k = [math.nan, math.nan, math.nan]  # stiffness the gains are for, N/m
        self._dt = [math.nan, math.nan, math.nan]  # nominal period the gains are for, s
        self._h = [MAX_SUBSTEP_S] * 3  # the stable sub-step at that stiffness, s
        self._inv_sgg = [0.0, 0.0, 0.0]  # per cable: 1 / sum of the squared step response
        self._n = [1, 1, 1]  # sub-steps per nominal period
        self._steps = [[0.0] * MAX_SUBSTEPS for _ in range(3)]  # the unit-step response
        self.reprimes = 0  # estimates dropped as implausible or too long to step

    def reset(self) -> None:
        """Forget the estimates (the drives ran on someone else's command): re-prime from the
        next load-cell sample."""
        for i in range(3):
            self._t[i] = math.nan
            self._w[i] = 0.0

    def set_friction_width(self, width_m_s: float) -> None:
        """Turn the model's Coulomb friction over *width_m_s* of cable speed (tanh width; at
        least the drum's own, r x ``COULOMB_WIDTH_RAD_S``, which the sub-step is stable for:
        ValueError else)."""
        if width_m_s == self._width:
            return
        narrowest = self._winch.drum_radius_m * COULOMB_WIDTH_RAD_S
        if not width_m_s >= narrowest * (1.0 - 1e-9):
            raise ValueError(
                f"tension predictor: friction width {width_m_s!r} m/s is narrower than the "
                f"drum's own {narrowest:g} m/s (winch.drum_radius_m x {COULOMB_WIDTH_RAD_S} rad/s)"
            )
        self._width = width_m_s

    def estimate_n(self, i: int) -> float:
        """Cable *i*'s tension estimate (N; nan before the first sample)."""
        return self._t[i]

    def stiffness_n_m(self, i: int) -> float:
        """The stiffness (N/m) cable *i*'s gains are for (nan before the first length)."""
        return self._k[i]

    def substeps(self, i: int) -> int:
        """Sub-steps of cable *i*'s prediction over the nominal period."""
        return self._n[i]

    def set_length(self, i: int, length_m: float, period_s: float) -> None:
        """Cable *i* is *length_m* long and the control period (nominal, 1 / rate_hz)
        *period_s*: recompute its gains if they moved."""
        if not (math.isfinite(length_m) and period_s > 0.0):
            return
        k = self._ea / max(length_m, MIN_LENGTH_M)
        k_old, dt_old = self._k[i], self._dt[i]
        if (
            math.isfinite(k_old)
            and abs(k - k_old) <= RECOMPUTE_FRACTION * k_old
            and abs(period_s - dt_old) <= RECOMPUTE_FRACTION * dt_old
        ):
            return
        self._k[i], self._dt[i] = k, period_s
        self._h[i] = stable_substep_s(self._winch, self._cable, length_m)
        self._step_response(i, k, period_s)

    def _step_response(self, i: int, k: float, dt: float) -> None:
        """Cable *i*'s tension response g_j at each sub-step to a unit force step from rest
        (linear, without friction), and 1 / sum g_j^2: the least-squares correction is
        v = -sum (T_j - target) g_j / sum g_j^2, T_j the free response."""
        # the schema (steppable_problem) keeps this within MAX_SUBSTEPS for the period
        n = min(MAX_SUBSTEPS, max(1, math.ceil(dt / self._h[i] - 1e-9)))
        self._n[i] = n
        m, c, h = self._m, self._c, dt / n
        e, w, sgg = -1.0, 0.0, 0.0  # e = T - u: the force is one newton above the tension
        steps = self._steps[i]
        for j in range(n):
            wd = -e / m
            w += h * wd
            e += h * (k * w + c * wd)
            steps[j] = e + 1.0
            sgg += steps[j] * steps[j]
        self._inv_sgg[i] = 1.0 / sgg

    def correct(self, i: int, measured_n: float, gain: float, rate_gain: float) -> None:
        """Fold in cable *i*'s load-cell sample (a non-finite one is skipped); the first one
        primes the estimate. *rate_gain* x the innovation / c corrects the stretch rate (none
        for an undamped cable model, c = 0)."""
        if not math.isfinite(measured_n):
            return
        t = self._t[i]
        if not math.isfinite(t):
            self._t[i], self._w[i] = measured_n, 0.0
            return
        y = measured_n - t
        self._t[i] = t + gain * y
        self._w[i] += rate_gain * y * self._inv_c

    def correction(self, i: int, target_n: float, force_n: float, rate_m_s: float) -> float:
        """Extra force (N, within +-``CORRECTION_LIMIT_N``) on top of *force_n* (the target plus
        its friction feed-forward) that brings cable *i* closest to *target_n* over the coming
        nominal period (the drive holds the command that long, whatever this tick's dt), its
        length changing at *rate_m_s*; 0 while its estimate or gains are unknown."""
        t = self._t[i]
        if not (math.isfinite(t) and math.isfinite(self._k[i])):
            return 0.0
        w = self._w[i]
        n = self._n[i]
        k, m, c, h = self._k[i], self._m, self._c, self._dt[i] / n
        visc, coul, width = self._visc, self._coul, self._width
        s = 0.0
        steps = self._steps[i]
        for j in range(n):
            x_dot = rate_m_s - w
            wd = (force_n - t + visc * x_dot + coul * math.tanh(x_dot / width)) / m
            w += h * wd
            t += h * (k * w + c * wd)
            s += (t - target_n) * steps[j]
        v = -s * self._inv_sgg[i]
        if not math.isfinite(v):
            return 0.0
        return CORRECTION_LIMIT_N if v > CORRECTION_LIMIT_N else max(v, -CORRECTION_LIMIT_N)

    def advance(self, i: int, force_n: float, rate_m_s: float, dt: float, t_max_n: float) -> None:
        """Step cable *i*'s estimate over the *dt* (s) that really elapsed under the model force
        *force_n* (the command without its inertia feed-forward and integral parts), its length
        changing at *rate_m_s*. An estimate that leaves the plausible range (around the tension
        cap *t_max_n*), or a *dt* too long to step within ``MAX_SUBSTEPS``, is dropped and
        re-primed from the next load-cell sample (counted in ``reprimes``)."""
        t = self._t[i]
        if not (math.isfinite(t) and math.isfinite(self._k[i])):
            self._t[i] = math.nan  # re-prime from the next sample
            return
        if not dt > 0.0:
            return
        n = math.ceil(dt / self._h[i] - 1e-9)
        if n > MAX_SUBSTEPS:
            self._t[i], self._w[i] = math.nan, 0.0
            self.reprimes += 1
            return
        n = max(1, n)
        w = self._w[i]
        k, m, c, h = self._k[i], self._m, self._c, dt / n
        visc, coul, width = self._visc, self._coul, self._width
        for _ in range(n):
            x_dot = rate_m_s - w
            wd = (force_n - t + visc * x_dot + coul * math.tanh(x_dot / width)) / m
            w += h * wd
            t += h * (k * w + c * wd)
        if PLAUSIBLE_LOW_FACTOR * t_max_n <= t <= PLAUSIBLE_HIGH_FACTOR * t_max_n and math.isfinite(
            w
        ):
            self._t[i], self._w[i] = t, w
        else:
            self._t[i], self._w[i] = math.nan, 0.0
            self.reprimes += 1
