"""Build the ship-motion generator a scenario asks for (docs/model.md, ship motion)."""

from __future__ import annotations

import math

from sim_plant.scenario import (
    RegularShipSpec,
    RegularWaveShipSpec,
    ShipSpec,
    StillShipSpec,
    WaveShipSpec,
)
from sim_plant.ship import RegularCompoundMotion, ShipMotion, StillShip, WaveDrivenShip
from sim_plant.ship_translation import WaveTranslation


def build_ship(spec: ShipSpec, seed: int) -> ShipMotion:
    """The ship motion of *spec*; *seed* fixes the random wave phases."""
    if isinstance(spec, StillShipSpec):
        return StillShip()
    if isinstance(spec, RegularShipSpec):
        return RegularCompoundMotion(
            amplitude_rad=math.radians(spec.amplitude_deg),
            period_s=spec.period_s,
            pitch_phase_rad=math.radians(spec.pitch_phase_deg),
            ramp_s=spec.ramp_s,
            roll_scale=1.0 if spec.roll else 0.0,
            pitch_scale=1.0 if spec.pitch else 0.0,
        )
    if isinstance(spec, WaveShipSpec):
        return WaveDrivenShip.from_table(
            spec.sea_state,
            seed=seed,
            h_sig=spec.significant_height_m,
            peak_period_s=spec.peak_period_s,
            pitch_model=spec.pitch_model,
            start=spec.start,
        )
    if isinstance(spec, RegularWaveShipSpec):
        return WaveDrivenShip.regular_wave(
            math.radians(spec.slope_amplitude_deg),
            2.0 * math.pi / spec.wave_period_s,
            pitch_model=spec.pitch_model,
            start=spec.start,
        )
    raise TypeError(f"unknown ship spec {type(spec).__name__}")  # pragma: no cover


def build_translation(spec: ShipSpec, ship: ShipMotion) -> WaveTranslation | None:
    """Surge, sway and heave for a wave-driven *spec* with ``dof: six_dof``, else None.

    *ship* is `build_ship`'s result for the same spec: the translation uses its wave components
    and phases, so angles and translation come from one sea.
    """
    if not isinstance(spec, WaveShipSpec | RegularWaveShipSpec) or spec.dof != "six_dof":
        return None
    assert isinstance(ship, WaveDrivenShip)  # what build_ship makes of these specs
    tr = spec.translation
    return WaveTranslation(
        ship.omega,
        ship.slope_amplitudes,
        ship.roll_phases,
        ship.pitch_phases,
        heave_period_s=tr.heave_period_s,
        heave_damping=tr.heave_damping,
        ship_length_m=tr.length_m,
        ship_beam_m=tr.beam_m,
    )
