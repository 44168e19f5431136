"""hal.canopen.bus_open: any python-can interface from hal.bus; a missing driver or adapter is
one clear error before anything is sent; SocketCAN's OS bitrate is compared with the config."""

from __future__ import annotations

import json
import logging

import can
import pytest

from hal.canopen.backend import CanBackend
from hal.canopen.bus_open import LinkInfo, check_socketcan_link, open_bus, parse_link
from hal.errors import HalConfigurationError
from ppcdm_ctrl.model.config_loader import load_model
from ppcdm_ctrl.model.params import Rig

# Interfaces whose driver or vendor library this machine (Linux, no vendor libraries, no
# pyserial / pyusb) lacks: python-can raises CanInterfaceNotImplementedError (vector, slcan,
# gs_usb), OSError (pcan: "pcanbasic library not found") or NameError (kvaser's binding).
ABSENT_DRIVERS = [
    ("pcan", "PCAN_USBBUS1"),
    ("kvaser", "0"),
    ("vector", "0"),
    ("slcan", "/dev/ttyACM9"),
    ("gs_usb", "0"),
]


@pytest.mark.parametrize(("interface", "channel"), ABSENT_DRIVERS)
def test_a_missing_driver_is_one_clear_error(interface: str, channel: str) -> None:
    with pytest.raises(HalConfigurationError) as err:
        open_bus(interface, channel, 1_000_000)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"cannot open CAN bus {interface}:{channel}: ")
    assert type(err.value.__cause__).__name__ in text  # the driver's own exception, named
    assert f"the {interface!r} interface's driver or vendor library is not installed" in text or (
        f"is the {interface!r} driver and its vendor library installed" in text  # pcan's OSError
    )


def test_a_socketcan_channel_that_is_not_there_is_one_clear_error() -> None:
    """Here the kernel has no CAN at all (errno 97); with CAN, no such device (errno 19):
    both are OSError, and the message says what to check."""
    with pytest.raises(HalConfigurationError) as err:
        open_bus("socketcan", "nocan9", 1_000_000)
    text = str(err.value)
    assert text.startswith("cannot open CAN bus socketcan:nocan9: OSError: [Errno ")
    assert "`ip link show nocan9`" in text


def test_the_master_refuses_to_configure_on_a_missing_driver() -> None:
    rig = load_model(
        Rig, "t.yaml", {"hal": {"backend": "can", "bus": {"interface": "pcan", "channel": "x"}}}
    )
    backend = CanBackend.from_rig(rig)
    with pytest.raises(HalConfigurationError, match=r"cannot open CAN bus pcan:x"):
        backend.configure()
    assert backend.network is None  # nothing connected, nothing sent


def test_options_reach_the_interface_and_pythons_can_config_is_ignored(monkeypatch) -> None:
    """hal.bus.options are the interface's keyword arguments; python-can's CAN_* environment
    (and its config files) add nothing: the rig file is the whole bus configuration."""
    monkeypatch.setenv("CAN_CONFIG", json.dumps({"preserve_timestamps": True}))
    plain = open_bus("virtual", "bus-open-test", 1_000_000)
    given = open_bus("virtual", "bus-open-test", 1_000_000, options={"preserve_timestamps": True})
    try:
        assert plain.preserve_timestamps is False
        assert given.preserve_timestamps is True
        assert plain.receive_own_messages and given.receive_own_messages
    finally:
        plain.shutdown()
        given.shutdown()


def test_an_option_the_interface_needs_but_lacks_is_one_clear_error() -> None:
    """socketcand needs host and port (hal.bus.options): python-can's TypeError, named."""
    with pytest.raises(HalConfigurationError) as err:
        open_bus("socketcand", "can0", 1_000_000, options={"port": 29536})
    text = str(err.value)
    assert text.startswith("cannot open CAN bus socketcand:can0: TypeError: ")
    assert "host" in text


# --- SocketCAN: the OS's bitrate ---------------------------------------------------------------
def _ip_json(*, up: bool = True, bitrate: int | None = 1_000_000, kind: str = "can") -> str:
    """What ``ip -details -json link show IF`` prints (iproute2 6.x), trimmed."""
    info: dict = {"info_kind": kind}
    if kind == "can":
        info["info_data"] = {"ctrlmode": [], "state": "ERROR-ACTIVE", "restart_ms": 100}
        if bitrate is not None:
            info["info_data"]["bittiming"] = {"bitrate": bitrate, "sample_point": "0.875"}
    flags = ["NOARP", "ECHO"] + (["UP", "LOWER_UP"] if up else [])
    return json.dumps([{"ifname": "can0", "flags": flags, "linkinfo": info}])


def test_parse_link_reads_flags_bitrate_and_state() -> None:
    assert parse_link(_ip_json(bitrate=500_000)) == LinkInfo(True, 500_000, "ERROR-ACTIVE")
    assert parse_link(_ip_json(up=False)) == LinkInfo(False, 1_000_000, "ERROR-ACTIVE")
    assert parse_link(_ip_json(kind="vcan")) == LinkInfo(True, None, None)
    assert parse_link('Device "x" does not exist.') is None
    assert parse_link("[]") is None


def test_a_bitrate_other_than_the_configured_one_is_a_warning(caplog) -> None:
    with caplog.at_level(logging.INFO, logger="hal.canopen.bus_open"):
        check_socketcan_link(
            "can0", 1_000_000, read=lambda _: parse_link(_ip_json(bitrate=500_000))
        )
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    text = warnings[0].getMessage()
    assert "can0 runs at 500000 bit/s (set by the OS) but hal.bus.bitrate is 1000000" in text


def test_the_configured_bitrate_or_none_to_read_is_no_warning(caplog) -> None:
    with caplog.at_level(logging.INFO, logger="hal.canopen.bus_open"):
        check_socketcan_link("can0", 1_000_000, read=lambda _: parse_link(_ip_json()))
        check_socketcan_link("vcan0", 1_000_000, read=lambda _: parse_link(_ip_json(kind="vcan")))
        check_socketcan_link("can0", 1_000_000, read=lambda _: None)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    notes = [r.getMessage() for r in caplog.records]
    assert any("no bit timing reported" in n for n in notes)
    assert any("cannot be read here" in n and "1000000 bit/s" in n for n in notes)


def test_an_interface_that_is_down_is_refused() -> None:
    with pytest.raises(HalConfigurationError, match=r"interface can0 is down: .*ip link set can0"):
        check_socketcan_link("can0", 1_000_000, read=lambda _: parse_link(_ip_json(up=False)))


def test_a_bus_that_opened_on_a_down_interface_is_closed(monkeypatch) -> None:
    """The interface is refused after python-can opened it: the bus is shut down again."""
    opened: list[can.BusABC] = []

    def fake_bus(**kwargs) -> can.BusABC:
        bus = can.interfaces.virtual.VirtualBus(channel="down-test")
        opened.append(bus)
        return bus

    monkeypatch.setattr(can, "Bus", fake_bus)
    monkeypatch.setattr("hal.canopen.bus_open.read_link", lambda _: parse_link(_ip_json(up=False)))
    with pytest.raises(HalConfigurationError, match="is down"):
        open_bus("socketcan", "can0", 1_000_000)
    assert len(opened) == 1 and not opened[0]._open
