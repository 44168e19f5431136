# The predictive law with the swing estimator it was validated with (docs/control.md, "The
# loop's latency"): the deck-driven pendulum model with a disturbance state, whose estimate is
# a few ms old, so the plan starts from the measured state (latency_s 0) and reacts to a push
# at once. rig.yaml's constant-velocity estimate is 12-20 ms old; with it mpc needs
# latency_s 0.025 (rig.yaml's value), and with this estimator's keys but latency_s 0.025 it
# reacts later to a push. Run: ppcdm run --config config/mpc.yaml
kind: overlay
base: rig.yaml
set:
  controller:
    law: mpc
    estimator:
      model: deck_pendulum
      pendulum_q_accel_deg2_s3: 2.0
      pendulum_disturbance_q_deg2_s5: 300000.0   # the push's unmodelled force (disturbance state)
    mpc:
      latency_s: 0.0
