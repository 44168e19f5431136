"""``ppcdm status``: the running daemon's state from its local unix socket (a real ``ppcdm run``
subprocess on the demo config), the socket's mode, who may read and command (peer credentials),
and the messages when no daemon answers."""

from __future__ import annotations

import grp
import json
import os
import pwd
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml
from daemon_harness import DaemonProcess, write_demo_config

IS_ROOT = os.geteuid() == 0
SYSTEM_PYTHON = shutil.which("python3", path="/usr/bin:/bin")


def ppcdm(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", *args],
        capture_output=True,
        text=True,
        timeout=30,
        **kw,
    )


def _status_group() -> str:
    """A group other than our primary one and than user nobody's (root), else our own."""
    if IS_ROOT:
        try:
            nobody_gid = pwd.getpwnam("nobody").pw_gid
        except KeyError:
            nobody_gid = -1
        for name in ("daemon", "adm", "nogroup"):
            try:
                if grp.getgrnam(name).gr_gid != nobody_gid:
                    return name
            except KeyError:
                continue
    return grp.getgrgid(os.getgid()).gr_name


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    """A running daemon (long duration), stopped with SIGTERM at the end of the module. Its
    status socket is in a world-traversable directory so that the permission check below is
    the socket file's own mode, not its directory's."""
    tmp = tmp_path_factory.mktemp("status")
    sock_dir = Path(tempfile.mkdtemp(prefix="ppcdm-st-"))
    sock_dir.chmod(0o755)
    group = _status_group()
    cfg_path = write_demo_config(
        tmp,
        status_socket=str(sock_dir / "status.sock"),
        status_group=group,
        duration_s=120.0,
    )
    d = DaemonProcess(cfg_path)
    sock = sock_dir / "status.sock"
    info = SimpleNamespace(proc=d.proc, lines=d.lines, sock=sock, cfg=cfg_path, group=group)
    try:
        deadline = time.monotonic() + 60.0
        while True:  # up once the status says ACTIVE
            assert d.proc.poll() is None, d.log()
            r = ppcdm("status", "--socket", str(sock), "--json") if sock.exists() else None
            if r is not None and r.returncode == 0 and json.loads(r.stdout)["state"] == "ACTIVE":
                break
            assert time.monotonic() < deadline, d.log()
            time.sleep(0.2)
        yield info
        d.proc.send_signal(signal.SIGTERM)
        assert d.wait(30) == 0, d.log()
        assert not sock.exists()  # removed on a clean exit
    finally:
        d.kill()
        shutil.rmtree(sock_dir, ignore_errors=True)


def test_status_json_while_running(daemon):
    r = ppcdm("status", "--socket", str(daemon.sock), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["state"] == "ACTIVE", doc["transitions"]
    assert doc["law"] == "hold"
    assert doc["rate_hz"] == pytest.approx(200.0)
    assert doc["ticks"] > 0 and doc["overruns"] >= 0 and doc["skipped_cycles"] >= 0
    assert doc["uptime_s"] > 0
    assert set(doc["latency_us"]) == {"p50", "p99", "p999", "max"}
    assert 0 <= doc["latency_us"]["p50"] <= doc["latency_us"]["p99"] <= doc["latency_us"]["max"]
    assert set(doc["compute_us"]) == {"p50", "p99", "max"}
    assert len(doc["tension_n"]) == 3 and all(5 < t < 300 for t in doc["tension_n"])
    assert doc["lift_tension_n"] > 0
    assert len(doc["swing_deg"]) == 2
    assert doc["active_faults"] == []
    assert any("PRETENSION->ACTIVE" in t for t in doc["transitions"])
    assert doc["recorded"] > 0 and doc["dropped"] >= 0
    assert doc["reloads"] == {"applied": 0, "refused": 0}


def test_status_is_live(daemon):
    """Two answers 0.5 s apart: the loop has ticked in between, and no faster than its rate
    (its grid cycles, run or skipped, within the daemon's own uptime difference). No count of
    ticks per wall second: a loaded machine stalls the loop (it then skips cycles)."""
    a = json.loads(ppcdm("status", "--socket", str(daemon.sock), "--json").stdout)
    time.sleep(0.5)
    b = json.loads(ppcdm("status", "--socket", str(daemon.sock), "--json").stdout)
    assert b["uptime_s"] - a["uptime_s"] >= 0.5
    assert b["ticks"] > a["ticks"]
    cycles = (b["ticks"] + b["skipped_cycles"]) - (a["ticks"] + a["skipped_cycles"])
    assert cycles <= (b["uptime_s"] - a["uptime_s"]) * b["rate_hz"] + 2, (a, b)


def test_status_human_readable(daemon):
    r = ppcdm("status", "--socket", str(daemon.sock))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert out.startswith("state        ACTIVE")
    for label in ("uptime", "loop ", "wake-up", "tick time", "tensions", "swing", "recording"):
        assert f"\n{label}" in out, out
    assert "200.0 Hz target" in out


def test_status_socket_from_the_config(daemon):
    r = ppcdm("status", "--config", str(daemon.cfg), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["state"] == "ACTIVE", doc["transitions"]


def test_the_socket_is_reachable_and_authorised_by_peer_credentials(daemon):
    st = daemon.sock.stat()
    assert stat.S_ISSOCK(st.st_mode)
    assert stat.S_IMODE(st.st_mode) == 0o666, oct(st.st_mode)  # who may ask: SO_PEERCRED
    assert st.st_uid == os.geteuid()


@pytest.mark.skipif(not IS_ROOT, reason="needs root to run the client as another user")
@pytest.mark.skipif(SYSTEM_PYTHON is None, reason="no /usr/bin/python3 for the other user")
def test_only_the_status_group_may_read_and_nobody_else_may_command(daemon):
    """Another user outside the status group is answered with a refusal; the same user in the
    group (its process's supplementary group) gets the document, and may still not arm, stop
    or reset (no operator group configured). (The client is the system python: the venv may
    not be readable by them.)"""
    try:
        pwd.getpwnam("nobody")
    except KeyError:
        pytest.skip("no user 'nobody'")
    probe = (
        "import socket, sys\n"
        "s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)\n"
        "s.connect(sys.argv[1])\n"
        's.sendall((\'{"command": "%s"}\\n\' % sys.argv[2]).encode())\n'
        "print(s.recv(200).decode(errors='replace'))\n"
    )
    other_gid = grp.getgrnam(daemon.group).gr_gid
    outsider_group = next(
        g.gr_name for g in grp.getgrall() if g.gr_gid not in (other_gid, 0) and g.gr_name
    )

    def ask(command: str, extra_groups: list[str]) -> str:
        r = subprocess.run(
            [SYSTEM_PYTHON, "-c", probe, str(daemon.sock), command],
            capture_output=True,
            text=True,
            timeout=30,
            user="nobody",
            group=outsider_group,
            extra_groups=extra_groups,
            cwd="/",
        )
        assert r.returncode == 0, r
        return r.stdout

    assert "may not status" in ask("status", [])
    assert ask("status", [daemon.group]).startswith('{"state"')
    for command in ("arm", "stop", "reset", "reload"):
        assert "may not " + command in ask(command, [daemon.group])


def test_no_daemon_exit_1_with_a_message(tmp_path, demo_cfg):
    path = tmp_path / "nobody-here.sock"
    r = ppcdm("status", "--socket", str(path))
    assert r.returncode == 1
    assert r.stdout == ""
    assert f"no ppcdm daemon answers on {path}" in r.stderr
    assert "Traceback" not in r.stderr
    # the same with --json, and with the socket taken from a config file
    assert ppcdm("status", "--socket", str(path), "--json").returncode == 1
    cfg = demo_cfg(status_socket=str(path))
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump(cfg))
    r = ppcdm("status", "--config", str(tmp_path / "rig.yaml"))
    assert r.returncode == 1 and "no ppcdm daemon answers" in r.stderr


def test_a_stale_socket_file_is_no_daemon(tmp_path):
    """What a killed daemon leaves behind: the socket file, nobody listening."""
    path = tmp_path / "stale.sock"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(path))
    s.close()
    assert path.is_socket()
    r = ppcdm("status", "--socket", str(path))
    assert r.returncode == 1
    assert "no ppcdm daemon answers" in r.stderr and "refused" in r.stderr.lower()
