"""One control tick: estimate, judge, then the command for the state judged.

The order of a tick (:meth:`Controller.tick`), so the command is always built for the state the
supervisor decided and the supervisor is asked once:

1. the controller folds the new swing sample into the estimate (every tick, in every state);
2. the supervisor judges, once: the snapshot against its limits and plausibility bounds, the HAL
   read status of this tick, the write status of the last tick and the controller's outcome of
   the last tick (a ramp that finished, a command it refused to send). Its decision is the
   state of this tick;
3. the controller builds the command for that state: nothing (IDLE), constant pretension torque
   (FAULT, SAFE), the cables as they are (PRETENSION while sensors are missing), or derivatives,
   cable geometry, the law's demand (ACTIVE and DEGRADED only), allocation (on the two healthy
   cables in DEGRADED), slack guard, target shaping and the tension loop. What it produced
   for the supervisor goes into its :class:`Outcome`, judged next tick: a finished ramp
   (PRETENSION -> ACTIVE, STOPPING -> IDLE), or a product that is not finite (force,
   geometry, command). Such a command is never sent: the tick sends the safe command
   (constant pretension torque) instead and the supervisor goes FAULT at the next tick, then
   SAFE - the only tick whose command is not its state's, and it is the safe one.

Pure computation on values already received: no I/O, no logging, no waiting. ``dt`` comes from
the loop's timestamps (clamped). Everything the tick decides is kept in :attr:`Controller.last`
for telemetry, which is recorded off the hot path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hal.types import DriveCommand, DriveMode, SensorSnapshot, Status
from ppcdm_ctrl.control.allocation import AllocationLimits, allocate_two_cable
from ppcdm_ctrl.control.assist import TensionAssist
from ppcdm_ctrl.control.cable_geometry import CableGeometry, CableModel
from ppcdm_ctrl.control.derivative import Derivative
from ppcdm_ctrl.control.estimator import EstimatorConfig, SwingEstimator
from ppcdm_ctrl.control.laws.base import Law, LawInputs, Vec2, finite2
from ppcdm_ctrl.control.laws.table import law_by_name
from ppcdm_ctrl.control.mass_estimator import MassEstimate
from ppcdm_ctrl.control.slack_guard import SlackGuard
from ppcdm_ctrl.control.supervisor import Outcome, SensorRanges, State, Supervisor
from ppcdm_ctrl.control.swing_drive import SwingDrive
from ppcdm_ctrl.control.target_shaping import TargetShaper
from ppcdm_ctrl.control.tension_loop import ZERO3, TensionLoop
from ppcdm_ctrl.model.geometry import ArmGeometry
from ppcdm_ctrl.model.params import Controller as ControllerParams
from ppcdm_ctrl.model.params import Rig

MAX_DT_S = 0.05
MASS_STEP = 0.005  # the limits follow the mass estimate in steps of 0.5 %
DEGRADED_LAW = "hold"
PASSIVE = (State.IDLE, State.FAULT, State.SAFE)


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


def _alloc_limits(cfg: ControllerParams, weight_n: float, law: Law) -> AllocationLimits:
    """The allocation's limits from the tuning; t_min raised by the law's own floor margin."""
    lim = cfg.limits
    floor = lim.t_min_n + (law.floor_margin_n(cfg) if law.floor_margin_n is not None else 0.0)
    if floor > lim.t_pre_n:
        raise ValueError(
            f"controller.limits.t_min_n {lim.t_min_n} + the law's floor margin "
            f"{floor - lim.t_min_n} (controller.mpc.tension_margin_n for mpc) must not exceed "
            f"controller.limits.t_pre_n {lim.t_pre_n}"
        )
    return AllocationLimits(
        t_min_n=floor,
        t_max_n=lim.t_max_n - lim.headroom_n,
        lift_max_n=lim.lift_fraction * weight_n,
        t_pre_n=lim.t_pre_n,
        pretension=lim.pretension,
    )


def _estimator_noise(cfg: ControllerParams) -> tuple[float, float, float, float]:
    """(sigma_meas rad, q rad²/s³, gate, disturbance q rad²/s⁵) of the swing filter."""
    e = cfg.estimator
    pendulum = e.model == "deck_pendulum"
    q = e.pendulum_q_accel_deg2_s3 if pendulum else e.q_accel_deg2_s3
    q_d = e.pendulum_disturbance_q_deg2_s5 if pendulum else 0.0
    deg2 = (math.pi / 180) ** 2
    return math.radians(e.sigma_meas_deg), q * deg2, e.gate_sigma, q_d * deg2


class Controller:
    """The ACAT controller's per-tick computation (the loop shell calls :meth:`tick`)."""

    def __init__(self, rig: Rig, law: str | None = None, base_z_m: float | None = None) -> None:
        """*base_z_m*: the crane base's height above the sway axis; default: the rig file's
        ``ship.base_above_sway_axis_m`` (the lever of the deck feed-forward and cable model)."""
        c = rig.controller
        self.rig = rig
        self.law = law or c.law
        self._law = law_by_name(self.law)
        # DEGRADED runs position hold whatever the law: holding the payload where the braked
        # cable's length puts it keeps that cable taut (a damper lets the payload drift toward
        # the braked tip: the cable goes slack, then snatches; docs/control.md)
        self._degraded_law = law_by_name(DEGRADED_LAW)
        self.cfg = c
        self.alloc_limits = _alloc_limits(c, rig.weight_n, self._law)
        sigma, q, gate, q_d = _estimator_noise(c)
        self.estimator = SwingEstimator(
            EstimatorConfig(
                sigma_meas_rad=sigma,
                q_accel_rad2_s3=q,
                gate_sigma=gate,
                max_dt_s=MAX_DT_S,
                disturbance_q_rad2_s5=q_d,
            )
        )
        if base_z_m is None:
            base_z_m = rig.ship.base_above_sway_axis_m
        self.cables = CableModel(ArmGeometry.from_params(rig.crane), base_z_m)
        self.supervisor = Supervisor(
            c.limits, SensorRanges.from_rig(rig), c.supervisor.on_drive_loss
        )
        self.shaper = TargetShaper(c, self.law)
        self.loop = TensionLoop(c, rig.winch, rig.cable)
        self.assist = TensionAssist(c, rig.weight_n)
        self.guard = SlackGuard(c, rig.weight_n)
        self.outcome = Outcome()
        self._law_in = LawInputs(rig.payload.mass_kg, rig.gravity_m_s2, c)
        # online estimation (controller.estimator): the deck-driven rate model's input, and the
        # payload mass from the load cells' vertical balance (used when mass.enabled)
        self.swing_drive = SwingDrive(rig.gravity_m_s2)
        self.mass = MassEstimate(c.estimator.mass, rig.payload.mass_kg, rig.gravity_m_s2)
        self._mass_used_kg = rig.payload.mass_kg
        self._geo_current = False  # the cable model was updated last tick
        if self._law.new_state is not None:
            self._law_in.state = self._law.new_state(self._law_in)
        self._hoist_rate = Derivative()
        self._roll_acc = Derivative()
        self._pitch_acc = Derivative()
        self._last_swing_t = math.nan
        self._last_swing_z = (math.nan, math.nan)
        self._last_accepted_t = math.nan
        self._active_since = math.nan
        self.command = DriveCommand()
        self.last = TickRecord()
        self.counts = {
            "saturated": 0,
            "infeasible": 0,
            "nonfinite": 0,
            "invalid_geometry": 0,
            "estimator_restarts": 0,
        }
        self.hal_errors = {"read": 0, "write": 0}  # ticks given a non-OK HAL status

    # --- operator requests (between ticks) --------------------------------------------------
    def apply_tuning(self, cfg: ControllerParams) -> None:
        """Swap in new controller tuning (a validated ``params.Controller``) between two ticks.

        Gains, estimator noise, limits and loop settings take effect at the next tick; the
        state (estimate, integrals, supervisor state) carries on, except the tension
        predictor's, which restarts from the load cells when ``tension_loop`` changes (its
        estimate is of the last command it saw). Tuning whose cable model the predictor cannot
        step stably is refused (ValueError) before anything changes.
        """
        self.loop.check(cfg)
        if cfg.tension_loop != self.cfg.tension_loop:
            self.loop.reset_predictor()
        self.estimator.set_noise(*_estimator_noise(cfg))
        self.mass.cfg = cfg.estimator.mass
        w = self._mass_used_kg * self.rig.gravity_m_s2
        self.alloc_limits = _alloc_limits(cfg, w, self._law)
        if not cfg.estimator.mass.enabled:
            self._use_mass(self.rig.payload.mass_kg, cfg)
        self.supervisor.limits = cfg.limits
        self.supervisor.on_drive_loss = cfg.supervisor.on_drive_loss
        self.cfg = self.shaper.cfg = self.loop.cfg = self.assist.cfg = cfg
        self.guard.cfg = self._law_in.cfg = cfg

    @property
    def law_counts(self) -> dict[str, int]:
        """The law's own counters (e.g. the predictive law's solves and fallbacks), or {}."""
        counts = getattr(self._law_in.state, "counts", None)
        return dict(counts) if counts is not None else {}

    def start(self, now_s: float) -> None:
        self.supervisor.start(now_s)

    def request_stop(self, now_s: float, cause: str = "stop requested") -> None:
        self.supervisor.request_stop(now_s, cause)

    # --- the tick ---------------------------------------------------------------------------
    def tick(
        self,
        now_s: float,
        dt_s: float,
        snap: SensorSnapshot,
        read_status: Status = Status.OK,
        write_status: Status = Status.OK,
    ) -> DriveCommand:
        """This tick's drive command from the snapshot.

        *read_status* is what the HAL's ``read()`` returned for *snap*, *write_status* what its
        ``write()`` returned for the last tick's command.
        """
        dt = dt_s if 0.0 < dt_s <= MAX_DT_S else (MAX_DT_S if dt_s > MAX_DT_S else 1e-6)
        if read_status != Status.OK:
            self.hal_errors["read"] += 1
        if write_status != Status.OK:
            self.hal_errors["write"] += 1
        est = self._estimate(snap, dt)
        self._geo_current = False
        sup, out = self.supervisor, self.outcome
        state = sup.judge(now_s, snap, read_status, write_status, out)
        out.clear()
        cmd, rec = self.command, self.last
        rec.t_s, rec.state = now_s, int(state)
        if state in PASSIVE:
            self._passive(state, cmd)
            return cmd
        if state == State.PRETENSION and sup.waiting:
            # start-up, not every sensor has spoken: no geometry yet, keep the cables as they are
            rec.target_tension_n = self.shaper.as_measured(snap.tension_n)
            self.loop.run(rec.target_tension_n, ZERO3, snap.tension_n, dt, cmd, False)
            return cmd
        geo = self._geometry(est, snap, dt)
        force = self._demand(now_s, state, geo)
        if not finite2(force):
            return self._refuse("non-finite force from the anti-swing law", "nonfinite")
        limits = self._limits(state, snap, dt, geo, est, force)
        if state == State.DEGRADED:
            lost = sup.lost_drive
            res = allocate_two_cable(geo.a_matrix, geo.ez_inertial, force, limits, lost)
        else:
            res = self._law.allocate(geo.a_matrix, geo.ez_inertial, force, limits)
        if res.invalid_input:
            return self._refuse("non-finite cable geometry (allocation input)", "invalid_geometry")
        if state == State.HOLD:
            # the swing estimate is not trusted, so neither is the geometry built on it: hold
            # the plain pretension on every cable (as SAFE does, but under tension control)
            t_pre = self.cfg.limits.t_pre_n
            res = res._replace(tensions_n=(t_pre, t_pre, t_pre), pretension_n=(t_pre,) * 3)
        target = self.shaper.shape(
            now_s, state, res, snap.tension_n, geo.ez_inertial, limits.lift_max_n
        )
        out.finished = self.shaper.finished
        if self._law.applied is not None and state in (State.ACTIVE, State.DEGRADED):
            self._law.applied(self._law_in.state, geo.a_matrix, target)  # what is in flight
        # in HOLD the swing estimate is not trusted: no kinematic feed-forward from it
        trusted = state != State.HOLD
        self.loop.run(target, geo.length_rates_m_s, snap.tension_n, dt, cmd, trusted, geo.lengths_m)
        if not _finite_command(cmd):
            self._refuse("non-finite drive command", "nonfinite")
        rec.theta_x_rad, rec.theta_y_rad = est.theta_x_rad, est.theta_y_rad
        rec.rate_x_rad_s, rec.rate_y_rad_s = est.rate_x_rad_s, est.rate_y_rad_s
        rec.force_demand_n = force
        rec.gamma, rec.saturated = res.gamma, res.saturated
        rec.target_tension_n = target
        rec.measured_tension_n[:] = snap.tension_n
        rec.cable_speed_m_s[:] = cmd.cable_speed_m_s
        rec.assist_n = self.assist.value_n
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
        drive = None
        if self.cfg.estimator.model == "deck_pendulum":
            geo = self.cables.out if self._geo_current else None
            drive = self.swing_drive.update(snap, geo, self._law_in.mass_kg, dt)
        self.estimator.set_drive(drive)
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

    def _geometry(self, est, snap: SensorSnapshot, dt: float) -> CableGeometry:
        """Derivatives of the hoist and ship rates, and the cable model for the estimate; fills
        the law's inputs on the way."""
        x = self._law_in
        x.estimate = est
        hoist_rate = self._hoist_rate.update(snap.hoist_m, dt)
        x.roll_acc_rad_s2 = self._roll_acc.update(snap.roll_rate_rad_s, dt)
        x.pitch_acc_rad_s2 = self._pitch_acc.update(snap.pitch_rate_rad_s, dt)
        x.roll_rad = snap.roll_rad if math.isfinite(snap.roll_rad) else 0.0
        x.pitch_rad = snap.pitch_rad if math.isfinite(snap.pitch_rad) else 0.0
        x.roll_rate_rad_s, x.pitch_rate_rad_s = snap.roll_rate_rad_s, snap.pitch_rate_rad_s
        x.hoist_m = snap.hoist_m
        x.geometry = self.cables.update(
            est.theta_x_rad,
            est.theta_y_rad,
            est.rate_x_rad_s,
            est.rate_y_rad_s,
            snap.hoist_m,
            hoist_rate,
            snap.slew_rad,
            snap.luff_rad,
            x.roll_rad,
            x.pitch_rad,
            dt,
        )
        self._geo_current = True
        # in HOLD the swing estimate is not trusted: neither is the balance built on it
        if self.cfg.estimator.mass.enabled and self.supervisor.state != State.HOLD:
            m = self.mass.update(
                snap,
                x.geometry,
                (est.theta_x_rad, est.theta_y_rad),
                (est.rate_x_rad_s, est.rate_y_rad_s),
                x.roll_acc_rad_s2,
                x.pitch_acc_rad_s2,
                dt,
            )
            x.mass_kg = m
            if abs(m - self._mass_used_kg) > MASS_STEP * self._mass_used_kg:
                self._use_mass(m, self.cfg)
        return x.geometry

    def _use_mass(self, mass_kg: float, cfg: ControllerParams) -> None:
        """The weight the limits, the assist and the slack guard work with (rebuilt only when
        the estimate has moved by MASS_STEP: the tick stays allocation-light)."""
        w = mass_kg * self.rig.gravity_m_s2
        self._mass_used_kg = self._law_in.mass_kg = mass_kg
        self.alloc_limits = _alloc_limits(cfg, w, self._law)
        self.assist.weight_n = self.guard.weight_n = w

    def _demand(self, now_s: float, state: State, geo: CableGeometry) -> Vec2:
        """The law's demand in ACTIVE and DEGRADED, faded in over ``engage_ramp_s`` (again on
        entering DEGRADED, after its FAULT tick); none in other states."""
        if state not in (State.ACTIVE, State.DEGRADED):
            self._active_since = math.nan
            return (0.0, 0.0)
        law = self._degraded_law if state == State.DEGRADED else self._law
        if math.isnan(self._active_since):
            self._active_since = now_s
            if self._law.engage is not None:  # nothing of an earlier engagement is in flight
                self._law.engage(self._law_in.state)
        force = law.force(self._law_in)
        if self.cfg.engage_ramp_s > 0.0:
            w = min(1.0, (now_s - self._active_since) / self.cfg.engage_ramp_s)
            force = (w * force[0], w * force[1])
        return force

    def _limits(
        self, state: State, snap: SensorSnapshot, dt: float, geo, est, force: Vec2
    ) -> AllocationLimits:
        """The allocation limits: with the tension assist's pretension in ACTIVE and HOLD, and
        tightened by the slack guard (for the demand *force* and the estimate *est*) in
        ACTIVE, HOLD and DEGRADED."""
        if state not in (State.ACTIVE, State.HOLD, State.DEGRADED):
            self.assist.reset()
            return self.alloc_limits
        base = self.alloc_limits
        if state == State.DEGRADED:
            self.assist.reset()  # two cables: no weight taken off the lifting cable
        else:
            base = self.assist.limits(base, snap.lift_tension_n, dt, geo)
        if not self.cfg.limits.slack_guard:
            return base
        x = self._law_in
        return self.guard.limits(
            base,
            force,
            est.theta_x_rad,
            est.theta_y_rad,
            x.roll_rad,
            x.pitch_rad,
            state == State.DEGRADED,
            swing_trusted=state == State.ACTIVE,
        )

    def _refuse(self, cause: str, count: str) -> DriveCommand:
        """A product that is not finite: send the safe command, report it for the next tick."""
        self.counts[count] += 1
        self.outcome.refused = cause
        self.outcome.finished = None
        self._passive(State.FAULT, self.command)
        return self.command

    def _passive(self, state: State, cmd: DriveCommand) -> None:
        """Drive command in IDLE (disabled) and FAULT/SAFE (constant pretension torque)."""
        speeds = cmd.cable_speed_m_s
        speeds[0] = speeds[1] = speeds[2] = 0.0
        self.loop.reset_predictor()  # the drives run on this, not on the tension loop's command
        if state == State.IDLE:
            cmd.enable = False
            cmd.mode = DriveMode.VELOCITY
            return
        cmd.enable = True
        cmd.mode = DriveMode.TORQUE
        tau = self.rig.winch.drum_radius_m * self.cfg.limits.t_pre_n
        cmd.torque_n_m[0] = cmd.torque_n_m[1] = cmd.torque_n_m[2] = tau
        self.assist.reset()


def _finite_command(cmd: DriveCommand) -> bool:
    t, v = cmd.torque_n_m, cmd.cable_speed_m_s
    return all(math.isfinite(x) for x in (t[0], t[1], t[2], v[0], v[1], v[2]))
