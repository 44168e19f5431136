"""``ppcdm plant --bus``: the forms it takes, and what it refuses (and says why)."""

from __future__ import annotations

import pytest

from ppcdm_ctrl.model.params import UDP_MULTICAST_PORT
from sim_plant.devices.cli import DEFAULT_VIRTUAL_CHANNEL, parse_bus


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("virtual", {"interface": "virtual", "channel": DEFAULT_VIRTUAL_CHANNEL}),
        ("virtual:x", {"interface": "virtual", "channel": "x"}),
        ("socketcan:vcan0", {"interface": "socketcan", "channel": "vcan0"}),
        (
            "udp_multicast:ff11::7070:6364",
            {
                "interface": "udp_multicast",
                "channel": "ff11::7070:6364",
                "port": UDP_MULTICAST_PORT,
            },
        ),
        (
            "udp_multicast:[ff11::7070:6364]:45001",
            {"interface": "udp_multicast", "channel": "ff11::7070:6364", "port": 45001},
        ),
    ],
)
def test_bus_forms(spec, expected):
    assert parse_bus(spec) == expected


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        ("udp_multicast:239.74.163.2", "interface-local"),
        ("udp_multicast:[ff02::1]:45001", "interface-local"),
        ("udp_multicast:[ff11::1]:0", "PORT 1-65535"),
        ("udp_multicast:[ff11::1]:70000", "PORT 1-65535"),
        ("udp_multicast:[ff11::1]", "udp_multicast:[GROUP]:PORT"),
        ("udp_multicast:", "is not virtual"),
        ("socketcan", "is not virtual"),
        ("tcp:1", "is not virtual"),
    ],
)
def test_bad_bus_forms_say_what_is_allowed(spec, says):
    with pytest.raises(ValueError, match="--bus") as err:
        parse_bus(spec)
    assert says in str(err.value)
    assert repr(spec) in str(err.value)
