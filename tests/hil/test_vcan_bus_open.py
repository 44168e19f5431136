"""SocketCAN for real (``-m vcan``, in ../shared/tools/vcan-guest where the host has no CAN):
hal.canopen.bus_open opens vcan0 and reads it with ``ip`` (no bit timing on vcan: a note, no
warning), names a channel that is not there, and refuses an interface that is down."""

from __future__ import annotations

import logging
import subprocess
from pathlib import Path

import pytest

from hal.canopen.bus_open import open_bus, read_link
from hal.errors import HalConfigurationError

pytestmark = pytest.mark.vcan


def _need_vcan0() -> None:
    if not Path("/sys/class/net/vcan0").exists():
        pytest.fail("no vcan0 here: run this tier in ../shared/tools/vcan-guest (docs/testing.md)")


def test_vcan0_opens_and_reports_no_bit_timing(caplog) -> None:
    _need_vcan0()
    info = read_link("vcan0")
    assert info is not None and info.up and info.bitrate is None, info
    with caplog.at_level(logging.INFO, logger="hal.canopen.bus_open"):
        bus = open_bus("socketcan", "vcan0", 1_000_000)
    try:
        assert any("no bit timing reported" in r.getMessage() for r in caplog.records)
        assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    finally:
        bus.shutdown()


def test_a_channel_that_is_not_there_is_no_such_device() -> None:
    _need_vcan0()
    with pytest.raises(HalConfigurationError) as err:
        open_bus("socketcan", "nocan9", 1_000_000)
    text = str(err.value)
    assert text.startswith(
        "cannot open CAN bus socketcan:nocan9: OSError: [Errno 19] No such device"
    )
    assert "`ip link show nocan9`" in text


def test_an_interface_that_is_down_is_refused() -> None:
    _need_vcan0()
    made = subprocess.run(
        ["ip", "link", "add", "dev", "vcandown", "type", "vcan"], capture_output=True, text=True
    )
    assert made.returncode == 0, f"cannot make a vcan interface (root?): {made.stderr}"
    try:
        with pytest.raises(HalConfigurationError, match="SocketCAN interface vcandown is down"):
            open_bus("socketcan", "vcandown", 1_000_000)
    finally:
        subprocess.run(["ip", "link", "del", "dev", "vcandown"], check=False)
