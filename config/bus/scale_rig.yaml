# The scale rig's CANopen bus (kind: bus): three CiA 402 winch drives and four sensor nodes.
# The software rig (sim_plant) emulates exactly this; docs/bus-file.md describes the keys.
# Every PDO mapping here is the devices' default, so the master only checks it (mapping: check).
kind: bus
name: scale-rig
master_node_id: 0x7F     # the controller's heartbeat goes out on 0x77F
sync_cob_id: 0x080
nodes:
  winch-1:
    node_id: 1
    role: winch_drive
    cable: 1
    eds: eds/winch_drive.eds
    identity: {vendor_id: 0x00000000, product_code: 1, revision: 0x00010000}
    profile: 402
    tpdos:
      - number: 1
        transmission: 1          # every SYNC
        objects:
          - {signal: statusword, index: 0x6041}
          - signal: torque
            index: 0x6077
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device}
          - {signal: velocity, index: 0x606C, scale: {unit: mrad/s}}
      - number: 2
        transmission: 10         # every 10th SYNC
        objects:
          - {signal: position, index: 0x6064, scale: {unit: rev, counts_per_unit: 4096}}
    rpdos:
      - number: 1
        transmission: 1
        objects:
          - {signal: controlword, index: 0x6040}
          - signal: target_torque
            index: 0x6071
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device}
          - {signal: target_velocity, index: 0x60FF, scale: {unit: mrad/s}}
      - number: 2
        transmission: 255        # event-driven: sent when the mode changes
        objects:
          - {signal: mode, index: 0x6060}
    failsafe: {abort_connection_option: 3, quick_stop_option: 2, consumer_sub: 1}
  winch-2:
    node_id: 2
    role: winch_drive
    cable: 2
    eds: eds/winch_drive.eds
    identity: {vendor_id: 0x00000000, product_code: 1, revision: 0x00010000}
    profile: 402
    tpdos:
      - number: 1
        transmission: 1          # every SYNC
        objects:
          - {signal: statusword, index: 0x6041}
          - signal: torque
            index: 0x6077
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device}
          - {signal: velocity, index: 0x606C, scale: {unit: mrad/s}}
      - number: 2
        transmission: 10         # every 10th SYNC
        objects:
          - {signal: position, index: 0x6064, scale: {unit: rev, counts_per_unit: 4096}}
    rpdos:
      - number: 1
        transmission: 1
        objects:
          - {signal: controlword, index: 0x6040}
          - signal: target_torque
            index: 0x6071
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device}
          - {signal: target_velocity, index: 0x60FF, scale: {unit: mrad/s}}
      - number: 2
        transmission: 255        # event-driven: sent when the mode changes
        objects:
          - {signal: mode, index: 0x6060}
    failsafe: {abort_connection_option: 3, quick_stop_option: 2, consumer_sub: 1}
  winch-3:
    node_id: 3
    role: winch_drive
    cable: 3
    eds: eds/winch_drive.eds
    identity: {vendor_id: 0x00000000, product_code: 1, revision: 0x00010000}
    profile: 402
    tpdos:
      - number: 1
        transmission: 1          # every SYNC
        objects:
          - {signal: statusword, index: 0x6041}
          - signal: torque
            index: 0x6077
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device}
          - {signal: velocity, index: 0x606C, scale: {unit: mrad/s}}
      - number: 2
        transmission: 10         # every 10th SYNC
        objects:
          - {signal: position, index: 0x6064, scale: {unit: rev, counts_per_unit: 4096}}
    rpdos:
      - number: 1
        transmission: 1
        objects:
          - {signal: controlword, index: 0x6040}
          - signal: target_torque
            index: 0x6071
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device}
          - {signal: target_velocity, index: 0x60FF, scale: {unit: mrad/s}}
      - number: 2
        transmission: 255        # event-driven: sent when the mode changes
        objects:
          - {signal: mode, index: 0x6060}
    failsafe: {abort_connection_option: 3, quick_stop_option: 2, consumer_sub: 1}
  inclinometer:
    node_id: 10
    role: inclinometer
    eds: eds/inclinometer.eds
    identity: {vendor_id: 0x00000000, product_code: 2, revision: 0x00010000}
    profile: 410
    tpdos:
      - number: 1
        objects:   # millidegrees
          - {signal: theta_x, index: 0x6010, scale: {unit: deg, counts_per_unit: 1000}}
          - {signal: theta_y, index: 0x6020, scale: {unit: deg, counts_per_unit: 1000}}
  load-cells:
    node_id: 11
    role: load_cell
    eds: eds/load_cell.eds
    identity: {vendor_id: 0x00000000, product_code: 3, revision: 0x00010000}
    profile: 404
    tpdos:
      - number: 1
        objects:   # channel n = 0x6100 sub n, 0.05 N per count
          - {signal: tension_1, index: 0x6100, sub: 1, scale: {unit: N, counts_per_unit: 20}}
          - {signal: tension_2, index: 0x6100, sub: 2, scale: {unit: N, counts_per_unit: 20}}
          - {signal: tension_3, index: 0x6100, sub: 3, scale: {unit: N, counts_per_unit: 20}}
          - {signal: lift_tension, index: 0x6100, sub: 4, scale: {unit: N, counts_per_unit: 20}}
  ship-motion:
    node_id: 12
    role: ship_motion
    eds: eds/ship_motion.eds
    identity: {vendor_id: 0x00000000, product_code: 4, revision: 0x00010000}
    profile: 404
    tpdos:
      - number: 1
        objects:   # 0.01 deg, 0.01 deg/s
          - {signal: roll, index: 0x6200, sub: 1, scale: {unit: deg, counts_per_unit: 100}}
          - {signal: pitch, index: 0x6200, sub: 2, scale: {unit: deg, counts_per_unit: 100}}
          - {signal: roll_rate, index: 0x6200, sub: 3, scale: {unit: deg/s, counts_per_unit: 100}}
          - {signal: pitch_rate, index: 0x6200, sub: 4, scale: {unit: deg/s, counts_per_unit: 100}}
  crane-encoder:
    node_id: 13
    role: crane_encoder
    eds: eds/crane_encoder.eds
    identity: {vendor_id: 0x00000000, product_code: 5, revision: 0x00010000}
    profile: 406
    tpdos:
      - number: 1
        objects:   # hoist 0.1 mm; slew, luff 0.01 deg
          - {signal: hoist, index: 0x6300, sub: 1, scale: {unit: mm, counts_per_unit: 10}}
          - {signal: slew, index: 0x6300, sub: 2, scale: {unit: deg, counts_per_unit: 100}}
          - {signal: luff, index: 0x6300, sub: 3, scale: {unit: deg, counts_per_unit: 100}}
