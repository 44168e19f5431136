"""hal.bus: python-can's own arguments (any interface it knows, channel, bitrate, further options as
a mapping of scalars); ``udp_multicast`` carries CAN frames between processes on this host only:
its group must be an interface-local IPv6 multicast group, and port 0 (a port per run) needs a
plant."""

from __future__ import annotations

import can
import pytest

from ppcdm_ctrl.model.config_loader import ConfigError, load_model
from ppcdm_ctrl.model.params import (
    RESERVED_BUS_OPTIONS,
    UDP_MULTICAST_PORT,
    Rig,
    host_local_group,
)


def _rig(bus: dict, plant: dict | None = None) -> Rig:
    data = {"hal": {"backend": "can", "bus": bus}}
    if plant is not None:
        data["plant"] = plant
    return load_model(Rig, "test.yaml", data)


@pytest.mark.parametrize("group", ["ff11::1", "ff01::7070:6364", "FF31::abcd"])
def test_interface_local_groups_are_accepted(group):
    assert host_local_group(group) == group
    rig = _rig({"interface": "udp_multicast", "channel": group})
    assert rig.hal.bus.channel == group
    assert rig.hal.bus.port == UDP_MULTICAST_PORT


@pytest.mark.parametrize(
    "group",
    [
        "239.74.163.2",  # IPv4: a TTL-1 datagram goes onto the LAN
        "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173",  # python-can's default: site-local
        "ff02::1",  # link-local: sent on the link
        "fd00::2",  # not multicast
        "ppcdm",
    ],
)
def test_a_group_that_could_leave_the_host_is_refused(group):
    with pytest.raises(ConfigError) as err:
        _rig({"interface": "udp_multicast", "channel": group})
    text = str(err.value)
    assert "test.yaml" in text and "hal.bus" in text
    assert repr(group) in text and "interface-local" in text


def test_the_group_rule_is_for_udp_multicast_only():
    assert _rig({"interface": "virtual", "channel": "ppcdm-demo"}).hal.bus.channel == "ppcdm-demo"


def test_port_0_means_a_port_per_run_and_needs_a_plant():
    bus = {"interface": "udp_multicast", "channel": "ff11::1", "port": 0}
    assert _rig(bus, plant={"scenario": "table4-5deg"}).hal.bus.port == 0
    with pytest.raises(ConfigError, match=r"hal\.bus\.port: 0 .* needs a 'plant' section"):
        _rig(bus)


@pytest.mark.parametrize("port", [-1, 65536])
def test_a_port_out_of_range_is_refused(port):
    with pytest.raises(ConfigError, match="port"):
        _rig({"interface": "udp_multicast", "channel": "ff11::1", "port": port})


# --- any python-can interface, by python-can's own list ----------------------------------------
@pytest.mark.parametrize("interface", ["pcan", "kvaser", "vector", "ixxat", "slcan", "gs_usb"])
def test_every_interface_python_can_knows_is_accepted(interface):
    assert interface in can.VALID_INTERFACES
    rig = _rig({"interface": interface, "channel": "0"})
    assert rig.hal.bus.interface == interface


def test_an_unknown_interface_is_refused_naming_the_valid_ones():
    with pytest.raises(ConfigError) as err:
        _rig({"interface": "peak", "channel": "PCAN_USBBUS1"})
    text = str(err.value)
    assert "hal.bus.interface: value 'peak'" in text
    listed = text.split("use one of ", 1)[1]
    assert {name.strip() for name in listed.split(",")} == set(can.VALID_INTERFACES)


def test_options_are_passed_through_as_a_mapping_of_scalars():
    options = {"fd": True, "data_bitrate": 2_000_000, "sjw_abr": 1.5, "device_id": "A1"}
    rig = _rig({"interface": "pcan", "channel": "PCAN_USBBUS1", "options": options})
    assert rig.hal.bus.options == options
    assert _rig({"interface": "pcan"}).hal.bus.options == {}


@pytest.mark.parametrize("key", sorted(RESERVED_BUS_OPTIONS))
def test_an_option_that_collides_with_a_bus_key_is_refused(key):
    with pytest.raises(ConfigError) as err:
        _rig({"interface": "pcan", "options": {key: "x"}})
    assert f"hal.bus.options: key {key!r} is not allowed: hal.bus sets it itself" in str(err.value)


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ({"a b": 1}, "key 'a b' is not allowed: an option name is a Python identifier"),
        ({"class": 1}, "key 'class' is not allowed"),
        ({1: 1}, "key 1 is not allowed"),
        ({"x": [1, 2]}, "key 'x': value [1, 2] is not allowed: an option's value is a scalar"),
        ({"x": {"y": 1}}, "key 'x': value {'y': 1} is not allowed"),
        ({"x": None}, "key 'x': value None is not allowed"),
        ({"x": float("nan")}, "key 'x': value nan is not allowed"),
        ([1], "value [1] is not allowed: a mapping of option names to scalars"),
    ],
)
def test_bad_options_are_refused_with_what_is_allowed(options, expected):
    with pytest.raises(ConfigError) as err:
        _rig({"interface": "kvaser", "channel": "0", "options": options})
    text = str(err.value)
    assert "test.yaml: hal.bus.options: " in text and expected in text, text


def test_udp_multicast_takes_no_options_its_settings_keep_it_on_this_host():
    with pytest.raises(ConfigError, match=r"hal\.bus: options: \['hop_limit'\] not allowed"):
        _rig({"interface": "udp_multicast", "channel": "ff11::1", "options": {"hop_limit": 4}})


def test_the_port_key_is_udp_multicasts_another_interface_gives_its_own_in_options():
    with pytest.raises(ConfigError, match=r"hal\.bus: port: value 29536 is for udp_multicast only"):
        _rig({"interface": "socketcand", "channel": "can0", "port": 29536})
    rig = _rig(
        {"interface": "socketcand", "channel": "can0", "options": {"host": "h", "port": 29536}}
    )
    assert rig.hal.bus.options["port"] == 29536
