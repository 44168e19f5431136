"""One control tick: snapshot, estimate, law, allocate, tension loop, supervise, command.

Pure computation on values already received: no I/O, no logging, no waiting. ``dt`` comes from
the loop's timestamps (clamped). Everything the tick decides is kept in :attr:`Controller.last`
for telemetry, which is recorded off the hot path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hal.types import DriveCommand, DriveMode, SensorSnapshot
from ppcdm_ctrl.control.allocation import (
    AllocationLimits,
    AllocationResult,
    allocate_bracketing,
    allocate_min_norm,
    pretension_tensions,
)
from ppcdm_ctrl.control.antiswing import acat_force, deck_feedforward, finite2, hold_force
from ppcdm_ctrl.control.cable_geometry import CableModel
from ppcdm_ctrl.control.estimator import EstimatorConfig, SwingEstimator
from ppcdm_ctrl.control.supervisor import State, Supervisor
from ppcdm_ctrl.model.geometry import ArmGeometry
from ppcdm_ctrl.model.params import Rig

DERIVATIVE_TIME_CONSTANT_S = 0.03  # low-pass of differentiated encoder / gyro signals
MAX_DT_S = 0.05


@dataclass(slots=True)
class TickRecord:
    """What one tick decided (for telemetry and tests)."""

    t_s: float = 0.0
    state: int = 0
    theta_x_rad: float = 0.0
    theta_y_rad: float = 0.0
    rate_x_rad_s: float = 0.0
    rate_y_rad_s: float = 0.0
    force_demand_n: tuple[float, float] = (0.0, 0.0)
    gamma: float = 1.0
    saturated: bool = False
    target_tension_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    measured_tension_n: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    cable_speed_m_s: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    assist_n: float = 0.0


class _Derivative:
    """First-order low-passed derivative of a sampled signal (for H', roll'', pitch'')."""

    def __init__(self, tau_s: float) -> None:
        self.tau = tau_s
        self.prev = math.nan
        self.value = 0.0

    def update(self, x: float, dt: float) -> float:
        if math.isfinite(self.prev) and dt > 0.0 and math.isfinite(x):
            raw = (x - self.prev) / dt
            a = dt / (self.tau + dt)
            self.value += a * (raw - self.value)
        self.prev = x
        return self.value


class Controller:
    """The ACAT controller's per-tick computation (the loop shell calls :meth:`tick`)."""

    def __init__(self, rig: Rig, law: str | None = None, base_z_m: float = 0.0) -> None:
        c = rig.controller
        self.rig = rig
        self.law = law or c.law
        if self.law not in ("acat", "hold"):
            raise ValueError(f"unknown law {self.law!r}; known: acat, hold")
        self.cfg = c
        self.mass = rig.payload.mass_kg
        self.g = rig.gravity_m_s2
        self.drum_radius_m = rig.winch.drum_radius_m
        lim = c.limits
        self.alloc_limits = AllocationLimits(
            t_min_n=lim.t_min_n,
            t_max_n=lim.t_max_n - lim.headroom_n,
            lift_max_n=lim.lift_fraction * rig.weight_n,
            t_pre_n=lim.t_pre_n,
            pretension=lim.pretension,
        )
        self.estimator = SwingEstimator(
            EstimatorConfig(
                sigma_meas_rad=math.radians(c.estimator.sigma_meas_deg),
                q_accel_rad2_s3=c.estimator.q_accel_deg2_s3 * (math.pi / 180) ** 2,
                gate_sigma=c.estimator.gate_sigma,
                max_dt_s=MAX_DT_S,
            )
        )
        self.cables = CableModel(ArmGeometry.from_params(rig.crane), base_z_m)
        self.supervisor = Supervisor(lim)
        self._hoist_rate = _Derivative(DERIVATIVE_TIME_CONSTANT_S)
        self._roll_acc = _Derivative(DERIVATIVE_TIME_CONSTANT_S)
        self._pitch_acc = _Derivative(DERIVATIVE_TIME_CONSTANT_S)
        self._last_swing_t = math.nan
        self._last_swing_z = (math.nan, math.nan)
        self._last_accepted_t = math.nan
        self._ramp_start_s = math.nan
        # three tensions (N); tuple[float, ...]: the shaping builds them from generators
        self._ramp_from: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._last_target: tuple[float, ...] = (lim.t_pre_n,) * 3
        self._assist_n = 0.0
        self._tension_integral = [0.0, 0.0, 0.0]
        self._active_since = math.nan
        self._length_acc = [_Derivative(DERIVATIVE_TIME_CONSTANT_S) for _ in range(3)]
        self.command = DriveCommand()
        self.last = TickRecord()
        self.counts = {
            "saturated": 0,
            "infeasible": 0,
            "nonfinite": 0,
            "invalid_geometry": 0,
            "estimator_restarts": 0,
        }

    # --- operator requests (between ticks) --------------------------------------------------
    def apply_tuning(self, cfg) -> None:
        """Swap in new controller tuning (a validated ``params.Controller``) between two ticks.

        Gains, estimator noise, limits and loop settings take effect at the next tick; the
        state (estimate, integrals, supervisor state) carries on.
        """
        lim = cfg.limits
        self.estimator.set_noise(
            math.radians(cfg.estimator.sigma_meas_deg),
            cfg.estimator.q_accel_deg2_s3 * (math.pi / 180) ** 2,
            cfg.estimator.gate_sigma,
        )
        self.alloc_limits = AllocationLimits(
            t_min_n=lim.t_min_n,
            t_max_n=lim.t_max_n - lim.headroom_n,
            lift_max_n=lim.lift_fraction * self.rig.weight_n,
            t_pre_n=lim.t_pre_n,
            pretension=lim.pretension,
        )
        self.supervisor.limits = lim
        self.cfg = cfg

    def start(self, now_s: float) -> None:
        self.supervisor.start(now_s)

    def request_stop(self, now_s: float, cause: str = "stop requested") -> None:
        self.supervisor.request_stop(now_s, cause)

    # --- the tick ---------------------------------------------------------------------------
    def tick(self, now_s: float, dt_s: float, snap: SensorSnapshot) -> DriveCommand:
        """Compute this tick's drive command from the snapshot."""
        dt = dt_s if 0.0 < dt_s <= MAX_DT_S else (MAX_DT_S if dt_s > MAX_DT_S else 1e-6)
        sup = self.supervisor
        state = sup.check(now_s, snap)
        est = self._estimate(snap, dt)
        cmd = self.command
        rec = self.last
        rec.t_s = now_s
        if state in (State.IDLE, State.FAULT, State.SAFE):
            self._passive(state, cmd)
            rec.state = int(sup.state)
            return cmd
        if state == State.PRETENSION and sup.waiting:
            # start-up, not every sensor has spoken: no geometry yet, keep the cables as they are
            target = self._shape_target(now_s, state, None, snap)
            self._tension_loop(target, (0.0, 0.0, 0.0), snap.tension_n, dt, cmd, False)
            rec.state = int(sup.state)
            rec.target_tension_n = target
            return cmd
        hoist_rate = self._hoist_rate.update(snap.hoist_m, dt)
        roll_acc = self._roll_acc.update(snap.roll_rate_rad_s, dt)
        pitch_acc = self._pitch_acc.update(snap.pitch_rate_rad_s, dt)
        roll = snap.roll_rad if math.isfinite(snap.roll_rad) else 0.0
        pitch = snap.pitch_rad if math.isfinite(snap.pitch_rad) else 0.0
        geo = self.cables.update(
            est.theta_x_rad,
            est.theta_y_rad,
            est.rate_x_rad_s,
            est.rate_y_rad_s,
            snap.hoist_m,
            hoist_rate,
            snap.slew_rad,
            snap.luff_rad,
            roll,
            pitch,
            dt,
        )
        # the law's demand (only in ACTIVE)
        force = (0.0, 0.0)
        if state != State.ACTIVE:
            self._active_since = math.nan
        else:
            if self.law == "acat":
                a = self.cfg.acat
                force = acat_force(
                    self.mass, self.g, a.k_x_s, a.k_y_s, est.rate_x_rad_s, est.rate_y_rad_s
                )
            else:
                h = self.cfg.hold
                s, p0 = geo.payload_m, geo.hold_point_m
                ff = (0.0, 0.0)
                if h.feedforward:
                    ff = deck_feedforward(
                        self.mass,
                        self.g,
                        p0,
                        roll,
                        _finite_or_zero(snap.roll_rate_rad_s),
                        roll_acc,
                        pitch,
                        _finite_or_zero(snap.pitch_rate_rad_s),
                        pitch_acc,
                    )
                v = geo.payload_rate_m_s
                force = hold_force(
                    h.stiffness_n_m,
                    h.damping_n_s_m,
                    (s[0] - p0[0], s[1] - p0[1]),
                    (v[0], v[1]),
                    ff,
                )
            if math.isnan(self._active_since):
                self._active_since = now_s
            if self.cfg.engage_ramp_s > 0.0:
                w = min(1.0, (now_s - self._active_since) / self.cfg.engage_ramp_s)
                force = (w * force[0], w * force[1])
            if not finite2(force):
                self.counts["nonfinite"] += 1
                sup.fault(now_s, "non-finite force from the anti-swing law")
                self._passive(sup.check(now_s, snap), cmd)
                rec.state = int(sup.state)
                return cmd
        limits = self._limits_with_assist(snap, dt, state, geo)
        if self.law == "acat":
            res = allocate_bracketing(geo.a_matrix, geo.ez_inertial, force, limits)
        else:
            res = allocate_min_norm(geo.a_matrix, geo.ez_inertial, force, limits)
        if res.invalid_input:
            self.counts["invalid_geometry"] += 1
            sup.fault(now_s, "non-finite cable geometry (allocation input)")
            self._passive(sup.check(now_s, snap), cmd)
            rec.state = int(sup.state)
            return cmd
        if state == State.HOLD:
            # the swing estimate is not trusted, so neither is the geometry built on it: hold
            # the plain pretension on every cable (as SAFE does, but under tension control)
            t_pre = self.cfg.limits.t_pre_n
            res = res._replace(tensions_n=(t_pre, t_pre, t_pre), pretension_n=(t_pre,) * 3)
        target = self._shape_target(now_s, state, res, snap)
        # in HOLD the swing estimate is not trusted: no kinematic feed-forward from it
        trusted = state != State.HOLD
        self._tension_loop(target, geo.length_rates_m_s, snap.tension_n, dt, cmd, trusted)
        if not all(math.isfinite(v) for v in cmd.cable_speed_m_s):
            self.counts["nonfinite"] += 1
            sup.fault(now_s, "non-finite cable speed command")
            self._passive(sup.check(now_s, snap), cmd)
        rec.state = int(sup.state)
        rec.theta_x_rad, rec.theta_y_rad = est.theta_x_rad, est.theta_y_rad
        rec.rate_x_rad_s, rec.rate_y_rad_s = est.rate_x_rad_s, est.rate_y_rad_s
        rec.force_demand_n = force
        rec.gamma = res.gamma
        rec.saturated = res.saturated
        rec.target_tension_n = target
        rec.measured_tension_n[:] = snap.tension_n
        rec.cable_speed_m_s[:] = cmd.cable_speed_m_s
        rec.assist_n = self._assist_n
        if res.saturated:
            self.counts["saturated"] += 1
        if res.infeasible:
            self.counts["infeasible"] += 1
        return cmd

    # --- pieces -----------------------------------------------------------------------------
    def _estimate(self, snap: SensorSnapshot, dt: float):
        """Fold in a new swing sample; a repeated (bit-identical) value counts as missing, and
        after a gap longer than the staleness limit the filter restarts at the sample, so that
        neither a frozen sensor nor a long prediction leaves the estimate somewhere else."""
        t = snap.swing_t_s
        z = (snap.theta_x_rad, snap.theta_y_rad)
        if t == self._last_swing_t or not math.isfinite(t):
            return self.estimator.step(dt, None, None)
        self._last_swing_t = t
        if z == self._last_swing_z:
            return self.estimator.step(dt, None, None)
        self._last_swing_z = z
        gap = t - self._last_accepted_t
        self._last_accepted_t = t
        if not gap <= self.cfg.limits.stale_after_s and all(math.isfinite(v) for v in z):
            self.estimator.reset(z[0], z[1])
            self.counts["estimator_restarts"] += 1
            return self.estimator.estimate
        return self.estimator.step(dt, z[0], z[1])

    def _passive(self, state: State, cmd: DriveCommand) -> None:
        """Drive command in IDLE (disabled) and FAULT/SAFE (constant pretension torque)."""
        speeds = cmd.cable_speed_m_s
        speeds[0] = speeds[1] = speeds[2] = 0.0
        if state == State.IDLE:
            cmd.enable = False
            cmd.mode = DriveMode.VELOCITY
            return
        cmd.enable = True
        cmd.mode = DriveMode.TORQUE
        tau = self.drum_radius_m * self.cfg.limits.t_pre_n
        cmd.torque_n_m[0] = cmd.torque_n_m[1] = cmd.torque_n_m[2] = tau
        self._assist_n = 0.0

    def _limits_with_assist(self, snap, dt, state, geo) -> AllocationLimits:
        """Raise the pretension along the null space so the lifting cable stays <= the goal.

        Tension assist (paper Figs. 16-17): an integral on the lifting-cable load cell gives the
        extra vertical pull wanted; the pretension is scaled so that its vertical pull grows by
        that much. It adds no horizontal force (balanced mode) and is capped at half the lift
        limit, the allocator's own cap on the pretension.
        """
        a = self.cfg.assist
        base = self.alloc_limits
        if not a.enabled or state not in (State.ACTIVE, State.HOLD):
            self._assist_n = 0.0
            return base
        t_lift = snap.lift_tension_n
        if math.isfinite(t_lift):
            goal = a.target_fraction * self.rig.weight_n
            self._assist_n += a.gain_per_s * dt * (t_lift - goal)
        self._assist_n = min(max(self._assist_n, 0.0), 0.5 * base.lift_max_n)
        if self._assist_n <= 0.0:
            return base
        pre = pretension_tensions(geo.a_matrix, geo.ez_inertial, base)
        ez = geo.ez_inertial
        lift = sum(e * t for e, t in zip(ez, pre.tensions_n, strict=True))
        if not lift > 0.0:
            return base
        t_pre = min(base.t_pre_n * (1.0 + self._assist_n / lift), 0.5 * base.t_max_n)
        return AllocationLimits(
            t_min_n=base.t_min_n,
            t_max_n=base.t_max_n,
            lift_max_n=base.lift_max_n,
            t_pre_n=t_pre,
            pretension=base.pretension,
        )

    def _shape_target(self, now_s, state, res: AllocationResult | None, snap):
        """Pretension ramp on start, stop ramp on stop; otherwise the allocator's tensions."""
        target: tuple[float, ...] = (
            res.tensions_n if res is not None else (self.cfg.limits.t_pre_n,) * 3
        )
        ramp = None
        if state == State.PRETENSION:
            ramp = self.cfg.pretension_ramp_s
            if self.supervisor.waiting:  # sensors not all there yet: keep the cables as they are
                self._ramp_start_s = math.nan
                lim = self.cfg.limits
                return tuple(
                    min(max(t, lim.t_min_n), lim.t_max_n) if math.isfinite(t) else lim.t_min_n
                    for t in snap.tension_n
                )
            if math.isnan(self._ramp_start_s):
                self._ramp_start_s = now_s
                self._ramp_from = tuple(
                    t if math.isfinite(t) else self.cfg.limits.t_min_n for t in snap.tension_n
                )
        elif state == State.STOPPING:
            ramp = self.cfg.stop_ramp_s
            if math.isnan(self._ramp_start_s):
                self._ramp_start_s = now_s
                self._ramp_from = self._last_target
            assert res is not None  # only a PRETENSION that waits for sensors has no allocation
            target = res.pretension_n
        else:
            self._ramp_start_s = math.nan
            # slew-limit the targets so a jump in demand does not ring the cables
            step = self.cfg.max_tension_rate_n_s * (1.0 / self.cfg.rate_hz)
            target = tuple(
                min(max(t, p - step), p + step)
                for t, p in zip(target, self._last_target, strict=True)
            )
        if ramp is not None:
            w = min(1.0, (now_s - self._ramp_start_s) / ramp)
            target = tuple(
                (1.0 - w) * a + w * b for a, b in zip(self._ramp_from, target, strict=True)
            )
            if w >= 1.0:
                self._ramp_start_s = math.nan
                if state == State.PRETENSION:
                    self.supervisor.pretensioned(now_s)
                else:
                    self.supervisor.stopped(now_s)
        self._last_target = target
        return target

    def _tension_loop(
        self, target, length_rates, measured, dt, cmd: DriveCommand, trusted: bool = True
    ) -> None:
        """Drive commands that make the cables carry *target* while following the payload.

        With *trusted* False (HOLD) the cable length rates from the estimate are not used.
        """
        tl = self.cfg.tension_loop
        use_ff = tl.feedforward and trusted
        if tl.mode == "velocity":
            rates = length_rates if trusted else (0.0, 0.0, 0.0)
            self._velocity_loop(target, rates, measured, dt, cmd)
            return
        w = self.rig.winch
        r = w.drum_radius_m
        m_eq = w.inertia_kg_m2 / (r * r)
        visc = w.viscous_friction_n_m_s / (r * r)
        coul = w.coulomb_friction_n_m / r
        i_lim = tl.integral_limit_n
        torques = cmd.torque_n_m
        speeds = cmd.cable_speed_m_s
        for i in range(3):
            rate = length_rates[i] if use_ff else 0.0
            acc = self._length_acc[i].update(rate, dt) if use_ff else 0.0
            t_meas = measured[i]
            err = target[i] - t_meas if math.isfinite(t_meas) else 0.0
            integ = self._tension_integral[i] + tl.integral_per_s * err * dt
            integ = min(max(integ, -i_lim), i_lim)
            self._tension_integral[i] = integ
            force = target[i] + tl.proportional * err + integ
            if tl.inertia_feedforward:
                force -= m_eq * acc
            if tl.friction_feedforward:
                force -= visc * rate + coul * math.tanh(rate / (r * 0.05))
            # a tension-controlled winch only ever pulls, and never beyond the tension limit
            t_cap = self.cfg.limits.t_max_n
            torques[i] = r * (0.0 if force < 0.0 else (t_cap if force > t_cap else force))
            speeds[i] = rate
        cmd.enable = True
        cmd.mode = DriveMode.TORQUE

    def _velocity_loop(self, target, length_rates, measured, dt, cmd: DriveCommand) -> None:
        """Cable speeds: kinematic feed-forward + admittance on the tension error, limited."""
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
        cmd.enable = True
        cmd.mode = DriveMode.VELOCITY


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0
