# A second rig (kind: bus), test data: it differs from the scale rig (config/bus/scale_rig.yaml)
# in everything a vendor can differ in. Drives: a CiA 402 servo drive emulated from the Pilz PRBT
# DCF in ../shared/eds/ (its manufacturer objects 0x2000.. included), behind a 1:10 gearbox, so
# position, velocity and torque are counted at the motor. Two drive models of it:
#   winch-a, winch-b  TPDO mapping written by the master; velocity in rpm at the motor; torque in
#                     per mille of the motor's rated torque read from 0x6076 (0.32 N m);
#   winch-c           TPDO1 fixed (the vendor's default mapping, read-only); counts the other way
#                     (sign -1); torque in per mille of 0.45 N m, given here (no 0x6076 read).
# The eds names prbt-winch-*.dcf are written at test time by tests/support/second_rig.py from the
# vendor's file (never copied into the repository); the other paths are relative to this file.
# Sensors: the scale rig's EDS files at other node ids, the load-cell channels on other cables,
# the inclinometer mounted turned (theta_y counts the other way), the hoist encoder on a drum.
kind: bus
name: second-rig
master_node_id: 0x70
sync_cob_id: 0x080
nodes:
  winch-a:
    node_id: 0x21
    role: winch_drive
    cable: 1
    eds: prbt-winch-write.dcf
    identity: {vendor_id: 0x00000E2A, product_code: 0x00010401, revision: 0x00000101}
    profile: 402
    heartbeat_ms: 100          # the DCF's 0x1017 default is 0 (its value 100)
    tpdos:
      - number: 1
        mapping: write
        objects:
          - {signal: statusword, index: 0x6041}
          - signal: torque
            index: 0x6077
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device, gear_ratio: 10}
          - signal: position
            index: 0x6064
            scale: {unit: rev, counts_per_unit: 131072, gear_ratio: 10}
      - number: 2
        mapping: write
        transmission: 5          # every 5th SYNC
        cob_id: 0x2A1
        objects:
          - {signal: velocity, index: 0x606C, scale: {unit: rpm, gear_ratio: 10}}
    rpdos:
      - number: 1
        mapping: write
        objects:
          - {signal: controlword, index: 0x6040}
          - signal: target_torque
            index: 0x6071
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device, gear_ratio: 10}
          - {signal: mode, index: 0x6060}
    sdo:
      - {index: 0x1802, sub: 1, value: 0x800003A1, name: "TPDO3 off (the DCF enables it)"}
    # the PRBT has no 0x6007, 0x605A, 0x6085, nor an RPDO event timer: its own reaction remains
    failsafe: {abort_connection_option: null, quick_stop_option: null, rpdo_deadline: false}
  winch-b:
    node_id: 0x22
    role: winch_drive
    cable: 2
    eds: prbt-winch-write.dcf
    identity: {vendor_id: 0x00000E2A, product_code: 0x00010401, revision: 0x00000101}
    profile: 402
    heartbeat_ms: 100          # the DCF's 0x1017 default is 0 (its value 100)
    tpdos:
      - number: 1
        mapping: write
        objects:
          - {signal: statusword, index: 0x6041}
          - signal: torque
            index: 0x6077
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device, gear_ratio: 10}
          - signal: position
            index: 0x6064
            scale: {unit: rev, counts_per_unit: 131072, gear_ratio: 10}
      - number: 2
        mapping: write
        transmission: 5
        cob_id: 0x2A2
        objects:
          - {signal: velocity, index: 0x606C, scale: {unit: rpm, gear_ratio: 10}}
    rpdos:
      - number: 1
        mapping: write
        objects:
          - {signal: controlword, index: 0x6040}
          - signal: target_torque
            index: 0x6071
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: from_device, gear_ratio: 10}
          - {signal: mode, index: 0x6060}
    sdo:
      - {index: 0x1802, sub: 1, value: 0x800003A2, name: "TPDO3 off (the DCF enables it)"}
    failsafe: {abort_connection_option: null, quick_stop_option: null, rpdo_deadline: false}
  winch-c:
    node_id: 0x23
    role: winch_drive
    cable: 3
    eds: prbt-winch-fixed.dcf
    identity: {vendor_id: 0x00000E2A, product_code: 0x00010402, revision: 0x00000101}
    profile: 402
    heartbeat_ms: 100          # the DCF's 0x1017 default is 0 (its value 100)
    tpdos:
      - number: 1                # fixed: statusword, torque, position (the vendor's default)
        mapping: check
        objects:
          - {signal: statusword, index: 0x6041}
          - signal: torque
            index: 0x6077
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: 0.45, gear_ratio: 10, sign: -1}
          - signal: position
            index: 0x6064
            scale: {unit: rev, counts_per_unit: 16384, gear_ratio: 10, sign: -1}
    rpdos:
      - number: 1
        mapping: write
        objects:
          - {signal: controlword, index: 0x6040}
          - signal: target_torque
            index: 0x6071
            scale: {unit: per_mille_rated_torque, rated_torque_n_m: 0.45, gear_ratio: 10, sign: -1}
          - {signal: mode, index: 0x6060}
    sdo:
      - {index: 0x1801, sub: 1, value: 0x800002A3, name: "TPDO2 off (the DCF enables it)"}
    failsafe: {abort_connection_option: null, quick_stop_option: null, rpdo_deadline: false}
  inclinometer:
    node_id: 0x31
    role: inclinometer
    eds: ../../../config/bus/eds/inclinometer.eds
    identity: {vendor_id: 0x00000000, product_code: 2}
    profile: 410
    tpdos:
      - number: 1
        objects:
          - {signal: theta_x, index: 0x6010, scale: {unit: mrad, counts_per_unit: 100}}
          - {signal: theta_y, index: 0x6020, scale: {unit: mrad, counts_per_unit: 100, sign: -1}}
  load-cells:
    node_id: 0x32
    role: load_cell
    eds: ../../../config/bus/eds/load_cell.eds
    identity: {vendor_id: 0x00000000, product_code: 3}
    profile: 404
    tpdos:
      - number: 1
        objects:   # channel 1 measures cable II, 2 cable III, 3 cable I
          - {signal: tension_2, index: 0x6100, sub: 1, scale: {unit: kN, counts_per_unit: 25000}}
          - {signal: tension_3, index: 0x6100, sub: 2, scale: {unit: kN, counts_per_unit: 25000}}
          - {signal: tension_1, index: 0x6100, sub: 3, scale: {unit: kN, counts_per_unit: 25000}}
          - {signal: lift_tension, index: 0x6100, sub: 4, scale: {unit: N, counts_per_unit: 20}}
  ship-motion:
    node_id: 0x33
    role: ship_motion
    eds: ../../../config/bus/eds/ship_motion.eds
    identity: {vendor_id: 0x00000000, product_code: 4}
    profile: 404
    tpdos:
      - number: 1
        objects:
          - {signal: roll, index: 0x6200, sub: 1, scale: {unit: mrad, counts_per_unit: 10}}
          - {signal: pitch, index: 0x6200, sub: 2, scale: {unit: mrad, counts_per_unit: 10}}
          - {signal: roll_rate, index: 0x6200, sub: 3, scale: {unit: mrad/s, counts_per_unit: 10}}
          - {signal: pitch_rate, index: 0x6200, sub: 4, scale: {unit: mrad/s, counts_per_unit: 10}}
  crane-encoder:
    node_id: 0x34
    role: crane_encoder
    eds: ../../../config/bus/eds/crane_encoder.eds
    identity: {vendor_id: 0x00000000, product_code: 5}
    profile: 406
    tpdos:
      - number: 1
        objects:   # the hoist length from a rotary encoder on a 50 mm drum
          - signal: hoist
            index: 0x6300
            sub: 1
            scale: {unit: rev, counts_per_unit: 4096, drum_radius_m: 0.05}
          - {signal: slew, index: 0x6300, sub: 2, scale: {unit: deg, counts_per_unit: 100}}
          - {signal: luff, index: 0x6300, sub: 3, scale: {unit: deg, counts_per_unit: 100}}
