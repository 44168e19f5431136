"""Typed, validated rig parameters (the ``kind: rig`` YAML files in ``config/``).

Each key is declared once, with its type, default, unit (in the name), allowed range and a one-line
description, as PX4 and ros2_control declare parameters. The objects are frozen: a reload builds
new ones. Angles are degrees in the files (the edge) and radians inside the code; the ``*_rad``
properties convert.

Every float must be finite (``allow_inf_nan=False``): ``.inf`` or ``.nan`` in a file is refused
here rather than overflowing in the simulator or the controller. ``load_rig`` also refuses what
``ppcdm run`` could not start with (:func:`run_problems`).
"""

from __future__ import annotations

import ipaddress
import keyword
import math
import os
from pathlib import Path
from typing import Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ppcdm_ctrl.model.config_loader import ConfigError, load_model, read_yaml
from ppcdm_ctrl.model.safe_yaml import short
from ppcdm_ctrl.model.tension_steps import predictor_problem

NO_NUL = r"^[^\x00]+$"  # a path or name handed to the OS: a NUL in it would raise there

# The anti-swing laws, by name: the one place the names are written. Each is the module
# ppcdm_ctrl.control.laws.<name> (the control layer, above this one, builds its table of laws
# from this list), with its gains in the section of the same name under ``controller``.
LawName = Literal["acat", "hold", "mpc", "pretension"]
LAW_NAMES: tuple[LawName, ...] = get_args(LawName)

UDP_MULTICAST_PORT = 43113  # python-can's default for its udp_multicast interface


class Section(BaseModel):
    """Base of every config section: unknown keys are errors, values are strictly typed and
    floats finite."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class CraneGeometry(Section):
    """The crane and its three anti-swing arms (docs/model.md, crane geometry; paper eqs. 15-17)."""

    base_height_m: float = Field(
        0.42, gt=0, le=50, description="L_base: crane base G to boom foot F"
    )
    boom_length_m: float = Field(1.2, gt=0, le=100, description="L_FE: boom foot F to boom tip E")
    slew_deg: float = Field(0.0, ge=-180, le=180, description="alpha: slewing angle at start")
    luff_deg: float = Field(60.0, ge=0, le=85, description="beta: luffing angle at start")
    arm1_length_m: float = Field(0.4, gt=0, le=20, description="L_I: arm I, hinged at the boom tip")
    arm1_angle_deg: float = Field(60.0, ge=0, le=180, description="delta_1: arm I below boom line")
    arm2_offset_m: float = Field(
        0.16, ge=0, le=20, description="L_FE2: arm II root along +x from F"
    )
    arm2_length_m: float = Field(0.5, gt=0, le=20, description="L_II: arm II length")
    arm2_angle_deg: float = Field(60.0, ge=0, le=180, description="delta_2: arm II from x_S axis")
    arm3_offset_m: float = Field(
        0.16, ge=0, le=20, description="L_FE3: arm III root along -x from F"
    )
    arm3_length_m: float = Field(0.5, gt=0, le=20, description="L_III: arm III length")
    arm3_angle_deg: float = Field(60.0, ge=0, le=180, description="delta_3: arm III from -x_S axis")

    @property
    def slew_rad(self) -> float:
        return math.radians(self.slew_deg)

    @property
    def luff_rad(self) -> float:
        return math.radians(self.luff_deg)


class LiftCable(Section):
    """The lifting cable (boom tip E to the payload) as the plant models it.

    ``rigid`` (the paper's model and the default): a rod of length H; a negative rod force (the
    rod pushing, where a rope would go slack) is reported as a slack event, not prevented.
    ``elastic``: a unilateral spring-damper of unstretched length H that goes slack (zero
    tension, payload in free flight) when |r| < H, and reports every slack event.
    """

    model: Literal["rigid", "elastic"] = Field("rigid", description="lifting-cable model")
    axial_stiffness_n: float = Field(
        1.0e6, gt=0, le=1e9, description="EA (elastic): k = EA / H; 1e6 N ~ a 4 mm steel rope"
    )
    damping_n_s_m: float = Field(200.0, ge=0, le=1e6, description="axial damping while taut")


class Payload(Section):
    """Hook and payload as one point mass on the lifting cable (rigid or elastic: lift_cable)."""

    mass_kg: float = Field(20.0, gt=0, le=1e6, description="m: hook + payload mass")
    hoist_length_m: float = Field(1.0, gt=0.05, le=200, description="H: boom tip to payload")
    air_damping_n_s_m: float = Field(0.0, ge=0, le=1e5, description="c_air: linear air drag")
    lift_cable: LiftCable = Field(default_factory=LiftCable, description="lifting-cable model")


class Cable(Section):
    """The anti-swing cables: unilateral elastic members, winch drum to hook over the arm tip."""

    axial_stiffness_n: float = Field(
        2.0e4, gt=0, le=1e9, description="EA: stiffness per unit strain (k = EA / free length)"
    )
    damping_n_s_m: float = Field(300.0, ge=0, le=1e6, description="axial damping while taut")
    initial_tension_n: float = Field(
        10.0, ge=0, le=1e5, description="tension the simulated winches start with"
    )


class Winch(Section):
    """One servo winch (all three are alike): drum, inertia, friction, motor limits, encoder."""

    drum_radius_m: float = Field(0.025, gt=0, le=2, description="r: cable pays out r per radian")
    inertia_kg_m2: float = Field(2.0e-3, gt=0, le=1e4, description="J: drum + motor, at the drum")
    viscous_friction_n_m_s: float = Field(2.0e-3, ge=0, le=1e4, description="b: viscous friction")
    coulomb_friction_n_m: float = Field(0.05, ge=0, le=1e4, description="Coulomb friction torque")
    torque_limit_n_m: float = Field(9.0, gt=0, le=1e6, description="|tau| the drive can give")
    speed_limit_rad_s: float = Field(80.0, gt=0, le=1e4, description="|omega| the drive allows")
    encoder_counts_per_rev: int = Field(4096, ge=4, le=2**24, description="encoder resolution")
    velocity_loop_bandwidth_rad_s: float = Field(
        300.0, gt=0, le=1e5, description="the drive's own speed loop (CSV mode): P bandwidth"
    )
    velocity_loop_integral_rad_s: float = Field(
        60.0, ge=0, le=1e5, description="the drive's speed loop: integral corner"
    )


class SensorSpec(Section):
    """Datasheet figures of one sensor channel (angles in degrees at this edge)."""

    # 1000 of any channel's unit (deg, N, m) is far beyond a real sensor and keeps the
    # simulated samples (truth + noise, then quantised) far from overflowing
    noise_std: float = Field(
        0.0, ge=0, le=1e3, description="white noise, 1 sigma, in the channel's unit"
    )
    resolution: float = Field(0.0, ge=0, le=1e3, description="quantisation step (0: none)")
    rate_hz: float = Field(200.0, gt=0, le=100000, description="sample rate")
    delay_s: float = Field(0.0, ge=0, le=1.0, description="transport delay to the controller")


class AngleSensorSpec(SensorSpec):
    """An angle channel (deg): noise and step at most 10 deg, the most the swing estimator
    accepts as measurement noise (``estimator.sigma_meas_deg``)."""

    noise_std: float = Field(0.0, ge=0, le=10, description="white noise, 1 sigma, deg")
    resolution: float = Field(0.0, ge=0, le=10, description="quantisation step, deg (0: none)")


def _angle_sensor() -> AngleSensorSpec:
    return AngleSensorSpec(noise_std=0.05, resolution=0.01, rate_hz=200.0, delay_s=0.002)


class LoadCellSpec(SensorSpec):
    """The four load cells (three anti-swing cables, the lifting cable) and their ranges."""

    range_n: float = Field(
        500.0, gt=0, le=1e7, description="anti-swing cells: a reading beyond +-this is implausible"
    )
    lift_range_n: float = Field(
        1000.0,
        gt=0,
        le=1e8,
        description="lifting-cable cell: a reading beyond +-this is implausible",
    )


def _load_cell() -> LoadCellSpec:
    return LoadCellSpec(noise_std=0.3, resolution=0.05, rate_hz=500.0, delay_s=0.001)


def _ship_motion() -> AngleSensorSpec:
    return AngleSensorSpec(noise_std=0.02, resolution=0.01, rate_hz=100.0, delay_s=0.005)


def _crane_encoder() -> SensorSpec:
    return SensorSpec(noise_std=0.0, resolution=0.0, rate_hz=200.0, delay_s=0.0)


class Sensors(Section):
    """The rig's sensors. Angle channels in degrees, load cells in newtons, hoist in metres."""

    swing_angle: AngleSensorSpec = Field(default_factory=_angle_sensor, description="2-axis, deg")
    load_cell: LoadCellSpec = Field(default_factory=_load_cell, description="4 load cells, N")
    ship_motion: AngleSensorSpec = Field(
        default_factory=_ship_motion, description="roll/pitch, deg"
    )
    crane_encoder: SensorSpec = Field(
        default_factory=_crane_encoder, description="hoist (m), slew and luff (deg)"
    )
    winch_encoder_rate_hz: float = Field(200.0, gt=0, le=100000, description="winch encoders")


class MassEstimator(Section):
    """Online payload mass from the vertical balance of the lifting-cable and anti-swing load
    cells, low-passed and bounded; frozen while the payload or deck accelerates."""

    enabled: bool = Field(True, description="use the estimate in the laws and limits")
    time_constant_s: float = Field(2.0, gt=0, le=600, description="low-pass time constant")
    min_fraction: float = Field(
        0.5, gt=0, le=1, description="lower bound of the estimate, x payload.mass_kg"
    )
    max_fraction: float = Field(
        2.0, ge=1, le=10, description="upper bound of the estimate, x payload.mass_kg"
    )
    max_accel_m_s2: float = Field(
        0.5,
        gt=0,
        le=100,
        description="not trusted while the hold point's vertical or the hoist's acceleration "
        "exceeds this",
    )
    max_rate_deg_s: float = Field(
        20.0, gt=0, le=1000, description="not trusted while a swing rate exceeds this"
    )


class Estimator(Section):
    """The swing-rate Kalman filter (per axis: angle and rate, white-noise acceleration) and the
    online payload-mass estimate (docs/control.md, online estimation)."""

    sigma_meas_deg: float = Field(
        0.06, gt=0, le=10, description="measurement noise, 1 sigma (datasheet noise + quantisation)"
    )
    q_accel_deg2_s3: float = Field(
        50.0, gt=0, le=1e8, description="process noise spectral density of the angle's accel."
    )
    gate_sigma: float = Field(5.0, ge=2, le=100, description="innovation gate (outlier rejection)")
    model: Literal["constant_velocity", "deck_pendulum"] = Field(
        "constant_velocity",
        description="process model: constant velocity, or the linearised pendulum driven by the "
        "measured deck motion and cable tensions",
    )
    pendulum_q_accel_deg2_s3: float = Field(
        2.0, gt=0, le=1e8, description="process noise spectral density with model deck_pendulum"
    )
    pendulum_disturbance_q_deg2_s5: float = Field(
        0.0,
        ge=0,
        le=1e12,
        description="deck_pendulum only: spectral density of a third filter state, an unknown "
        "angular acceleration (a push); 0: no such state",
    )
    mass: MassEstimator = Field(default_factory=MassEstimator)

    @model_validator(mode="after")
    def _disturbance_needs_pendulum(self) -> Estimator:
        if self.pendulum_disturbance_q_deg2_s5 > 0 and self.model != "deck_pendulum":
            raise ValueError(
                f"pendulum_disturbance_q_deg2_s5 {self.pendulum_disturbance_q_deg2_s5} needs "
                f"model deck_pendulum (got model {self.model}); set it to 0 otherwise"
            )
        return self


class Acat(Section):
    """The paper's ACAT law (eqs. 42-43): F_s = k m g |theta_dot|, opposing the swing rate."""

    k_x_s: float = Field(2.0, ge=0, le=100, description="anti-swing coefficient k_x")
    k_y_s: float = Field(2.0, ge=0, le=100, description="anti-swing coefficient k_y")


class Hold(Section):
    """Position hold: stiffness and damping on the payload's deck-relative displacement."""

    stiffness_n_m: float = Field(600.0, ge=0, le=1e6, description="K_p on the displacement")
    damping_n_s_m: float = Field(150.0, ge=0, le=1e6, description="K_d on its rate")
    feedforward: bool = Field(True, description="cancel deck tilt and acceleration")


LATENCY_TOL_TICKS = 1e-6  # controller.mpc.latency_s within this of a whole number of ticks


class Mpc(Section):
    """The predictive law: a QP over a short horizon of the linearised swing, every tick.

    The weights are Bryson scales: a deviation of one scale costs as much as any other, so
    a smaller scale is a heavier weight. Costs: deck-plane displacement and velocity of the
    payload from the hold point, tension away from the pretension, tension change per step.
    """

    max_tension_rate_n_s: float = Field(
        2000.0,
        gt=0,
        le=1e6,
        description="slew limit of every target tension while mpc runs (its plan assumes the "
        "tensions follow its steps); the other laws: controller.max_tension_rate_n_s",
    )
    step_s: float = Field(
        0.05,
        ge=0.005,
        le=0.5,
        description="prediction step at the horizon's start; the input is held over each step",
    )
    short_steps: int = Field(
        6, ge=1, le=40, description="steps of step_s at the start; the rest are long_step_s"
    )
    long_step_s: float = Field(
        0.1, ge=0.005, le=0.5, description="prediction step after the short ones (>= step_s)"
    )
    horizon_steps: int = Field(20, ge=2, le=40, description="prediction steps in the horizon")
    position_scale_m: float = Field(
        0.005, gt=0, le=10, description="Bryson scale of the displacement from the hold point"
    )
    velocity_scale_m_s: float = Field(
        0.05, gt=0, le=100, description="Bryson scale of the payload's deck-relative speed"
    )
    tension_scale_n: float = Field(
        300.0, gt=0, le=1e5, description="Bryson scale of a cable's tension above the pretension"
    )
    tension_step_scale_n: float = Field(
        200.0, gt=0, le=1e5, description="Bryson scale of a cable's tension change per step"
    )
    terminal_factor: float = Field(
        5.0, ge=1, le=1e3, description="weight of the last predicted state, x the stage weight"
    )
    tension_margin_n: float = Field(
        5.0,
        ge=0,
        le=1e4,
        description="the plan and the allocation's targets stay this far above t_min (the "
        "tension loop's ripple dips below them); t_min + this must not exceed t_pre",
    )
    lift_margin: float = Field(
        0.0, ge=0, lt=1, description="vertical pull stays below (1 - this) x the lift limit"
    )
    latency_s: float = Field(
        0.025,
        ge=0,
        le=0.2,
        description="the loop's latency the plan starts after: the measured state is predicted "
        "this far ahead (with the force in effect) before the QP (the swing estimate's lag "
        "behind the payload, 12-20 ms, plus the tension loop's behind its target, 5-10 ms); a "
        "whole number of ticks (1 / controller.rate_hz), refused otherwise when the law is mpc",
    )
    deck_prediction: Literal["taylor", "harmonic", "none"] = Field(
        "taylor",
        description="roll/pitch over the horizon: taylor (from the measured angle, rate and "
        "acceleration, the acceleration held), harmonic (the oscillation through them at each "
        "axis' frequency, estimated online; taylor until a window of data is in), none (the "
        "deck force held at this tick's)",
    )
    harmonic_window_s: float = Field(
        20.0,
        gt=0,
        le=600,
        description="time constant of the online estimate of roll's and pitch's frequencies "
        "(rms rate / rms angle)",
    )
    harmonic_min_period_s: float = Field(
        3.0, gt=0, le=1e3, description="the estimated periods are clipped to at least this"
    )
    harmonic_max_period_s: float = Field(
        25.0, gt=0, le=1e3, description="the estimated periods are clipped to at most this"
    )
    solver_time_limit_s: float = Field(
        2e-3,
        gt=0,
        le=0.05,
        description="QP solve budget in the tick; beyond it: hold's demand (counted)",
    )
    iteration_limit: int = Field(
        200,
        ge=1,
        le=100000,
        description="QP iterations allowed; beyond them: hold's demand (counted)",
    )

    @model_validator(mode="after")
    def _steps(self) -> Mpc:
        if self.harmonic_min_period_s > self.harmonic_max_period_s:
            raise ValueError(
                f"mpc: need harmonic_min_period_s <= harmonic_max_period_s, got "
                f"{self.harmonic_min_period_s} > {self.harmonic_max_period_s}"
            )
        if self.long_step_s < self.step_s:
            raise ValueError(
                f"mpc: need long_step_s >= step_s, got long_step_s {self.long_step_s} < "
                f"step_s {self.step_s}"
            )
        if self.short_steps > self.horizon_steps:
            raise ValueError(
                f"mpc: need short_steps <= horizon_steps, got short_steps {self.short_steps} > "
                f"horizon_steps {self.horizon_steps}"
            )
        return self

    @property
    def step_lengths_s(self) -> tuple[float, ...]:
        """Every prediction step's length, in order (short ones first)."""
        n, k = self.horizon_steps, self.short_steps
        return (self.step_s,) * k + (self.long_step_s,) * (n - k)

    def latency_ticks(self, rate_hz: float) -> int:
        """``latency_s`` in control ticks at *rate_hz*: it must be a whole number of them (the
        latency window is run tick by tick); refused, never rounded (2 ms at 200 Hz would
        otherwise be no compensation at all without a word).

        :raises ValueError: naming ``controller.mpc.latency_s``, its value and the tick.
        """
        n = self.latency_s * rate_hz
        if abs(n - round(n)) > LATENCY_TOL_TICKS:
            raise ValueError(
                f"controller.mpc.latency_s {self.latency_s} must be a whole number of control "
                f"ticks (1 / controller.rate_hz = {1.0 / rate_hz:g} s), e.g. "
                f"{round(n) / rate_hz:g} or {(round(n) + 1) / rate_hz:g} s"
            )
        return round(n)


class Limits(Section):
    """The limits the supervisor owns."""

    t_min_n: float = Field(10.0, gt=0, le=1e5, description="lowest tension of a taut cable")
    t_max_n: float = Field(300.0, gt=0, le=1e6, description="highest tension of any cable")
    lift_fraction: float = Field(
        0.85, gt=0, le=1, description="max vertical pull of the three cables, x payload weight"
    )
    t_pre_n: float = Field(15.0, gt=0, le=1e5, description="drive (pre)tension")
    pretension: Literal["balanced", "constant"] = Field("balanced", description="mode")
    max_cable_speed_m_s: float = Field(1.5, gt=0, le=20, description="winch speed command limit")
    max_cable_accel_m_s2: float = Field(
        30.0, gt=0, le=1000, description="winch speed command slew limit"
    )
    max_swing_deg: float = Field(30.0, gt=0, le=80, description="swing beyond this: HOLD")
    max_ship_angle_deg: float = Field(
        30.0, gt=0, le=90, description="roll or pitch beyond this: implausible ship data, HOLD"
    )
    max_ship_rate_deg_s: float = Field(
        30.0, gt=0, le=1000, description="roll or pitch rate beyond this: implausible, HOLD"
    )
    stale_after_s: float = Field(0.05, gt=0, le=5, description="a sensor older than this: stale")
    freeze_after_s: float = Field(
        0.5, gt=0, le=60, description="bit-identical angle samples this long: frozen sensor"
    )
    slack_margin_n: float = Field(
        2.0, ge=0, le=1e4, description="a measured tension below this is a slack cable: FAULT"
    )
    overload_margin_n: float = Field(
        30.0, ge=0, le=1e5, description="measured tension above t_max + this: FAULT"
    )
    headroom_n: float = Field(
        40.0, ge=0, le=1e5, description="targets stay this far below t_max (tracking overshoot)"
    )
    slack_guard: bool = Field(
        True,
        description="the slack guard: allocation limits tightened by fixed and model-based "
        "margins (pull_margin_n, the lifting-cable budget, floor_headroom_n; docs/control.md)",
    )
    floor_headroom_n: float = Field(
        4.0, ge=0, le=1e5, description="targets stay this far above t_min (tracking undershoot)"
    )
    pull_margin_n: float = Field(
        5.0,
        ge=0,
        le=1e5,
        description="the targets' vertical pull stays this far below lift_fraction x weight "
        "(tracking excess), so the true pull keeps the limit",
    )
    approach_s: float = Field(
        0.04,
        ge=0,
        le=10,
        description="acat (ACTIVE): a falling target nears the floor (t_min + floor_headroom), the "
        "targets' rising vertical pull nears the lift limit, no faster than (the distance "
        "left) / this + arrival_rate_n_s (the loop's overshoot); 0: off",
    )
    arrival_rate_n_s: float = Field(
        400.0,
        ge=0,
        le=1e6,
        description="acat (ACTIVE): ... plus this rate, so small moves near a bound stay as fast",
    )
    lift_floor_fraction: float = Field(
        0.10,
        ge=0,
        le=1,
        description="lifting-cable tension never below this x payload weight (DNV-RP-H103)",
    )
    lift_margin_fraction: float = Field(
        0.05,
        ge=0,
        le=1,
        description="the slack guard keeps the modelled lifting-cable tension at floor + this, "
        "x weight (tracking error, unmodelled dynamics), at a swing estimate of "
        "lift_margin_small_swing_deg or more",
    )
    lift_margin_small_fraction: float = Field(
        0.03,
        ge=0,
        le=1,
        description="... and floor + this below that swing, in ACTIVE only (HOLD, DEGRADED: "
        "the full margin), where the static model of the lifting cable errs less "
        "(sea-state-3: 0.03 keeps hold and mpc >= 16 % of weight; docs/control.md)",
    )
    lift_margin_small_swing_deg: float = Field(
        5.0,
        ge=0,
        le=80,
        description="swing estimate (magnitude, from the deck normal) below which "
        "lift_margin_small_fraction applies; 0: never",
    )

    @model_validator(mode="after")
    def _ordered(self) -> Limits:
        top = self.t_max_n - self.headroom_n
        if not self.t_min_n <= self.t_pre_n < top:
            raise ValueError(
                f"limits: need t_min_n <= t_pre_n < t_max_n - headroom_n, got t_min_n "
                f"{self.t_min_n}, t_pre_n {self.t_pre_n}, t_max_n - headroom_n {top}"
            )
        if not self.t_min_n + self.floor_headroom_n <= self.t_pre_n:
            raise ValueError(
                f"limits: need t_min_n + floor_headroom_n <= t_pre_n, got t_min_n "
                f"{self.t_min_n} + floor_headroom_n {self.floor_headroom_n} > t_pre_n "
                f"{self.t_pre_n}"
            )
        if not self.lift_margin_small_fraction <= self.lift_margin_fraction:
            raise ValueError(
                f"limits: need lift_margin_small_fraction <= lift_margin_fraction (the small-swing "
                f"margin is the smaller one), got {self.lift_margin_small_fraction} > "
                f"{self.lift_margin_fraction}"
            )
        if not self.lift_floor_fraction + self.lift_margin_fraction < 1.0:
            raise ValueError(
                f"limits: need lift_floor_fraction + lift_margin_fraction < 1 (the slack "
                f"guard's lifting-cable goal below the payload's weight), got "
                f"{self.lift_floor_fraction} + {self.lift_margin_fraction}"
            )
        return self


class TensionLoop(Section):
    """The controller's tension loop on the load cells, around the drives.

    ``torque`` (default): the drives run cyclic synchronous torque; the motor torque is the
    target tension times the drum radius, plus friction and inertia feed-forward from the cable
    length rates of eqs. 27-32 (corrected), plus a PI correction on the load cells, plus
    (``predictive``) a model-based lead for the drum's inertia and friction and the cable's
    stiffness and damping, observed from the load cells. ``velocity``:
    the drives run cyclic synchronous velocity; the speed is the length-rate feed-forward plus an
    admittance on the tension error (needs a soft cable, the rig's is stiff: docs/architecture.md).
    """

    mode: Literal["torque", "velocity"] = Field("torque", description="drive mode in ACTIVE")
    proportional: float = Field(0.0, ge=0, le=10, description="torque mode: P on tension error")
    integral_per_s: float = Field(5.0, ge=0, le=1000, description="torque mode: I gain")
    integral_limit_n: float = Field(30.0, ge=0, le=1e4, description="torque mode: I clamp")
    inertia_feedforward: bool = Field(
        False,
        description="torque mode: m_eq L'' feed-forward (off: L'' from the estimated geometry "
        "added more error than it removed, with the predictor; docs/control.md)",
    )
    friction_feedforward: bool = Field(True, description="torque mode: friction feed-forward")
    friction_speed_width_m_s: float = Field(
        0.05,
        gt=0,
        le=1.0,
        description="torque mode: cable speed over which the friction feed-forward's and the "
        "predictor's Coulomb term turns (tanh width). The speed is the estimated length rate, "
        "too noisy (some 0.01 m/s) for the drum's own width: a sign taken there was wrong on a "
        "quarter of the ticks near the floor (docs/control.md). With predictive: at least "
        "winch.drum_radius_m x 0.05 rad/s",
    )
    gain_m_s_per_n: float = Field(
        1.5e-3, gt=0, le=1, description="velocity mode: extra pay-out speed per N of excess"
    )
    feedforward: bool = Field(True, description="use the cable length rates (both modes)")
    predictive: bool = Field(
        True,
        description="torque mode: model-based correction for the drum inertia and the cable's "
        "stiffness and damping (the torque that brings the tension to the target within the "
        "tick; docs/control.md); a cable model too stiff or damped to step within a period "
        "(cable.axial_stiffness_n, cable.damping_n_s_m, winch.inertia_kg_m2) is refused",
    )
    observer_gain: float = Field(
        0.2, ge=0, le=1, description="torque mode, predictive: load-cell correction per tick"
    )
    observer_rate_gain: float = Field(
        0.05,
        ge=0,
        le=1,
        description="torque mode, predictive: stretch-rate correction per tick, x innovation "
        "/ cable damping (none when cable.damping_n_s_m is 0)",
    )


class Assist(Section):
    """Tension assist: lift the payload with the cables so the lifting cable stays <= weight."""

    enabled: bool = Field(True, description="on or off")
    target_fraction: float = Field(
        0.98, gt=0, le=1.5, description="lifting-cable tension goal, x payload weight"
    )
    gain_per_s: float = Field(5.0, ge=0, le=1000, description="integral gain of the assist")


DriveLoss = Literal["safe", "degraded"]


class SupervisorSettings(Section):
    """What the supervisor does on events that are a choice, not a limit."""

    on_drive_loss: DriveLoss = Field(
        "safe",
        description=(
            "one drive faults (its brake holds its cable): safe = SAFE on all drives; "
            "degraded = the other two cables keep damping (DEGRADED, latched)"
        ),
    )


class Controller(Section):
    """The ACAT controller: loop rate, estimator, laws, limits and loops."""

    rate_hz: float = Field(200.0, ge=10, le=2000, description="control loop rate")
    law: LawName = Field(
        "hold", description="anti-swing law in ACTIVE (acat, hold, mpc or pretension)"
    )
    pretension_ramp_s: float = Field(0.1, gt=0, le=60, description="IDLE -> ACTIVE ramp time")
    engage_ramp_s: float = Field(
        0.1, ge=0, le=60, description="the law's demand fades in over this on entering ACTIVE"
    )
    max_tension_rate_n_s: float = Field(
        2000.0, gt=0, le=1e6, description="slew limit of every target tension (mpc: its own)"
    )
    stop_ramp_s: float = Field(1.0, gt=0, le=60, description="ramp down to pretension on stop")
    estimator: Estimator = Field(default_factory=Estimator)
    acat: Acat = Field(default_factory=Acat)
    hold: Hold = Field(default_factory=Hold)
    mpc: Mpc = Field(default_factory=Mpc)
    limits: Limits = Field(default_factory=Limits)
    tension_loop: TensionLoop = Field(default_factory=TensionLoop)
    assist: Assist = Field(default_factory=Assist)
    supervisor: SupervisorSettings = Field(default_factory=SupervisorSettings)

    @model_validator(mode="after")
    def _mpc_floor(self) -> Controller:
        # mpc's allocation floor is t_min + tension_margin_n and must stay within the
        # pretension; checked for every law (a run may pick mpc with --controller) and here, in
        # the schema, so that check-config and a reload (tension_margin_n is reloadable) refuse
        # it instead of the controller raising in the tick
        lim = self.limits
        if lim.t_min_n + self.mpc.tension_margin_n > lim.t_pre_n:
            raise ValueError(
                f"need limits.t_min_n + mpc.tension_margin_n <= limits.t_pre_n (mpc's "
                f"allocation floor within the pretension), got {lim.t_min_n} + "
                f"{self.mpc.tension_margin_n} > {lim.t_pre_n}"
            )
        if self.law == "mpc":  # another law at another rate need not match mpc's default
            self.mpc.latency_ticks(self.rate_hz)
        return self


def host_local_group(text: str) -> str:
    """*text* if it is an IPv6 multicast group of interface-local scope (``ff01::/16``,
    ``ff11::/16``, ...): the kernel never sends such a datagram, nor a membership report, off the
    host, so a ``udp_multicast`` bus on it stays between this host's processes.

    :raises ValueError: any other text, saying what is allowed.
    """
    try:
        group = ipaddress.IPv6Address(text)
    except ValueError:
        group = None
    if group is None or not group.is_multicast or (int(group) >> 112) & 0xF != 1:
        raise ValueError(
            f"{text!r} is not an IPv6 multicast group of interface-local scope (ff11::/16, "
            f"e.g. ff11::7070:6364): udp_multicast frames must stay on this host"
        )
    return text


#: the keys of python-can's ``can.Bus(...)`` that ``hal.bus`` sets itself (or that would change
#: what the master relies on): an ``options`` entry may not name them
RESERVED_BUS_OPTIONS = (
    "interface",
    "channel",
    "bitrate",
    "bustype",  # python-can's old name of ``interface``
    "receive_own_messages",  # the master needs its own frames back (CAN log, other-master check)
    "ignore_config",
    "config_context",
    "context",
)
BusOptionValue = str | int | float | bool


def python_can_interfaces() -> list[str]:
    """The interface names this python-can knows (its built-in ones and installed plug-ins).

    python-can is imported here, when a file names an interface, not with this module: the
    offline tools validate rigs without loading a CAN stack.
    """
    import can

    return sorted(can.VALID_INTERFACES)


class BusSettings(Section):
    """The CAN bus: python-can's own arguments (``can.Bus(interface=, channel=, bitrate=,
    **options)``). ``virtual`` is one process; ``udp_multicast`` carries CAN frames in UDP
    datagrams on an interface-local IPv6 group across processes on one host (no kernel CAN);
    ``socketcan`` (can0) and the vendor adapters (pcan, kvaser, ixxat, vector, gs_usb, slcan, ...)
    are the rig's. python-can's own configuration files and ``CAN_*`` environment variables are
    not read: this section is the whole bus configuration."""

    interface: str = Field(
        "virtual",
        min_length=1,
        description="python-can interface name (any of can.VALID_INTERFACES)",
    )
    channel: str = Field(
        "ppcdm",
        min_length=1,
        pattern=NO_NUL,
        description="e.g. can0, PCAN_USBBUS1, 0 (kvaser), a name (virtual), ff11::1 (udp_mcast)",
    )
    bitrate: int = Field(
        1_000_000,
        ge=10_000,
        le=1_000_000,
        description="bit/s (socketcan: set by the OS, see docs/install.md; checked at start)",
    )
    port: int = Field(
        UDP_MULTICAST_PORT,
        ge=0,
        le=65535,
        description="udp_multicast: UDP port; 0 = a free port per run (with a plant section)",
    )
    options: dict[str, BusOptionValue] = Field(
        default_factory=dict,
        description="further keyword arguments of the python-can interface (scalars), e.g. "
        "{fd: true, data_bitrate: 2000000} or {serial: 12345}",
    )

    @field_validator("interface")
    @classmethod
    def _known_interface(cls, value: str) -> str:
        known = python_can_interfaces()
        if value not in known:
            raise ValueError(
                f"value {short(value)} is not an interface python-can knows; use one of "
                f"{', '.join(known)}"
            )
        return value

    @field_validator("options", mode="before")
    @classmethod
    def _scalar_options(cls, value: object) -> object:
        if not isinstance(value, dict):
            raise ValueError(
                f"value {short(value)} is not allowed: a mapping of option names to scalars "
                "(text, number, true/false), e.g. {fd: true}"
            )
        for key, item in value.items():
            if not isinstance(key, str) or not key.isidentifier() or keyword.iskeyword(key):
                raise ValueError(
                    f"key {short(key)} is not allowed: an option name is a Python identifier "
                    "(a keyword argument of the python-can interface)"
                )
            if key in RESERVED_BUS_OPTIONS:
                raise ValueError(
                    f"key {short(key)} is not allowed: hal.bus sets it itself (reserved: "
                    f"{', '.join(RESERVED_BUS_OPTIONS)}); give interface, channel and bitrate "
                    "as hal.bus keys"
                )
            finite = not isinstance(item, float) or math.isfinite(item)
            if not isinstance(item, str | int | float | bool) or not finite:
                raise ValueError(
                    f"key {short(key)}: value {short(item)} is not allowed: an option's value is "
                    "a scalar (text, finite number, true/false), not a list, mapping or null"
                )
        return value

    @model_validator(mode="after")
    def _per_interface(self) -> BusSettings:
        if self.interface == "udp_multicast":
            host_local_group(self.channel)
            if self.options:
                raise ValueError(
                    f"options: {sorted(self.options)} not allowed with udp_multicast: "
                    "its group, port (hal.bus.port) and hop limit (1: this host only) are fixed"
                )
        elif self.port != UDP_MULTICAST_PORT:
            raise ValueError(
                f"port: value {self.port} is for udp_multicast only (interface "
                f"{short(self.interface)}); an interface's own port goes in hal.bus.options, "
                "e.g. {port: 29536} for socketcand"
            )
        return self


class HalSettings(Section):
    """Which HAL backend the controller talks through."""

    backend: Literal["sim-direct", "can"] = Field("sim-direct", description="registry name")
    bus: BusSettings = Field(default_factory=BusSettings)
    bus_file: str | None = Field(
        None,
        min_length=1,
        pattern=NO_NUL,
        description="the rig's CANopen nodes (kind: bus), relative to this file; none: the "
        "shipped config/bus/scale_rig.yaml",
    )
    node_timeout_s: float = Field(2.0, gt=0, le=60, description="configure: wait for nodes")
    heartbeat_timeout_s: float = Field(
        0.35,
        ge=0.25,
        le=2.0,
        description="a drive silent this long is lost (it beats every 100 ms: 2.5 to 20 beats)",
    )


class RealtimeSettings(Section):
    """Real-time set-up of the daemon's process (each step optional, its outcome logged)."""

    enabled: bool = Field(True, description="try SCHED_FIFO, mlockall, timer slack, gc freeze")
    priority: int = Field(80, ge=1, le=99, description="SCHED_FIFO priority")
    cpu: int | None = Field(None, ge=0, le=1023, description="pin the process to this CPU")


class DaemonSettings(Section):
    """The rig daemon (``ppcdm run``): recording, status/command socket, arming, state
    directory, real-time set-up."""

    record_dir: str = Field(
        "recordings", min_length=1, pattern=NO_NUL, description="where recordings go"
    )
    record: bool = Field(True, description="record every tick (Arrow IPC stream)")
    can_log: bool = Field(True, description="log the raw CAN traffic (candump .log format)")
    rotate_mb: float = Field(64.0, gt=0, le=1e5, description="rotate a recording at this size")
    rotate_s: float = Field(3600.0, gt=0, le=1e6, description="rotate a recording at this age")
    status_socket: str = Field(
        "ppcdm-status.sock",
        min_length=1,
        pattern=NO_NUL,
        description="unix socket for `ppcdm status`",
    )
    status_group: str | None = Field(
        None, min_length=1, description="group allowed to read the status (none: any user)"
    )
    operator_group: str | None = Field(
        None,
        min_length=1,
        description="group allowed to arm, stop, reset and reload (root and the service user "
        "always may)",
    )
    autostart: bool = Field(
        False, description="arm at start (never with a latched fault); off: wait for `ppcdm arm`"
    )
    state_dir: str | None = Field(
        None,
        min_length=1,
        description="fault latch, run marker and instance lock (none: the record_dir)",
    )
    realtime: RealtimeSettings = Field(default_factory=RealtimeSettings)
    duration_s: float | None = Field(
        None, gt=0, le=1e7, description="stop safely after this long (demo runs); none: forever"
    )
    stream_hz: float = Field(
        25.0,
        gt=0,
        le=100,
        description="rows a second sent to live-stream subscribers (`ppcdm view`); every "
        "event is sent as it happens",
    )


class PlantSettings(Section):
    """The emulated rig beside the daemon (demo and tests only; absent on the rig): in the
    daemon's process on a ``virtual`` bus, or a ``ppcdm plant`` child process on a
    ``udp_multicast`` bus."""

    scenario: str = Field(
        "table4-5deg", min_length=1, pattern=NO_NUL, description="scenario name or path"
    )


class ShipMount(Section):
    """Where the crane stands on its ship: the lever of the deck's rotation at the crane.

    The controller's deck feed-forward (``hold``) and its cable model need the crane base G's
    height above the ship's sway (roll/pitch) axis: at sea-state 3 with the full ship's 8.28 m
    the lever's part of the deck-plane demand is ~10 N of ~55 N. On a motion platform whose
    rotation axis is at the crane base, 0.
    """

    base_above_sway_axis_m: float = Field(
        0.0, ge=0, le=100, description="r_RG z: crane base G above the ship's sway axis"
    )


class Rig(Section):
    """One rig: the crane, payload, cables, winches and sensors (``kind: rig``)."""

    kind: Literal["rig"] = "rig"
    name: str = Field("rig", min_length=1, description="label for reports")
    gravity_m_s2: float = Field(9.81, gt=0, le=30, description="g")
    crane: CraneGeometry = Field(default_factory=CraneGeometry)
    ship: ShipMount = Field(default_factory=ShipMount, description="the crane on its ship")
    payload: Payload = Field(default_factory=Payload)
    cable: Cable = Field(default_factory=Cable)
    winch: Winch = Field(default_factory=Winch)
    sensors: Sensors = Field(default_factory=Sensors)
    controller: Controller = Field(default_factory=Controller)
    hal: HalSettings = Field(default_factory=HalSettings)
    daemon: DaemonSettings = Field(default_factory=DaemonSettings)
    plant: PlantSettings | None = Field(None, description="emulated rig beside the daemon (demo)")

    @model_validator(mode="after")
    def _port_per_run(self) -> Rig:
        b = self.hal.bus
        if b.interface == "udp_multicast" and b.port == 0 and self.plant is None:
            raise ValueError(
                "hal.bus.port: 0 (a free port per run) needs a 'plant' section, which starts the "
                "plant on it; without one, give the port the plant listens on (e.g. 43113)"
            )
        return self

    @property
    def weight_n(self) -> float:
        return self.payload.mass_kg * self.gravity_m_s2

    def on_ship(self, base_above_sway_axis_m: float) -> Rig:
        """This rig with its crane base *base_above_sway_axis_m* above the ship's sway axis
        (a simulation installs the rig where its scenario puts the crane)."""
        ship = self.ship.model_copy(update={"base_above_sway_axis_m": base_above_sway_axis_m})
        return self.model_copy(update={"ship": ShipMount.model_validate(ship.model_dump())})

    @model_validator(mode="after")
    def _tension_model_steppable(self) -> Rig:
        problem = predictor_problem(self.controller, self.winch, self.cable)
        if problem:
            raise ValueError(problem)
        return self

    @model_validator(mode="after")
    def _load_cells_cover_the_limits(self) -> Rig:
        cell, lim = self.sensors.load_cell, self.controller.limits
        top = lim.t_max_n + lim.overload_margin_n
        if not cell.range_n >= top:
            raise ValueError(
                f"sensors.load_cell.range_n {cell.range_n} must be >= controller.limits.t_max_n + "
                f"overload_margin_n ({top}): an overload must read as one, not as a broken cell"
            )
        if not cell.lift_range_n >= self.weight_n:
            raise ValueError(
                f"sensors.load_cell.lift_range_n {cell.lift_range_n} must be >= the payload "
                f"weight ({self.weight_n:g} N) the lifting cable carries"
            )
        return self


def field_range(section: type[BaseModel], key: str) -> tuple[float, float]:
    """The [low, high] the schema allows for *key* of *section* (its ge/gt and le/lt bounds).

    For judging live readings against the ranges the config already declares (the crane's slew
    and luff, the hoist length), so those ranges are written once.
    """
    low, high = -math.inf, math.inf
    for m in section.model_fields[key].metadata:
        for attr in ("ge", "gt"):
            if getattr(m, attr, None) is not None:
                low = float(getattr(m, attr))
        for attr in ("le", "lt"):
            if getattr(m, attr, None) is not None:
                high = float(getattr(m, attr))
    return low, high


SUPERVISED_SENSORS = ("swing_angle", "load_cell", "ship_motion", "crane_encoder")
MAX_UNIX_SOCKET_PATH_BYTES = 107  # sockaddr_un.sun_path is 108 bytes with its NUL
MAX_IFNAME_BYTES = 15  # IFNAMSIZ is 16 with its NUL


def run_problems(rig: Rig) -> list[str]:
    """What in *rig* would keep ``ppcdm run`` from starting, one line per problem naming the key.

    A rig file is validated for the daemon: ``load_rig`` refuses these. The offline tools
    (``ppcdm sim``, sweeps) build their own backend and may use a ``Rig`` that fails here.
    """
    out: list[str] = []
    hal = rig.hal
    if rig.plant is None and hal.backend == "sim-direct":
        out.append(
            "hal.backend: value 'sim-direct' needs a plant section (plant.scenario: the emulated "
            "rig the daemon runs in its own process); the rig's drives need 'can'"
        )
    elif rig.plant is None and hal.bus.interface == "virtual":
        out.append(
            "hal.bus.interface: value 'virtual' reaches only this process, and without a plant "
            "section nothing in it answers; the rig's bus is its adapter's (socketcan on can0, "
            "pcan, kvaser, ...)"
        )
    channel = os.fsencode(hal.bus.channel)
    if (
        hal.backend == "can"
        and hal.bus.interface == "socketcan"
        and len(channel) > MAX_IFNAME_BYTES
    ):
        out.append(
            f"hal.bus.channel: value {short(hal.bus.channel)} is not allowed: a network "
            f"interface name has at most {MAX_IFNAME_BYTES} bytes"
        )
    sock = os.fsencode(rig.daemon.status_socket)
    if len(sock) > MAX_UNIX_SOCKET_PATH_BYTES:
        out.append(
            f"daemon.status_socket: value {short(rig.daemon.status_socket)} is not allowed: "
            f"{len(sock)} bytes, a unix socket path has at most {MAX_UNIX_SOCKET_PATH_BYTES}"
        )
    stale = rig.controller.limits.stale_after_s
    for name in SUPERVISED_SENSORS:
        spec: SensorSpec = getattr(rig.sensors, name)
        oldest = 1.0 / spec.rate_hz + spec.delay_s
        if not oldest < stale:
            out.append(
                f"sensors.{name}: a sample every {1.0 / spec.rate_hz:g} s (rate_hz) arriving "
                f"{spec.delay_s:g} s late (delay_s) is older than controller.limits."
                f"stale_after_s ({stale:g} s) before the next: the supervisor would stop at once"
            )
    return out


def load_rig(path: str | Path) -> Rig:
    """Load and validate a rig file for the daemon: the schema, then :func:`run_problems`.

    A ``kind: overlay`` file (a base rig with a few keys changed, see ``ppcdm_ctrl.model.overlay``)
    is accepted too and validated merged. A relative ``hal.bus_file`` is made absolute,
    relative to *path*.

    :raises ConfigError: on any problem, naming file, key path and value.
    """
    data = read_yaml(path)
    kind = data.get("kind", "rig")
    if kind == "overlay":
        from ppcdm_ctrl.model.overlay import resolve_overlay

        rig = load_model(Rig, path, resolve_overlay(path, data))
    elif kind != "rig":
        raise ConfigError(
            path, [f"kind: value {short(kind)} is not allowed: a rig file needs 'rig' or 'overlay'"]
        )
    else:
        rig = load_model(Rig, path, data)
    problems = run_problems(rig)
    if problems:
        raise ConfigError(path, problems)
    return _bus_file_resolved(rig, path)


def _bus_file_resolved(rig: Rig, path: str | Path) -> Rig:
    """*rig* with ``hal.bus_file`` made absolute (it is relative to the rig file), so whoever
    builds the backend from the ``Rig`` alone finds the same file."""
    bus_file = rig.hal.bus_file
    if bus_file is None or Path(bus_file).is_absolute():
        return rig
    absolute = str(Path(path).resolve().parent / bus_file)
    hal = rig.hal.model_copy(update={"bus_file": absolute})
    return rig.model_copy(update={"hal": hal})
