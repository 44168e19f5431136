"""Offline tools and composition roots: sim, HIL pairing, sweeps, operability, replay and
reports. The only layer (with the CLI) where the controller and the simulator meet."""
