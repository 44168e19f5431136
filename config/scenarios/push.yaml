kind: scenario
name: push
description: Paper Fig. 25 - still ship, a half-sine force pulse on the payload along y at 6 s.
duration_s: 30.0
ship: {model: still}
push: {start_s: 6.0, duration_s: 0.3, force_x_n: 0.0, force_y_n: 100.0}
