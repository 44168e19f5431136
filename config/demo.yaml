# Demo: the daemon against the emulated rig, which runs in a child process (`ppcdm plant`) on
# python-can's udp_multicast bus: CAN frames in UDP datagrams on an interface-local IPv6 group
# (nothing leaves the host) and a port picked for each run (port: 0), so parallel runs do not
# hear each other. The rig's physics has its own interpreter, so the control loop never waits
# for its GIL. For the rig in the daemon's own process: interface: virtual, channel: ppcdm-demo.
# Differs from rig.yaml only in hal (CAN backend), daemon (duration, record dir) and plant.
# Lengths in m, angles in deg, forces in N.
# Every key, its unit, range and meaning: ppcdm_ctrl/model/params.py. Validate: ppcdm check-config FILE
kind: rig
name: demo - the scale-model rig emulated in a process beside the daemon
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
payload:
  mass_kg: 20.0
  hoist_length_m: 1.0     # H (implied by the paper's Fig. 9 numbers)
  air_damping_n_s_m: 0.0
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
  law: hold                    # acat (the paper's) or hold (position hold, beyond the paper)
  pretension_ramp_s: 0.1
  engage_ramp_s: 0.1           # the law fades in over this on entering ACTIVE
  max_tension_rate_n_s: 2000.0   # target slew limit of every target tension (docs/control.md)
  stop_ramp_s: 1.0
  estimator:
    sigma_meas_deg: 0.06       # angle sensor noise 0.05 deg (1 sigma) + quantisation 0.01/sqrt(12)
    q_accel_deg2_s3: 50.0
    gate_sigma: 5.0
  acat:
    k_x_s: 2.0
    k_y_s: 2.0
  hold:
    stiffness_n_m: 600.0
    damping_n_s_m: 150.0
    feedforward: true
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
  tension_loop:
    mode: torque
    proportional: 0.0
    integral_per_s: 5.0
    integral_limit_n: 30.0
    inertia_feedforward: false # L'' from the estimated geometry added error (docs/control.md)
    friction_feedforward: true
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
hal:
  backend: can                 # CANopen drives and sensors on the bus below
  bus: {interface: udp_multicast, channel: "ff11::7070:6364", bitrate: 1000000, port: 0}
  node_timeout_s: 2.0
  heartbeat_timeout_s: 0.35  # a drive silent this long is lost (it beats every 100 ms)
daemon:
  record_dir: recordings/demo
  record: true
  can_log: true
  rotate_mb: 64.0
  rotate_s: 3600.0
  status_socket: ppcdm-status.sock     # on the rig: /run/ppcdm/status.sock (RuntimeDirectory)
  status_group: null                 # who may read the status (null: any local user)
  operator_group: null               # who may arm/stop/reset/reload (root, service user: always)
  autostart: true                    # the demo arms itself (never over a latched fault)
  state_dir: null                    # latch, run marker, lock; null: the record_dir
  realtime: {enabled: true, priority: 80, cpu: null}
  duration_s: 10.0                   # the demo stops safely after 10 s
plant:                                 # the emulated rig beside the daemon (the rig has none)
  scenario: table4-5deg
