"""``ppcdm run`` on a CAN adapter whose driver is not installed: one clear error at start, exit 1,
and the drives never enabled (nothing was sent: the bus is the first thing the master opens)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from daemon_harness import SCRUBBED_ENV
from shipped_config import RIG_FILE


@pytest.mark.parametrize(("interface", "channel"), [("pcan", "PCAN_USBBUS1"), ("kvaser", "0")])
def test_run_on_a_missing_driver_exits_1_with_one_error(
    tmp_path: Path, interface: str, channel: str
) -> None:
    cfg = yaml.safe_load(RIG_FILE.read_text())
    cfg["hal"]["bus"] = {"interface": interface, "channel": channel, "bitrate": 1_000_000}
    cfg["daemon"].update(
        record_dir=str(tmp_path / "rec"), status_socket=str(tmp_path / "st.sock"), autostart=True
    )
    config = tmp_path / "rig.yaml"
    config.write_text(yaml.safe_dump(cfg, sort_keys=False))
    env = {k: v for k, v in os.environ.items() if k not in SCRUBBED_ENV}
    run = subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli.main", "run", "--config", str(config)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
        env=env,
    )
    log = run.stdout + run.stderr
    assert run.returncode == 1, log
    errors = [line for line in log.splitlines() if " ERROR " in line or " CRITICAL " in line]
    assert len(errors) == 1, log
    assert f"cannot open CAN bus {interface}:{channel}: " in errors[0], log
    assert f"the {interface!r} interface's driver" in errors[0] or (
        f"is the {interface!r} driver and its vendor library installed" in errors[0]
    ), log
    assert "drives enabled" not in log and "-> PRETENSION" not in log, log
    # and it does not claim to have disabled drives it never reached
    assert "drives disabled" not in log, log
    assert "the HAL was never configured: nothing was sent to the drives" in log, log
