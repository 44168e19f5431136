kind: scenario
name: sea-state-2
description: Paper Table 1 sea state 2, ITTC spectrum, ship of Table 2, crane base 8.28 m above the sway axis.
duration_s: 120.0
seed: 1
base_height_m: 8.28
ship: {model: waves, sea_state: 2, pitch_model: ship}
