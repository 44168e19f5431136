"""The demo's emulated rig in a child process (``hal.bus.interface: udp_multicast``): started
by the daemon on a port of the run's own, stopped and reaped at the end, its truth summarised by
the daemon; it also stops when the daemon dies. The daemon runs as a real process (the harness
of tests/support)."""

from __future__ import annotations

import os
import re
import signal
import socket
import time

import pytest
from daemon_harness import DaemonProcess, demo_config, write_config

from ppcdm_ctrl.tools.demo_plant import free_udp_port

GROUP = "ff11::7070:6364"
CHILD = re.compile(r"emulated rig in process (\d+) on udp_multicast:\[([0-9a-f:]+)\]:(\d+)")
START_S = 180.0  # two interpreters importing the simulator on a loaded machine


def child_config(tmp_path, **daemon) -> dict:
    cfg = demo_config(tmp_path, **daemon)
    cfg["hal"]["bus"] = {"interface": "udp_multicast", "channel": GROUP, "port": 0}
    return cfg


def gone(pid: int) -> bool:
    """No such process, or only its zombie (reaped by whoever adopted it)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def wait_gone(pid: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if gone(pid):
            return True
        time.sleep(0.05)
    return gone(pid)


def test_the_rig_runs_in_a_child_process_that_is_reaped_at_the_end(tmp_path):
    path = write_config(tmp_path / "rig.yaml", child_config(tmp_path, duration_s=2.0))
    d = DaemonProcess(path)
    try:
        rc = d.wait(START_S)
    finally:
        d.close()
    log = d.log()
    assert rc == 0, log
    m = CHILD.search(log)
    assert m, log
    pid, group, port = int(m.group(1)), m.group(2), int(m.group(3))
    assert group == GROUP and 1 <= port <= 65535  # port 0 in the config: one picked for the run
    assert pid != d.proc.pid
    assert "loop ended in IDLE" in log
    assert "emulated rig while ACTIVE" in log  # the child's truth, summarised by the daemon
    assert "ppcdm plant: table4-5deg" in log  # the child's own lines reach the daemon's log
    assert gone(pid)  # the daemon waited for it
    assert "Traceback" not in log


def test_the_child_stops_when_the_daemon_is_killed(tmp_path):
    path = write_config(tmp_path / "rig.yaml", child_config(tmp_path, duration_s=120.0))
    d = DaemonProcess(path)
    try:
        d.expect_log("drives enabled", timeout_s=START_S)
        pid = int(CHILD.search(d.log()).group(1))
        assert not gone(pid)
        os.kill(d.proc.pid, signal.SIGKILL)  # no clean-up in the daemon: the pipe closes
        assert wait_gone(pid, 30.0), f"plant process {pid} still running after the daemon died"
    finally:
        d.close()


def test_free_udp_port_is_a_port_we_can_bind():
    """The port handed to a run is one this host lets a new socket bind (as the plant's and the
    daemon's udp_multicast buses then do)."""
    port = free_udp_port()
    assert 1 <= port <= 65535
    with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as s:
        s.bind(("::", port))  # raises if the port were taken
        assert s.getsockname()[1] == port


@pytest.mark.slow
def test_two_demos_at_once_do_not_hear_each_other(tmp_path):
    """Two daemons with their children at once, each on the port it picked: both end in IDLE
    (a daemon hearing the other's rig would see its nodes twice, or SYNCs it did not send)."""
    runs = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        cfg = child_config(tmp_path / name, duration_s=3.0)
        runs.append(DaemonProcess(write_config(tmp_path / name / "rig.yaml", cfg)))
    try:
        rcs = [d.wait(START_S) for d in runs]
    finally:
        for d in runs:
            d.close()
    logs = [d.log() for d in runs]
    assert rcs == [0, 0], logs
    ports = {CHILD.search(log).group(3) for log in logs}
    assert len(ports) == 2, ports
    for log in logs:
        assert "loop ended in IDLE" in log, log


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_the_whole_group_leaves_the_rig_running_through_the_safe_stop(tmp_path, sig):
    """Ctrl-C in a terminal signals the whole process group, and systemd's stop the whole
    cgroup: the child must keep the rig running while the daemon ramps down (it used to stop at
    once, the load cells went stale mid-ramp and the daemon ended SAFE, exit 1)."""
    path = write_config(tmp_path / "rig.yaml", child_config(tmp_path, duration_s=120.0))
    d = DaemonProcess(path)  # the daemon leads its own process group
    try:
        d.expect_log("transition", timeout_s=START_S)
        d.expect_log("PRETENSION -> ACTIVE", timeout_s=30.0)
        pid = int(CHILD.search(d.log()).group(1))
        group = os.getpgid(d.proc.pid)
        assert group == d.proc.pid != os.getpgid(0)  # the daemon's own group, not the test's
        os.killpg(group, sig)  # the terminal's Ctrl-C / systemd's stop: every process ...
        if os.getpgid(pid) != group:
            os.kill(pid, sig)  # ... of the group or, for systemd, of the cgroup
        rc = d.wait(60.0)
    finally:
        d.close()
    log = d.log()
    assert rc == 0, log
    assert "STOPPING -> IDLE" in log and "SAFE" not in log, log
    assert wait_gone(pid, 30.0)
