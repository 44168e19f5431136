"""The udp_multicast bus between two processes' worth of sockets on this host: each bus hears
the other's frames as received and its own (back through the multicast loop) as sent."""

from __future__ import annotations

import can

from hal.canopen.udp_bus import open_udp_multicast
from ppcdm_ctrl.tools.demo_plant import free_udp_port

GROUP = "ff11::7070:6364"


def _recv(bus: can.BusABC, n: int) -> list[can.Message]:
    out = []
    while len(out) < n:
        msg = bus.recv(5.0)
        assert msg is not None, f"only {len(out)} of {n} frames within 5 s"
        out.append(msg)
    return out


def test_own_frames_come_back_as_sent_and_the_other_s_as_received():
    port = free_udp_port()
    a, b = open_udp_multicast(GROUP, port), open_udp_multicast(GROUP, port)
    try:
        sync = can.Message(arbitration_id=0x80, data=b"", is_extended_id=False)
        a.send(sync)
        tpdo = can.Message(arbitration_id=0x181, data=b"\x01\x02", is_extended_id=False)
        b.send(tpdo)
        at_a = {m.arbitration_id: m for m in _recv(a, 2)}
        at_b = {m.arbitration_id: m for m in _recv(b, 2)}
    finally:
        a.shutdown()
        b.shutdown()
    assert not at_a[0x80].is_rx and at_a[0x181].is_rx
    assert at_b[0x80].is_rx and not at_b[0x181].is_rx
    assert bytes(at_a[0x181].data) == b"\x01\x02"
    assert {m.channel for m in (*at_a.values(), *at_b.values())} == {GROUP}
    assert sync.channel is None  # the caller's message is not changed


def test_another_port_hears_nothing():
    a = open_udp_multicast(GROUP, free_udp_port())
    b = open_udp_multicast(GROUP, free_udp_port())
    try:
        a.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))
        assert b.recv(0.5) is None
    finally:
        a.shutdown()
        b.shutdown()
