"""The tension loop: drive commands that make the cables carry their targets.

``torque`` mode (cyclic synchronous torque): the motor torque is the target tension times the
drum radius, plus a PI correction on the load cells, inertia / friction feed-forward from the
cable length rates and (``predictive``) the model-based correction of
:mod:`~ppcdm_ctrl.control.tension_predictor` for the drum's and cable's own dynamics, which
otherwise lag every target step by some 20 ms. The friction feed-forward and the predictor's
drum model turn the Coulomb friction over ``tension_loop.friction_speed_width_m_s`` of cable speed
(tanh), not over the drum's own much narrower width: the speed they have is the estimated length
rate, whose noise (some 0.01 m/s) flipped a sign taken at the drum's width on a quarter of the
ticks near the tension floor and made the loop add the friction where it should subtract it
(dips of 4 N; docs/control.md). ``velocity`` mode (cyclic synchronous velocity):
the length-rate feed-forward plus an admittance on the tension error, speed- and slew-limited.
With ``trusted`` False (HOLD: the swing estimate, hence the length rates, is not trusted) no
kinematic feed-forward is used, and the predictor keeps the cable stiffness of the last trusted
cable lengths. The predictor restarts from the load cells whenever the drives ran on a command it
did not predict (another command, predictive off, a passive tick: :meth:`reset_predictor`).
"""

from __future__ import annotations

import math

from hal.types import DriveCommand, DriveMode
from ppcdm_ctrl.control.derivative import Derivative
from ppcdm_ctrl.control.tension_predictor import TensionPredictor
from ppcdm_ctrl.model.params import Cable, Controller, Winch
from ppcdm_ctrl.model.tension_steps import predictor_problem

ZERO3 = (0.0, 0.0, 0.0)


class TensionLoop:
    """Per-cable tension control; keeps its integrals, L'' filters and predictor between ticks."""

    def __init__(self, cfg: Controller, winch: Winch, cable: Cable) -> None:
        r = winch.drum_radius_m
        self._r = r
        self._m_eq = winch.inertia_kg_m2 / (r * r)
        self._visc = winch.viscous_friction_n_m_s / (r * r)
        self._coul = winch.coulomb_friction_n_m / r
        self._integral = [0.0, 0.0, 0.0]
        self._length_acc = [Derivative() for _ in range(3)]
        self._winch, self._cable = winch, cable
        check_config(cfg, winch, cable)
        self.predictor = TensionPredictor(winch, cable)
        self.cfg = cfg
        self._sent = [math.nan, math.nan, math.nan]  # the torques this loop wrote last
        self._predicted = False  # the predictor ran on the last command this loop wrote

    @property
    def cfg(self) -> Controller:
        """The controller tuning the loop runs on."""
        return self._cfg

    @cfg.setter
    def cfg(self, cfg: Controller) -> None:
        # the predictor's friction width follows the tuning here, not on every tick
        self.predictor.set_friction_width(cfg.tension_loop.friction_speed_width_m_s)
        self._cfg = cfg

    def check(self, cfg: Controller) -> None:
        """Refuse (ValueError naming the keys) tuning this loop's predictor cannot run."""
        check_config(cfg, self._winch, self._cable)

    def reset_predictor(self) -> None:
        """Forget the predictor's estimates and what this loop wrote (a new tuning, or a tick
        on which the drives ran on someone else's command): it re-primes from the load cells."""
        self.predictor.reset()
        self._sent[0] = self._sent[1] = self._sent[2] = math.nan
        self._predicted = False

    def run(
        self,
        target,
        length_rates,
        measured,
        dt: float,
        cmd: DriveCommand,
        trusted: bool,
        lengths=None,
    ):
        """Fill *cmd* so the cables carry *target* while following the payload. *lengths* (m,
        or None) give the predictor its cable stiffness, taken only when *trusted*."""
        tl = self.cfg.tension_loop
        if tl.mode == "velocity":
            self._velocity(target, length_rates if trusted else ZERO3, measured, dt, cmd)
        else:
            use_ff = tl.feedforward and trusted
            self._torque(target, length_rates, measured, dt, cmd, use_ff, lengths, trusted)

    def _torque(
        self, target, length_rates, measured, dt, cmd: DriveCommand, use_ff, lengths, trusted
    ):
        tl = self.cfg.tension_loop
        r, m_eq, visc, coul = self._r, self._m_eq, self._visc, self._coul
        width = tl.friction_speed_width_m_s
        i_lim = tl.integral_limit_n
        t_cap = self.cfg.limits.t_max_n
        torques, speeds = cmd.torque_n_m, cmd.cable_speed_m_s
        pred, sent = self.predictor, self._sent
        predictive = tl.predictive
        if predictive and not (
            self._predicted
            and cmd.enable
            and cmd.mode == DriveMode.TORQUE
            and torques[0] == sent[0]
            and torques[1] == sent[1]
            and torques[2] == sent[2]
        ):
            pred.reset()  # the drives ran on another command since: the model lost track
        period = 1.0 / self.cfg.rate_hz  # the drive holds this command until the next tick
        for i in range(3):
            rate = length_rates[i] if use_ff else 0.0
            acc = self._length_acc[i].update(rate, dt) if use_ff else 0.0
            t_meas = measured[i]
            err = target[i] - t_meas if math.isfinite(t_meas) else 0.0
            integ = self._integral[i] + tl.integral_per_s * err * dt
            integ = min(max(integ, -i_lim), i_lim)
            self._integral[i] = integ
            inertia = -m_eq * acc if tl.inertia_feedforward else 0.0
            force = target[i] + tl.proportional * err
            if tl.friction_feedforward:
                force -= visc * rate + coul * math.tanh(rate / width)
            if predictive:
                if trusted and lengths is not None:
                    pred.set_length(i, lengths[i], period)
                pred.correct(i, t_meas, tl.observer_gain, tl.observer_rate_gain)
                force += pred.correction(i, target[i], force, rate)
            force += integ + inertia
            # a tension-controlled winch only ever pulls, and never beyond the tension limit
            force = 0.0 if force < 0.0 else (t_cap if force > t_cap else force)
            if predictive:  # the model knows the friction; the payload's L'' and the bias not
                pred.advance(i, force - integ - inertia, rate, dt, t_cap)
            torques[i] = sent[i] = r * force
            speeds[i] = rate
        self._predicted = predictive
        cmd.enable = True
        cmd.mode = DriveMode.TORQUE

    def _velocity(self, target, length_rates, measured, dt, cmd: DriveCommand) -> None:
        tl = self.cfg.tension_loop
        lim = self.cfg.limits
        vmax, dv = lim.max_cable_speed_m_s, lim.max_cable_accel_m_s2 * dt
        speeds = cmd.cable_speed_m_s
        for i in range(3):
            ff = length_rates[i] if tl.feedforward else 0.0
            t_meas = measured[i]
            err = t_meas - target[i] if math.isfinite(t_meas) else 0.0
            v = ff + tl.gain_m_s_per_n * err
            prev = speeds[i]
            v = min(max(v, prev - dv), prev + dv)
            speeds[i] = min(max(v, -vmax), vmax)
        self._predicted = False
        cmd.enable = True
        cmd.mode = DriveMode.VELOCITY


def check_config(cfg: Controller, winch: Winch, cable: Cable) -> None:
    """Refuse (ValueError naming the keys) a predictive torque loop whose cable model the
    predictor cannot step stably (:func:`~ppcdm_ctrl.model.tension_steps.predictor_problem`).
    The schema refuses such a rig file; this covers configs built in memory."""
    problem = predictor_problem(cfg, winch, cable)
    if problem:
        raise ValueError(problem)
