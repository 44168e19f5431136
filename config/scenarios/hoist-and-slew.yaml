kind: scenario
name: hoist-and-slew
description: >-
  Crane operations under way - lower and raise the hook, slew and luff - while the motion
  platform rolls and pitches 5 deg at 5 s (smooth start).
duration_s: 60.0
ship: {model: regular, amplitude_deg: 5.0, period_s: 5.0, ramp_s: 5.0}
crane_motion:
  hoist:
    - {start_s: 8.0, duration_s: 6.0, delta: 0.3}
    - {start_s: 40.0, duration_s: 6.0, delta: -0.3}
  slew:
    - {start_s: 16.0, duration_s: 8.0, delta: 30.0}
    - {start_s: 48.0, duration_s: 8.0, delta: -30.0}
  luff:
    - {start_s: 28.0, duration_s: 6.0, delta: -10.0}
    - {start_s: 52.0, duration_s: 6.0, delta: 10.0}
