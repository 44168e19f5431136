"""The rig daemon as operators use it: disarmed until `ppcdm arm`, `ppcdm stop` leaves it up and
disarmed, a SAFE state stays latched until `ppcdm reset` (also across a restart and after
kill -9), and one daemon per rig. Real daemon processes against the demo's emulated rig."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from daemon_harness import REPO, DaemonProcess, demo_config, write_config

from ppcdm_ctrl.runtime.control_socket import request
from ppcdm_ctrl.runtime.latch import LATCH_FILE

EMERGENCY_AT_S = 1.5  # a drive emergency this long after the plant starts: FAULT -> SAFE


def _config(tmp_path: Path, *, scenario: str | None = None, **daemon) -> Path:
    cfg = demo_config(tmp_path, duration_s=None, **daemon)
    if scenario is not None:
        cfg["plant"]["scenario"] = scenario
    return write_config(tmp_path / "rig.yaml", cfg)


def _emergency_scenario(tmp_path: Path, base: str = "table4-5deg") -> str:
    """*base* with drive 2 raising an emergency for 0.3 s (``push`` without its push: a still
    ship, for a test that arms again: arming into a swinging payload can slacken a cable, see
    docs/operations.md)."""
    doc = yaml.safe_load((REPO / "config" / "scenarios" / f"{base}.yaml").read_text())
    doc.pop("push", None)
    doc["device_faults"] = [
        {"kind": "emergency", "node": 2, "start_s": EMERGENCY_AT_S, "duration_s": 0.3}
    ]
    doc["duration_s"] = 600.0
    path = tmp_path / "emergency.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def _ppcdm(config: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", *args, "--config", str(config)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=config.parent,
    )


def _status(tmp_path: Path) -> dict:
    return request(tmp_path / "status.sock", "status")


def _wait_status(tmp_path: Path, done, timeout_s: float = 30.0) -> dict:
    deadline = time.monotonic() + timeout_s
    doc: dict = {}
    while time.monotonic() < deadline:
        try:
            doc = _status(tmp_path)
        except OSError:
            doc = {}
        if doc and done(doc):
            return doc
        time.sleep(0.05)
    raise AssertionError(f"status never as expected within {timeout_s} s: {doc}")


def test_disarmed_until_arm_and_stop_leaves_it_running_disarmed(tmp_path):
    # a still ship: armed from rest (arming into a 6 deg swing slackens a cable: see the note in
    # docs/operations.md)
    config = _config(tmp_path, scenario="push", autostart=False)
    d = DaemonProcess(config, notify_socket=tmp_path / "notify")
    try:
        d.wait_ready()  # READY once it runs disarmed
        doc = _status(tmp_path)
        assert doc["state"] == "IDLE" and doc["armed"] is False and doc["latched"] is False
        assert d.count("PRETENSION") == 0
        armed = _ppcdm(config, "arm")
        assert armed.returncode == 0, armed.stderr + d.log()
        _wait_status(tmp_path, lambda s: s["state"] == "ACTIVE" and s["armed"])
        again = _ppcdm(config, "arm")
        assert again.returncode == 1 and "already armed" in again.stderr
        stopped = _ppcdm(config, "stop")
        assert stopped.returncode == 0, stopped.stderr + d.log()
        assert "drives disabled" in stopped.stdout
        doc = _wait_status(tmp_path, lambda s: s["state"] == "IDLE")
        assert doc["armed"] is False and d.proc.poll() is None  # still up, disarmed
        assert "operator stop by" in d.log()
        d.proc.terminate()
        assert d.wait() == 0, d.log()
    finally:
        d.close()


def test_safe_stays_latched_across_a_restart_until_an_operator_resets_it(tmp_path):
    config = _config(tmp_path, scenario=_emergency_scenario(tmp_path), autostart=True)
    d = DaemonProcess(config, notify_socket=tmp_path / "notify")
    try:
        doc = _wait_status(tmp_path, lambda s: s.get("state") == "SAFE", 60.0)
        assert doc["latched"] and "emergency" in doc["latch_cause"], doc
        _wait_status(tmp_path, lambda s: s["latch"] is not None, 5.0)  # written by a thread
        latch = json.loads((tmp_path / "rec" / LATCH_FILE).read_text())
        assert "emergency" in latch["cause"]
        time.sleep(1.0)  # SAFE holds: no way back by itself
        assert _status(tmp_path)["state"] == "SAFE"
        refused = _ppcdm(config, "arm")
        assert refused.returncode == 1 and "latched" in refused.stderr
        d.proc.terminate()
        d.wait()
    finally:
        d.close()
    # the restart (autostart on; a rig whose drive has been repaired: no fault scheduled) comes
    # up disarmed: the latch is on disk
    config = _config(tmp_path, scenario="push", autostart=True)
    d = DaemonProcess(config, notify_socket=tmp_path / "notify2")
    try:
        d.wait_ready()
        doc = _status(tmp_path)
        assert doc["armed"] is False and doc["latched"] is True, doc
        assert d.count("PRETENSION") == 0
        reset = _ppcdm(config, "reset")
        assert reset.returncode == 0, reset.stderr + d.log()
        assert not (tmp_path / "rec" / LATCH_FILE).exists()
        armed = _ppcdm(config, "arm")
        assert armed.returncode == 0, armed.stderr + d.log()
        _wait_status(tmp_path, lambda s: s["state"] == "ACTIVE" and s["armed"])
    finally:
        d.close()


def test_kill_9_comes_back_disarmed_and_a_second_daemon_is_refused(tmp_path):
    config = _config(tmp_path, autostart=True)
    d = DaemonProcess(config, notify_socket=tmp_path / "notify")
    try:
        d.wait_ready()
        assert _status(tmp_path)["state"] == "ACTIVE"
        second = subprocess.run(
            [sys.executable, "-m", "ppcdm_ctrl.cli", "run", "--config", str(config)],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=tmp_path,
        )
        assert second.returncode == 1, second.stderr
        assert f"pid {d.proc.pid}" in second.stderr
        assert _status(tmp_path)["state"] == "ACTIVE"  # the first one did not notice
    finally:
        d.kill()  # SIGKILL: no safe stop, the run marker stays
    d = DaemonProcess(config, notify_socket=tmp_path / "notify2")
    try:
        d.wait_ready()
        doc = _status(tmp_path)
        assert doc["armed"] is False and doc["latched"] is True, doc
        assert "without its safe stop" in doc["latch_cause"]
        time.sleep(0.5)
        assert d.count("PRETENSION") == 0 and d.count("drives enabled") == 0
    finally:
        d.close()


@pytest.mark.parametrize("what", ["socket is a regular file", "record_dir unusable"])
def test_a_start_that_cannot_be_safe_is_refused_before_the_drives(tmp_path, what):
    (tmp_path / "plain").write_text("keep me")
    if what == "socket is a regular file":
        config = _config(tmp_path, status_socket=str(tmp_path / "plain"))
        expect = "not a socket"
    else:
        config = _config(tmp_path, record_dir=str(tmp_path / "plain" / "rec"))
        expect = "plain"
    proc = subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "run", "--config", str(config)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 1 and "not started" in proc.stderr and expect in proc.stderr
    assert "drives enabled" not in proc.stderr
    assert (tmp_path / "plain").read_text() == "keep me"


def test_reset_of_safe_in_the_running_daemon_then_arm_runs_again(tmp_path):
    """SAFE -> `ppcdm reset` (IDLE, drives disabled, latch cleared) -> `ppcdm arm`: the drive
    that faulted is fault-reset on that arm and the rig runs again (judged on fresh drive
    data, not on what the bus said before the reset)."""
    config = _config(tmp_path, scenario=_emergency_scenario(tmp_path, "push"), autostart=True)
    d = DaemonProcess(config, notify_socket=tmp_path / "notify")
    try:
        _wait_status(tmp_path, lambda s: s.get("state") == "SAFE" and s["latch"], 60.0)
        reset = _ppcdm(config, "reset")
        assert reset.returncode == 0, reset.stderr + d.log()
        doc = _status(tmp_path)
        assert doc["state"] == "IDLE" and not doc["armed"] and not doc["latched"], doc
        armed = _ppcdm(config, "arm")
        assert armed.returncode == 0, armed.stderr + d.log()
        doc = _wait_status(tmp_path, lambda s: s["state"] in ("ACTIVE", "SAFE"))
        assert doc["state"] == "ACTIVE", doc
        assert d.count("reset by operator") == 1
    finally:
        d.close()
