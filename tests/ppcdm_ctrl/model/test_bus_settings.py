"""hal.bus: ``udp_multicast`` carries CAN frames between processes on this host only: its group
must be an interface-local IPv6 multicast group, and port 0 (a port per run) needs a plant."""

from __future__ import annotations

import pytest

from ppcdm_ctrl.model.config_loader import ConfigError, load_model
from ppcdm_ctrl.model.params import UDP_MULTICAST_PORT, Rig, host_local_group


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
