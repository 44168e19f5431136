# The scale-model rig of the paper (MODEL.md §3). Lengths in m, angles in deg, forces in N.
# Every key, its unit, range and meaning: ppcdm_ctrl/params.py. Validate: ppcdm check-config FILE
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
payload:
  mass_kg: 20.0
  hoist_length_m: 1.0     # H (implied by the paper's Fig. 9 numbers)
  air_damping_n_s_m: 0.0
cable:
  axial_stiffness_n: 20000.0   # EA of the anti-swing cable incl. its compliant end fitting
  damping_n_s_m: 40.0
  initial_tension_n: 10.0
winch:
  drum_radius_m: 0.025
  inertia_kg_m2: 0.002
  viscous_friction_n_m_s: 0.002
  coulomb_friction_n_m: 0.05
  torque_limit_n_m: 9.0        # 360 N at the drum radius, above T_max
  speed_limit_rad_s: 80.0      # 2 m/s of cable
  encoder_counts_per_rev: 4096
sensors:
  swing_angle:   {noise_std: 0.05, resolution: 0.01, rate_hz: 200.0, delay_s: 0.002}   # deg
  load_cell:     {noise_std: 0.3,  resolution: 0.05, rate_hz: 500.0, delay_s: 0.001}   # N
  ship_motion:   {noise_std: 0.02, resolution: 0.01, rate_hz: 100.0, delay_s: 0.005}   # deg
  crane_encoder: {noise_std: 0.0,  resolution: 0.0,  rate_hz: 200.0, delay_s: 0.0}     # m, deg
  winch_encoder_rate_hz: 1000.0
