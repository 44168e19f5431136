"""Software rig: ship, crane, payload, cables, winches and sensors in simulation."""
