# The scale-model rig of the paper (docs/model.md, crane geometry).
# Lengths in m, angles in deg, forces in N.
# Every key, its unit, range and meaning: ppcdm_ctrl/model/params.py. Validate: ppcdm check-config FILE
kind: rig
name: scale-model rig (paper Fig. 18)
gravity_m_s2: 9.81
crane:
  base_height_m: 0.42     # L_base, crane base G -> boom foot F
  boom_length_m: 1.2      # L_FE
  slew_deg: 0.0           # alpha
  luff_deg: 60.0          # beta
  arm1_length_m: 0.4      # L_I, hinged at the boom tip E
  arm1_angle_deg: 60.0    # delta_1 (arm I level when delta_1 = beta)
  arm2_offset_m: 0.16     # L_FE2
  arm2_length_m: 0.5      # L_II
  arm2_angle_deg: 60.0    # delta_2
  arm3_offset_m: 0.16     # L_FE3
  arm3_length_m: 0.5      # L_III
  arm3_angle_deg: 60.0    # delta_3
ship:
  # crane base G above the ship's sway axis: the lever of the deck feed-forward (hold) and the
  # cable model. 0 on the motion platform; 8.28 on the paper's full ship (the sea-state
  # scenarios set it for the runs on that ship)
  base_above_sway_axis_m: 0.0
payload:
  mass_kg: 20.0
  hoist_length_m: 1.0     # H (implied by the paper's Fig. 9 numbers)
  air_damping_n_s_m: 0.0
  # rigid: the paper's rod (a negative rod force is reported as slack); elastic: a rope
  # that goes slack. The simulator's model only; the controller does not read it
  lift_cable: {model: rigid, axial_stiffness_n: 1000000.0, damping_n_s_m: 200.0}
cable:
  axial_stiffness_n: 20000.0   # EA of the anti-swing cable incl. its compliant end fitting
  damping_n_s_m: 300.0        # incl. the damper of the end fitting (a bare rope rings at ~19 Hz)
  initial_tension_n: 10.0
winch:
  drum_radius_m: 0.025
  inertia_kg_m2: 0.002
  viscous_friction_n_m_s: 0.002
  coulomb_friction_n_m: 0.05
  torque_limit_n_m: 9.0        # 360 N at the drum radius, above T_max
  speed_limit_rad_s: 80.0      # 2 m/s of cable
  encoder_counts_per_rev: 4096
  velocity_loop_bandwidth_rad_s: 300.0   # the drive's own speed loop (CSV mode)
  velocity_loop_integral_rad_s: 60.0
sensors:
  swing_angle:   {noise_std: 0.05, resolution: 0.01, rate_hz: 200.0, delay_s: 0.002}   # deg
  load_cell:     {noise_std: 0.3,  resolution: 0.05, rate_hz: 500.0, delay_s: 0.001,
                  range_n: 500.0, lift_range_n: 1000.0}   # N; beyond +-range: FAULT
  ship_motion:   {noise_std: 0.02, resolution: 0.01, rate_hz: 100.0, delay_s: 0.005}   # deg
  crane_encoder: {noise_std: 0.0,  resolution: 0.0,  rate_hz: 200.0, delay_s: 0.0}     # m, deg
  winch_encoder_rate_hz: 200.0
controller:
  rate_hz: 200.0
  law: hold                    # acat (the paper's), hold (position hold), mpc (predictive) or pretension
  pretension_ramp_s: 0.1
  engage_ramp_s: 0.1           # the law fades in over this on entering ACTIVE
  max_tension_rate_n_s: 2000.0   # target slew limit of every target tension (docs/control.md)
  stop_ramp_s: 1.0
  estimator:
    sigma_meas_deg: 0.06       # angle sensor noise 0.05 deg (1 sigma) + quantisation 0.01/sqrt(12)
    q_accel_deg2_s3: 50.0
    gate_sigma: 5.0
    model: constant_velocity   # or deck_pendulum: the pendulum driven by the deck and cables (docs/control.md)
    pendulum_q_accel_deg2_s3: 2.0   # process noise of deck_pendulum
    pendulum_disturbance_q_deg2_s5: 0.0   # deck_pendulum: a disturbance state (config/mpc.yaml: 3e5)
    mass:                      # online payload mass from the load cells' vertical balance
      enabled: true            # used by the laws, the lift limit, the assist and the slack guard
      time_constant_s: 2.0
      min_fraction: 0.5        # bounds, x payload.mass_kg
      max_fraction: 2.0
      max_accel_m_s2: 0.5      # not trusted above this vertical (deck) or hoist acceleration
      max_rate_deg_s: 20.0     # nor above this swing rate
  acat:
    k_x_s: 2.0
    k_y_s: 2.0
  hold:
    stiffness_n_m: 600.0
    damping_n_s_m: 150.0
    feedforward: true
  mpc:                         # the predictive law (docs/control.md, the predictive law)
    max_tension_rate_n_s: 2000.0 # its own target slew limit: its plan assumes the steps are followed
    step_s: 0.05               # prediction steps: 6 x 0.05 s, then 14 x 0.1 s (horizon 1.7 s)
    short_steps: 6
    long_step_s: 0.1
    horizon_steps: 20
    position_scale_m: 0.005    # Bryson scales of the cost (smaller = heavier)
    velocity_scale_m_s: 0.05
    tension_scale_n: 300.0
    tension_step_scale_n: 200.0
    terminal_factor: 5.0
    tension_margin_n: 5.0      # the plan and the allocation targets stay >= t_min + 5 N
    lift_margin: 0.0           # its vertical pull <= the lift limit (x (1 - this))
    latency_s: 0.025           # the plan starts from the state predicted this far ahead (0 in config/mpc.yaml)
    deck_prediction: taylor    # or harmonic (frequencies online; no measured gain) or none
    harmonic_window_s: 20.0    # harmonic only: time constant of the frequency estimate
    harmonic_min_period_s: 3.0 # harmonic only: the estimated periods clipped into [3, 25] s
    harmonic_max_period_s: 25.0
    solver_time_limit_s: 0.002 # a slower solve: hold's demand for that tick (counted)
    iteration_limit: 200
  limits:
    t_min_n: 10.0
    t_max_n: 300.0
    lift_fraction: 0.85        # vertical pull of the three cables <= 0.85 x payload weight
    t_pre_n: 15.0
    pretension: balanced
    max_cable_speed_m_s: 1.5
    max_cable_accel_m_s2: 30.0
    max_swing_deg: 30.0
    max_ship_angle_deg: 30.0   # roll/pitch beyond: implausible ship data (HOLD)
    max_ship_rate_deg_s: 30.0  # their rates beyond: implausible (HOLD)
    stale_after_s: 0.05
    freeze_after_s: 0.5
    slack_margin_n: 2.0
    overload_margin_n: 30.0
    headroom_n: 40.0           # allocation targets stay below t_max - 40 N (tracking overshoot)
    slack_guard: true          # fixed + model-based margins on the limits (docs/control.md)
    floor_headroom_n: 4.0      # and above t_min + 4 N (tracking undershoot; docs/control.md)
    approach_s: 0.04           # acat: targets slow down near the floor and the lift limit
    arrival_rate_n_s: 400.0    # ... arriving at about this rate (tracking over/undershoot)
    pull_margin_n: 5.0         # targets' vertical pull <= lift_fraction m g - 5 N (tracking excess)
    lift_floor_fraction: 0.10  # lifting cable >= 10 % of m g (DNV-RP-H103's slack-sling criterion)
    lift_margin_fraction: 0.05 # the guard keeps the modelled lifting cable >= (0.10 + 0.05) m g
    lift_margin_small_fraction: 0.03  # ... (0.10 + 0.03) m g while the swing estimate is < 5 deg
    lift_margin_small_swing_deg: 5.0
  tension_loop:
    mode: torque
    proportional: 0.0
    integral_per_s: 5.0
    integral_limit_n: 30.0
    inertia_feedforward: false # L'' from the estimated geometry added error (docs/control.md)
    friction_feedforward: true
    friction_speed_width_m_s: 0.05 # its Coulomb tanh width: the estimated L' is too noisy for the drum's (docs/control.md)
    gain_m_s_per_n: 0.0015
    feedforward: true
    predictive: true           # torque mode: lead the drum's and cable's own dynamics (docs/control.md)
    observer_gain: 0.2         # its load-cell correction per tick (0.3 and more oscillate with +20 ms delay)
    observer_rate_gain: 0.05
  assist:
    enabled: true
    target_fraction: 0.98
    gain_per_s: 5.0
  supervisor:
    on_drive_loss: safe        # one drive lost: safe (SAFE on all) or degraded (docs/control.md)
hal:                           # the rig's CANopen drives and sensors on SocketCAN can0
  backend: can                 # sim-direct (the software rig in-process) needs a plant section
  bus:                         # python-can's arguments (docs/install.md, "CAN adapters")
    interface: socketcan       # any python-can interface: pcan, kvaser, ixxat, vector, gs_usb, ...
    channel: can0              # SocketCAN: the OS sets its bitrate (systemd/can0.network)
    bitrate: 1000000           # bit/s; SocketCAN: checked against the OS's at start (a warning)
    port: 43113                # udp_multicast only
    options: {}                # further keyword arguments of the interface, e.g. {fd: true}
  bus_file: null               # the nodes, PDOs and scaling (kind: bus), relative to this file; null: bus/scale_rig.yaml
  node_timeout_s: 2.0
  heartbeat_timeout_s: 0.35  # a drive silent this long is lost (it beats every 100 ms)
daemon:
  record_dir: recordings
  record: true
  can_log: true
  rotate_mb: 64.0
  rotate_s: 3600.0
  status_socket: ppcdm-status.sock     # on the rig: /run/ppcdm/status.sock (RuntimeDirectory)
  status_group: null                 # who may read the status (null: any local user)
  operator_group: null               # who may arm/stop/reset/reload (root, service user: always)
  autostart: false                   # the rig waits for `ppcdm arm`
  state_dir: null                    # latch, run marker, lock; null: the record_dir
  realtime: {enabled: true, priority: 80, cpu: null}
  duration_s: null
  stream_hz: 25.0                    # live-stream rows a second to `ppcdm view` (events: all)
plant: null                            # the rig has no plant; see config/demo.yaml
