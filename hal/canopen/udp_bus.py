"""python-can's ``udp_multicast`` bus for CAN between processes on this host (no kernel CAN).

:func:`open_udp_multicast` opens it on an interface-local IPv6 group (``BusSettings`` checks
the group: nothing leaves the host) with a receive buffer for about a second of the rig's
traffic, and tells its own frames from the others', as SocketCAN and the virtual bus do with
``receive_own_messages``: the host's multicast loop hands every frame back to its sender too,
and python-can's bus would mark them all received.
"""

from __future__ import annotations

import copy
import os
import socket

import can
from can.interfaces.udp_multicast import UdpMulticastBus

#: a datagram that finds the socket's buffer full is dropped, not queued: at the kernel's
#: default (~210 kB, ~270 frames, 0.1 s of this bus) a receive thread held up that long on a
#: loaded machine loses frames (measured: SYNCs and RPDOs lost); the kernel caps this at
#: net.core.rmem_max (unprivileged) and doubles it
RECEIVE_BUFFER_BYTES = 4 * 2**20


class HostUdpBus(UdpMulticastBus):
    """A udp_multicast bus whose own frames come back with ``is_rx = False``.

    Each frame goes out with this bus's token (unique on the host) as its ``channel``; a frame
    that comes back with it is ours. Received frames carry the group as their channel.
    """

    def __init__(self, group: str, port: int) -> None:
        super().__init__(channel=group, port=port, hop_limit=1)
        self.group = group
        self._token = f"ppcdm:{os.getpid()}:{id(self):x}"
        with socket.socket(fileno=os.dup(self.fileno())) as sock:  # the bus's socket, 2nd fd
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        out = copy.copy(msg)  # the caller's message is not changed
        out.channel = self._token
        super().send(out, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg, filtered = super()._recv_internal(timeout)
        if msg is not None:
            msg.is_rx = msg.channel != self._token
            msg.channel = self.group
        return msg, filtered


def open_udp_multicast(group: str, port: int) -> HostUdpBus:
    """The bus on *group* and *port* (python-can's errors as they come: ``can.CanError``)."""
    return HostUdpBus(group, port)
