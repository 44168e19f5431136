kind: scenario
name: table4-5deg
description: Paper Table 4, case 1-2 - compound roll and pitch, 5 deg, 5 s period, motion platform.
duration_s: 60.0
ship: {model: regular, amplitude_deg: 5.0, period_s: 5.0, pitch_phase_deg: 0.0, ramp_s: 0.0}
