"""The emulated rig on a fresh python-can virtual channel, for tests that talk to it as another
node of the bus would (the commissioning commands)."""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import can
import canopen
from shipped_config import shipped_rig

from sim_plant.devices import EmulatedRig
from sim_plant.scenario import Scenario

PERIOD_S = 0.005


@contextmanager
def emulated_rig(duration_s: float = 600.0) -> Iterator[tuple[EmulatedRig, str]]:
    """The shipped rig's seven devices (SYNC-clocked physics, still ship) on a new virtual
    channel: yields the rig and the channel's name."""
    channel = f"ppcdm-bus-{uuid.uuid4().hex}"
    bus = can.Bus(interface="virtual", channel=channel)
    scenario = Scenario(name="commissioning", duration_s=duration_s)
    rig = EmulatedRig(bus, shipped_rig(), scenario, PERIOD_S, clocking="sync")
    try:
        yield rig, channel
    finally:
        rig.close()
        bus.shutdown()


@contextmanager
def nodes_operational(rig: EmulatedRig, channel: str) -> Iterator[None]:
    """A master's NMT start of every node for the block (PRE-OPERATIONAL again after it)."""
    master = canopen.Network()
    master.connect(interface="virtual", channel=channel)
    try:
        master.nmt.state = "OPERATIONAL"
        deadline = time.monotonic() + 2.0
        while not all(n.operational for n in rig.nodes.values()):
            assert time.monotonic() < deadline, "the nodes did not become OPERATIONAL"
            time.sleep(0.005)
        yield
    finally:
        master.nmt.state = "PRE-OPERATIONAL"
        master.disconnect()
