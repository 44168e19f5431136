kind: scenario
name: free-swing
description: Still ship, payload released at rest from an initial swing.
duration_s: 30.0
ship: {model: still}
initial: {theta_x_deg: 5.0, theta_y_deg: 10.0}
