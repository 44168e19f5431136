"""Commissioning tools behind ``ppcdm bus scan | check | monitor``: what an engineer runs after
wiring the rig, before the first run.

Read-only on the bus: SDO uploads (reads) only, no SDO download, no NMT command, no SYNC unless
asked for (:mod:`.monitor`). Each refuses to run while a daemon holds the rig's state directory
(:func:`.bus_access.refuse_if_daemon_owns`) and ends cleanly on a silent bus.

* :mod:`.bus_access`: the bus from a ``--bus`` spec or the rig file, the daemon's lock, the
  frame observer;
* :mod:`.sdo_read`: SDO reads that say "absent", "no answer" or the value;
* :mod:`.scan`: every node on the bus and what it says it is;
* :mod:`.expected`: what the rig file says should answer (the adapter to the rig's layout);
* :mod:`.check`: expected against found, OK / MISMATCH / ABSENT;
* :mod:`.monitor`: the rig's PDOs decoded in SI units, one line per SYNC cycle;
* :mod:`.tables`: plain-text tables.
"""
