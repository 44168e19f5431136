"""systemd/ppcdm-view.service: it passes ``systemd-analyze verify`` with nothing reported, runs
unprivileged after the daemon, serves read-only on loopback only, and its sandbox's exposure
(``systemd-analyze security --offline``) is at most 2.5, as the daemon's."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

from shipped_config import REPO

UNIT = REPO / "systemd" / "ppcdm-view.service"
MAX_EXPOSURE = 2.5


def _analyze(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("systemd-analyze")
    assert exe, "systemd-analyze is missing (Debian: apt-get install systemd)"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=60)


def _local_copy(tmp_path: Path) -> Path:
    """The unit with this venv's ``ppcdm`` (the installed /opt/ppcdm is not here)."""
    text = UNIT.read_text()
    assert "ExecStart=/opt/ppcdm/.venv/bin/ppcdm view " in text
    unit = tmp_path / "ppcdm-view.service"
    unit.write_text(
        text.replace("/opt/ppcdm/.venv/bin/ppcdm ", f"{Path(sys.executable).parent}/ppcdm ")
    )
    return unit


def _settings() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for raw in UNIT.read_text().splitlines():
        line = raw.strip()
        if line and not line.startswith(("#", ";", "[")):
            key, _, value = line.partition("=")
            out.setdefault(key, []).append(value)
    return out


def test_the_view_unit_passes_verify(tmp_path):
    r = _analyze("verify", str(_local_copy(tmp_path)))
    assert r.returncode == 0 and r.stderr.strip() == "" and r.stdout.strip() == "", r


def test_the_view_unit_is_unprivileged_read_only_and_loopback_only():
    s = _settings()
    assert s["After"] == ["ppcdm.service"]
    assert "Requires" not in s and "BindsTo" not in s  # it never starts or stops the daemon
    assert s["User"][-1] not in ("root", "ppcdm") and s["CapabilityBoundingSet"] == [""]
    start = s["ExecStart"][-1].split()
    assert start[start.index("--listen") + 1].startswith("127.0.0.1:")
    assert "--read-only" in start
    assert s["IPAddressDeny"] == ["any"] and s["IPAddressAllow"] == ["localhost"]
    assert s["NoNewPrivileges"] == ["yes"] and s["ProtectSystem"] == ["strict"]


def test_the_view_units_exposure_is_low(tmp_path):
    r = _analyze("security", "--offline=yes", str(_local_copy(tmp_path)))
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", r.stdout)
    assert m, r.stdout + r.stderr
    assert float(m.group(1)) <= MAX_EXPOSURE, r.stdout
