"""Typed, validated scenarios (the ``kind: scenario`` YAML files in ``config/scenarios/``).

A scenario says what the world does to the rig: ship motion, crane operations, an external push,
the payload's initial swing, sensor faults, and how long and how finely to simulate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from ppcdm_ctrl.model.config_loader import ConfigError, load_model, read_yaml
from ppcdm_ctrl.model.params import Section
from ppcdm_ctrl.model.shipped import config_dir


class StillShipSpec(Section):
    """A ship that does not move (the push and free-swing cases)."""

    model: Literal["still"] = "still"


class RegularShipSpec(Section):
    """Prescribed compound roll and pitch (paper Table 4; docs/model.md, the motion platform)."""

    model: Literal["regular"] = "regular"
    amplitude_deg: float = Field(5.0, ge=0, le=30, description="A: roll and pitch amplitude")
    period_s: float = Field(5.0, gt=0.2, le=120, description="T: period of both")
    pitch_phase_deg: float = Field(0.0, ge=-360, le=360, description="phase of pitch after roll")
    ramp_s: float = Field(0.0, ge=0, le=600, description="smooth start-up ramp (0: none)")
    roll: bool = Field(True, description="apply the roll component")
    pitch: bool = Field(True, description="apply the pitch component")


class ShipTranslation(Section):
    """Surge, sway and heave from RAOs (``dof: six_dof``; sim_plant/ship_translation.py)."""

    heave_period_s: float = Field(6.0, gt=1, le=60, description="heave natural period")
    heave_damping: float = Field(0.2, ge=0, le=2, description="heave damping ratio")
    beam_m: float = Field(16.0, gt=0, le=200, description="ship beam (B) for the beam-sea RAOs")
    length_m: float = Field(109.0, gt=0, le=500, description="ship length (L, Table 2)")


DOF_DESCRIPTION = (
    "roll_pitch: the paper's ship, turning about a fixed sway centre (the default); "
    "six_dof: that ship also surging, swaying and heaving (yaw not modelled)"
)


START_DESCRIPTION = (
    "rest: upright and still at t = 0 (a roll transient of ~17 s); "
    "steady: on the waves' steady-state motion from t = 0"
)


class WaveShipSpec(Section):
    """The ship of Table 2 driven by ITTC irregular waves of Table 1 (docs/model.md, ship motion).

    Without ``peak_period_s`` (the default) this is the paper's sea: the ITTC one-parameter
    spectrum of height h on the Table 1 frequency grid of ``sea_state``.

    With ``peak_period_s`` = Tp the ship is driven by the ITTC two-parameter spectrum
    S(ω) = (5/16) Hs² ω_p⁴/ω⁵ exp(−5/4 (ω_p/ω)⁴), ω_p = 2π/Tp, with Hs = ``significant_height_m``
    (default: the sea state's h). The Table 1 grid is not used then, because its band is tied
    to the one-parameter peak and misses much of the energy for most Tp (e.g. no Table 1 row
    reaches 3 ω_p for Tp = 5 s). The grid spans [0.6 ω_p, 4 ω_p] (99.5 % of m₀); ``sea_state``
    sets its resolution: the row's Δω, or finer so that it has at least the row's number of
    components (`waves.sea_state_grid`). So every Tp in the field's range (2 to 30 s) is
    accepted with any sea_state, and the grid is the same for every Hs at a given Tp.
    """

    model: Literal["waves"] = "waves"
    sea_state: int = Field(
        2, ge=1, le=3, description="Table 1 row: frequency grid (resolution with Tp) and h"
    )
    significant_height_m: float | None = Field(
        None, gt=0, le=20, description="h or Hs; default: the sea state's h (docs/model.md)"
    )
    peak_period_s: float | None = Field(
        None,
        ge=2.0,
        le=30.0,
        description="Tp: use the ITTC two-parameter spectrum (default: one-parameter, h only)",
    )
    pitch_model: Literal["ship", "roll"] = Field("ship", description="pitch equation")
    start: Literal["rest", "steady"] = Field("rest", description=START_DESCRIPTION)
    dof: Literal["roll_pitch", "six_dof"] = Field("roll_pitch", description=DOF_DESCRIPTION)
    translation: ShipTranslation = Field(
        default_factory=ShipTranslation, description="RAO parameters (six_dof only)"
    )


class RegularWaveShipSpec(Section):
    """The same ship driven by one regular wave (the paper's control group 1)."""

    model: Literal["regular-waves"] = "regular-waves"
    slope_amplitude_deg: float = Field(2.0, gt=0, le=30, description="wave slope amplitude")
    wave_period_s: float = Field(12.5, gt=0.5, le=60, description="wave period")
    pitch_model: Literal["ship", "roll"] = Field("ship", description="pitch equation")
    start: Literal["rest", "steady"] = Field("rest", description=START_DESCRIPTION)
    dof: Literal["roll_pitch", "six_dof"] = Field("roll_pitch", description=DOF_DESCRIPTION)
    translation: ShipTranslation = Field(
        default_factory=ShipTranslation, description="RAO parameters (six_dof only)"
    )


ShipSpec = Annotated[
    StillShipSpec | RegularShipSpec | WaveShipSpec | RegularWaveShipSpec,
    Field(discriminator="model"),
]


class JointMove(Section):
    """One smooth (cycloidal) move of a crane joint: zero speed and acceleration at both ends."""

    start_s: float = Field(ge=0, description="when the move starts")
    duration_s: float = Field(gt=0.05, le=3600, description="how long it takes")
    delta: float = Field(description="change: metres for hoist, degrees for slew and luff")


class CraneMotion(Section):
    """Crane operations while the ship moves (the paper keeps the crane still; the rig must not)."""

    hoist: list[JointMove] = Field(default_factory=list, description="H changes, m (+: lower)")
    slew: list[JointMove] = Field(default_factory=list, description="alpha changes, deg")
    luff: list[JointMove] = Field(default_factory=list, description="beta changes, deg")


class Push(Section):
    """A half-sine force pulse on the payload, in ship axes (the paper's Fig. 25)."""

    start_s: float = Field(6.0, ge=0, description="pulse start")
    duration_s: float = Field(0.3, gt=0, le=60, description="pulse length")
    force_x_n: float = Field(0.0, ge=-1e5, le=1e5, description="peak force along x_S")
    force_y_n: float = Field(140.0, ge=-1e5, le=1e5, description="peak force along y_S")


class InitialSwing(Section):
    """The payload's initial swing relative to the deck (eq. 14 angles), at rest."""

    theta_x_deg: float = Field(0.0, ge=-60, le=60)
    theta_y_deg: float = Field(0.0, ge=-60, le=60)


SensorName = Literal["swing_angle", "load_cell", "ship_motion", "crane_encoder", "winch_encoder"]


class Fault(Section):
    """A sensor fault on demand: it drops out (no new samples), freezes, or spikes."""

    sensor: SensorName
    kind: Literal["dropout", "freeze", "spike"]
    start_s: float = Field(ge=0)
    duration_s: float = Field(0.0, ge=0, le=1e5, description="0 for a spike: one sample")
    magnitude: float = Field(0.0, description="spike size in the channel's unit (deg, N, m)")


# Channels of each sensor, in the order the plant offers them (sim_plant/plant.py).
SENSOR_CHANNELS: dict[str, tuple[str, ...]] = {
    "swing_angle": ("theta_x", "theta_y"),
    "load_cell": ("cable_1", "cable_2", "cable_3", "lift"),
    "ship_motion": ("roll", "pitch", "roll_rate", "pitch_rate"),
    "crane_encoder": ("hoist", "slew", "luff"),
    "winch_encoder": ("drum_1", "drum_2", "drum_3"),
}


class SensorError(Section):
    """A sensor's systematic error, from t = 0: reading = scale × truth + bias + drift × t.

    In the channel's unit (deg, deg/s, N, m; rad for the winch encoders), before noise and
    quantisation. ``channels`` names the channels (`SENSOR_CHANNELS`); empty: all of them.
    """

    sensor: SensorName
    channels: list[str] = Field(default_factory=list, description="channels; empty: all")
    scale: float = Field(1.0, gt=0, le=10, description="gain error: 1.05 reads 5 % high")
    bias: float = Field(0.0, ge=-1e3, le=1e3, description="constant offset, channel unit")
    drift_per_s: float = Field(0.0, ge=-10, le=10, description="offset growing with time")

    @model_validator(mode="after")
    def _known_channels(self) -> SensorError:
        known = SENSOR_CHANNELS[self.sensor]
        for ch in self.channels:
            if ch not in known:
                raise ValueError(
                    f"channels: value {ch!r} is not allowed for sensor {self.sensor!r}: "
                    f"allowed {', '.join(known)}"
                )
        return self

    def channel_mask(self) -> list[bool]:
        """Per channel of the sensor, whether this error applies to it."""
        known = SENSOR_CHANNELS[self.sensor]
        return [not self.channels or ch in self.channels for ch in known]


class DeviceFault(Section):
    """A CAN device fault on demand (hardware-in-the-loop runs): a node falls silent (no PDOs,
    no heartbeat, no SDO answers), a drive raises an emergency and leaves Operation enabled,
    or the whole bus goes quiet."""

    kind: Literal["silent", "emergency", "bus_quiet"]
    node: int | None = Field(None, ge=1, le=127, description="node id (not for bus_quiet)")
    start_s: float = Field(ge=0)
    duration_s: float = Field(1e9, gt=0, description="how long; default: to the end")

    @model_validator(mode="after")
    def _node_needed(self) -> DeviceFault:
        if self.kind != "bus_quiet" and self.node is None:
            raise ValueError(f"node: required key is missing: a {self.kind!r} fault needs a node")
        return self


class Scenario(Section):
    """One scenario (``kind: scenario``)."""

    kind: Literal["scenario"] = "scenario"
    name: str = Field(min_length=1)
    description: str = ""
    duration_s: float = Field(60.0, gt=0, le=36000, description="simulated time")
    physics_dt_s: float = Field(0.001, ge=1e-5, le=0.01, description="fixed integration step")
    seed: int = Field(1, ge=0, description="waves' phases and sensor noise")
    metrics_from_s: float = Field(0.0, ge=0, description="metrics ignore samples before this")
    base_height_m: float = Field(
        0.0, ge=0, le=100, description="crane base above the ship's sway axis (r_RG z)"
    )
    ship: ShipSpec = Field(default_factory=StillShipSpec)
    crane_motion: CraneMotion = Field(default_factory=CraneMotion)
    push: Push | None = None
    initial: InitialSwing = Field(default_factory=InitialSwing)
    faults: list[Fault] = Field(default_factory=list)
    sensor_errors: list[SensorError] = Field(
        default_factory=list, description="bias, drift and scale errors of the sensors"
    )
    device_faults: list[DeviceFault] = Field(default_factory=list)

    @model_validator(mode="after")
    def _metrics_window(self) -> Scenario:
        if self.metrics_from_s >= self.duration_s:
            raise ValueError(
                f"metrics_from_s: value {self.metrics_from_s} is not allowed: it must be below "
                f"duration_s ({self.duration_s})"
            )
        if self.duration_s < 10 * self.physics_dt_s:
            raise ValueError(
                f"duration_s: value {self.duration_s} is not allowed: at least 10 physics "
                f"steps ({10 * self.physics_dt_s:g} s) are needed"
            )
        return self


def scenario_dir() -> Path:
    """The directory of the standard scenarios: ``config/scenarios`` beside the packages."""
    return config_dir() / "scenarios"


def standard_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``config/scenarios``."""
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def resolve_scenario(name_or_path: str) -> Path:
    """A scenario by standard name (``table4-5deg``) or by file path.

    :raises ConfigError: when neither exists; the message lists the standard names.
    """
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    candidate = scenario_dir() / f"{name_or_path}.yaml"
    if candidate.exists():
        return candidate
    names = ", ".join(standard_scenarios())
    raise ConfigError(name_or_path, [f"no such scenario; standard scenarios: {names}"])


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario by standard name or path.

    :raises ConfigError: on any problem, naming file, key path and value.
    """
    path = resolve_scenario(str(name_or_path))
    data = read_yaml(path)
    kind = data.get("kind", "scenario")
    if kind != "scenario":
        raise ConfigError(path, [f"kind: value {kind!r} is not allowed: need 'scenario'"])
    return load_model(Scenario, path, data)
