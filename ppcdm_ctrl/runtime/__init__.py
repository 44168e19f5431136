"""The rig daemon's runtime: the fixed-rate loop and its clocks, the daemon's lifecycle
(signals, notify, watchdog), real-time set-up and the status socket."""
