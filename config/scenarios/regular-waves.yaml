kind: scenario
name: regular-waves
description: >-
  The paper's control group 1 - one regular wave through the ship of Table 2 at its roll period,
  slope amplitude chosen so that the steady roll is about that of sea state 2 (about 7.5 deg).
duration_s: 120.0
base_height_m: 8.28
ship: {model: regular-waves, slope_amplitude_deg: 1.8, wave_period_s: 12.5, pitch_model: ship}
