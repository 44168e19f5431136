# Position-hold gains across four scenarios and two wave seeds: 5 x 5 x 4 x 2 = 200 runs.
# Run: ppcdm tune config/sweeps/hold-gains.yaml        (results in sweeps/hold-gains/)
# Keys: ppcdm_ctrl/tools/sweep_spec.py. Parameter keys are dotted paths into the rig file
# (or into the scenario, with a "scenario." prefix).
kind: sweep
name: hold-gains
rig: ../rig.yaml
law: hold
parameters:
  controller.hold.stiffness_n_m: {from: 200, to: 1000, num: 5}    # N/m
  controller.hold.damping_n_s_m: [50, 100, 150, 200, 250]          # N s/m
scenarios: [table4-5deg, table4-10deg, sea-state-1, sea-state-2]
seeds: [1, 2]
duration_s: 20.0
objective: {metric: swing_space_cm2, goal: minimise, aggregate: mean}
constraints:
  cable_tension_max_n: {max: 300.0}   # the limit itself: the supervisor's t_max
pareto: {x: swing_space_cm2, y: cable_tension_max_n}
