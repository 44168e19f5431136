"""CANopen: the rig profile, the EDS files and the controller-side CAN backend."""
