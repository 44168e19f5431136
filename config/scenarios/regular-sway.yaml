kind: scenario
name: regular-sway
description: >-
  The paper's control group 2 - regular (sinusoidal) roll and pitch of the ship, 7.5 deg at the
  roll period 12.5 s, crane base 8.28 m above the sway axis.
duration_s: 120.0
base_height_m: 8.28
ship: {model: regular, amplitude_deg: 7.5, period_s: 12.5, ramp_s: 12.5}
