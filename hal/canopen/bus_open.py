"""Opening the CAN bus that ``hal.bus`` describes, with python-can, before anything is sent.

Any python-can interface: ``virtual`` (one process), ``udp_multicast`` (processes on this host,
:mod:`hal.canopen.udp_bus`), SocketCAN and the vendor adapters (pcan, kvaser, ixxat, vector,
gs_usb, slcan, ...), each given ``channel``, ``bitrate`` and the section's ``options`` as
python-can's keyword arguments. python-can's own configuration files and ``CAN_*`` environment
variables are ignored (``ignore_config``): the rig file is the whole bus configuration.

A driver that is not installed (python-can raises ``CanInterfaceNotImplementedError``,
``ImportError``, or whatever the vendor's binding raises when its library is missing: kvaser's
raises ``NameError``, pcan's ``OSError``) or an adapter that is not there
(``CanInitializationError``, ``OSError``) is one :class:`HalConfigurationError` naming the
interface, channel and cause. The bus is the first thing the master opens, so nothing has been
sent to the drives then.

SocketCAN's bitrate is the OS's (``ip link set can0 type can bitrate ...``, or
``systemd/can0.network``): python-can cannot set it. Where ``ip -details -json link show``
reports the interface's bit timing (real CAN; vcan has none), a bitrate other than the
configured one is logged as a warning at start; an interface that is down is refused.
"""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import can

from hal.canopen.udp_bus import open_udp_multicast
from hal.errors import HalConfigurationError

log = logging.getLogger(__name__)

IP_TIMEOUT_S = 2.0
#: what python-can and the vendors' bindings raise when the driver or its library is missing
DRIVER_MISSING = (can.CanInterfaceNotImplementedError, ImportError, NameError)


@dataclass(frozen=True)
class LinkInfo:
    """What the OS says of a SocketCAN interface (``ip -details -json link show IF``)."""

    up: bool
    bitrate: int | None  # None: no bit timing (vcan, or not configured)
    state: str | None  # the CAN controller's state (ERROR-ACTIVE, BUS-OFF, ...), if any


def open_bus(
    interface: str,
    channel: str,
    bitrate: int,
    port: int = 0,
    options: Mapping[str, str | int | float | bool] | None = None,
) -> can.BusABC:
    """A python-can bus from config (*port*: ``udp_multicast`` only; *options*: further keyword
    arguments of the interface, as ``hal.bus.options`` validated them).

    Own frames come back to the receive thread (``receive_own_messages``), so the CAN log has
    both directions; the cache does not count them (``BusCache.monitor``).

    :raises HalConfigurationError: the interface cannot be opened: one line naming interface,
        channel and cause.
    """
    extra: dict[str, Any] = dict(options or {})  # python-can types each interface's own
    try:
        if interface == "udp_multicast":
            bus: can.BusABC = open_udp_multicast(channel, port)
        elif interface == "virtual":
            bus = can.Bus(
                interface="virtual",
                channel=channel,
                receive_own_messages=True,
                ignore_config=True,
                **extra,
            )
        else:
            bus = can.Bus(
                interface=interface,
                channel=channel,
                bitrate=bitrate,
                receive_own_messages=True,
                ignore_config=True,
                **extra,
            )
    except Exception as exc:  # a vendor binding may raise anything when its library is absent
        raise HalConfigurationError(open_failure(interface, channel, exc)) from exc
    if interface == "socketcan":
        try:
            check_socketcan_link(channel, bitrate)
        except HalConfigurationError:
            bus.shutdown()
            raise
    return bus


def open_failure(interface: str, channel: str, exc: BaseException) -> str:
    """The one-line reason a bus did not open, with what to do about it."""
    head = f"cannot open CAN bus {interface}:{channel}: {type(exc).__name__}: {exc}"
    if isinstance(exc, DRIVER_MISSING):
        return (
            f"{head} (the {interface!r} interface's driver or vendor library is not installed "
            "here: see python-can's page for that interface)"
        )
    if isinstance(exc, OSError) and interface == "socketcan":
        return f"{head} (is {channel} there and up? `ip link show {channel}`)"
    if isinstance(exc, can.CanInitializationError | OSError):
        return (
            f"{head} (is the {interface!r} driver and its vendor library installed, and the "
            "adapter plugged in, powered and not used by another program?)"
        )
    return head


def check_socketcan_link(
    channel: str,
    bitrate: int,
    read: Callable[[str], LinkInfo | None] | None = None,
) -> LinkInfo | None:
    """Compare SocketCAN interface *channel* with the configured *bitrate*: a warning when the
    OS runs it at another bitrate, a note when its bitrate cannot be read.

    :param read: reads the interface (default :func:`read_link`; tests pass their own).
    :raises HalConfigurationError: the interface is down.
    """
    info = (read or read_link)(channel)
    if info is None:
        log.info(
            "%s: the OS sets SocketCAN's bitrate and it cannot be read here (no `ip`): make sure "
            "it is %d bit/s (hal.bus.bitrate)",
            channel,
            bitrate,
        )
        return None
    if not info.up:
        raise HalConfigurationError(
            f"SocketCAN interface {channel} is down: bring it up with its bitrate "
            f"(`ip link set {channel} type can bitrate {bitrate} restart-ms 100 && "
            f"ip link set {channel} up`, or systemd/can0.network)"
        )
    if info.bitrate is None:
        log.info("%s: no bit timing reported (a virtual CAN interface)", channel)
    elif info.bitrate != bitrate:
        log.warning(
            "%s runs at %d bit/s (set by the OS) but hal.bus.bitrate is %d: the OS's applies; "
            "set one to the other (`ip link set %s type can bitrate %d`, or systemd/can0.network)",
            channel,
            info.bitrate,
            bitrate,
            channel,
            bitrate,
        )
    if info.state in ("BUS-OFF", "STOPPED"):
        log.warning("%s: CAN controller state %s", channel, info.state)
    return info


def read_link(channel: str) -> LinkInfo | None:
    """The OS's view of *channel* from ``ip -details -json link show``; None when ``ip`` is
    absent or does not answer (the interface's absence shows when the bus is opened)."""
    ip = shutil.which("ip")
    if ip is None:
        return None
    try:
        run = subprocess.run(
            [ip, "-details", "-json", "link", "show", "dev", channel],
            capture_output=True,
            text=True,
            timeout=IP_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        log.debug("ip link show %s: %s", channel, exc)
        return None
    if run.returncode != 0:
        log.debug("ip link show %s: exit %d: %s", channel, run.returncode, run.stderr.strip())
        return None
    return parse_link(run.stdout)


def parse_link(text: str) -> LinkInfo | None:
    """A :class:`LinkInfo` from ``ip -details -json link show IF``'s output, None if it is not
    what ``ip`` prints."""
    try:
        doc = json.loads(text)
    except ValueError:
        return None
    if not isinstance(doc, list) or not doc or not isinstance(doc[0], dict):
        return None
    link = doc[0]
    data = (link.get("linkinfo") or {}).get("info_data") or {}
    timing = data.get("bittiming") or {}
    rate = timing.get("bitrate")
    state = data.get("state")
    return LinkInfo(
        up="UP" in (link.get("flags") or []),
        bitrate=rate if isinstance(rate, int) and rate > 0 else None,
        state=state if isinstance(state, str) else None,
    )
