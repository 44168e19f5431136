"""Typed, validated rig parameters (the ``kind: rig`` YAML files in ``config/``).

Each key is declared once, with its type, default, unit (in the name), allowed range and a one-line
description, as PX4 and ros2_control declare parameters. The objects are frozen: a reload builds
new ones. Angles are degrees in the files (the edge) and radians inside the code; the ``*_rad``
properties convert.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ppcdm_ctrl.config_loader import ConfigError, load_model, read_yaml


class Section(BaseModel):
    """Base of every config section: unknown keys are errors and values are strictly typed."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class CraneGeometry(Section):
    """The crane and its three anti-swing arms (MODEL.md §3, paper eqs. 15-17)."""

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


class Payload(Section):
    """Hook and payload as one point mass on a rigid lifting cable."""

    mass_kg: float = Field(20.0, gt=0, le=1e6, description="m: hook + payload mass")
    hoist_length_m: float = Field(1.0, gt=0.05, le=200, description="H: boom tip to payload")
    air_damping_n_s_m: float = Field(0.0, ge=0, le=1e5, description="c_air: linear air drag")


class Cable(Section):
    """The anti-swing cables: unilateral elastic members, winch drum to hook over the arm tip."""

    axial_stiffness_n: float = Field(
        2.0e4, gt=0, le=1e9, description="EA: stiffness per unit strain (k = EA / free length)"
    )
    damping_n_s_m: float = Field(40.0, ge=0, le=1e6, description="axial damping while taut")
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


class SensorSpec(Section):
    """Datasheet figures of one sensor channel (angles in degrees at this edge)."""

    noise_std: float = Field(0.0, ge=0, description="white noise, 1 sigma, in the channel's unit")
    resolution: float = Field(0.0, ge=0, description="quantisation step (0: none)")
    rate_hz: float = Field(200.0, gt=0, le=100000, description="sample rate")
    delay_s: float = Field(0.0, ge=0, le=1.0, description="transport delay to the controller")


def _angle_sensor() -> SensorSpec:
    return SensorSpec(noise_std=0.05, resolution=0.01, rate_hz=200.0, delay_s=0.002)


def _load_cell() -> SensorSpec:
    return SensorSpec(noise_std=0.3, resolution=0.05, rate_hz=500.0, delay_s=0.001)


def _ship_motion() -> SensorSpec:
    return SensorSpec(noise_std=0.02, resolution=0.01, rate_hz=100.0, delay_s=0.005)


def _crane_encoder() -> SensorSpec:
    return SensorSpec(noise_std=0.0, resolution=0.0, rate_hz=200.0, delay_s=0.0)


class Sensors(Section):
    """The rig's sensors. Angle channels in degrees, load cells in newtons, hoist in metres."""

    swing_angle: SensorSpec = Field(default_factory=_angle_sensor, description="2-axis, deg")
    load_cell: SensorSpec = Field(default_factory=_load_cell, description="4 load cells, N")
    ship_motion: SensorSpec = Field(default_factory=_ship_motion, description="roll/pitch, deg")
    crane_encoder: SensorSpec = Field(
        default_factory=_crane_encoder, description="hoist (m), slew and luff (deg)"
    )
    winch_encoder_rate_hz: float = Field(1000.0, gt=0, le=100000, description="winch encoders")


class Rig(Section):
    """One rig: the crane, payload, cables, winches and sensors (``kind: rig``)."""

    kind: Literal["rig"] = "rig"
    name: str = Field("rig", min_length=1, description="label for reports")
    gravity_m_s2: float = Field(9.81, gt=0, le=30, description="g")
    crane: CraneGeometry = Field(default_factory=CraneGeometry)
    payload: Payload = Field(default_factory=Payload)
    cable: Cable = Field(default_factory=Cable)
    winch: Winch = Field(default_factory=Winch)
    sensors: Sensors = Field(default_factory=Sensors)

    @property
    def weight_n(self) -> float:
        return self.payload.mass_kg * self.gravity_m_s2


def load_rig(path: str | Path) -> Rig:
    """Load and validate a rig file.

    :raises ConfigError: on any problem, naming file, key path and value.
    """
    data = read_yaml(path)
    kind = data.get("kind", "rig")
    if kind != "rig":
        raise ConfigError(path, [f"kind: value {kind!r} is not allowed: a rig file needs 'rig'"])
    return load_model(Rig, path, data)
