"""The rig daemon as a real process (``python -m ppcdm_ctrl.cli run --config <copy of
config/demo.yaml>``, the emulated rig on python-can's virtual bus in the same process):

* SIGTERM / SIGINT: a safe stop (ACTIVE -> STOPPING, the full stop ramp, STOPPING -> IDLE,
  drives disabled after the loop ended) and exit 0; a second signal during the stop is logged
  and does not shorten the ramp;
* SIGHUP: a valid tuning change is applied, an invalid or non-tuning one is refused with the
  reason and the key path, and the daemon keeps running on its config;
* the systemd unit file: ``systemd-analyze verify`` and the settings the issue asks for.
"""

from __future__ import annotations

import copy
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from ppcdm_ctrl.status import query

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "config" / "demo.yaml"
UNIT = REPO / "systemd" / "ppcdm.service"
SCRUBBED_ENV = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "JOURNAL_STREAM")
# The demo's 50 ms sensor-staleness limit trips on a loaded shared machine (measured: 3 of 4
# demo runs ended in SAFE at load average 2.5 on 2 CPUs); these tests are about signals and
# reloads, not the supervisor, so the sensors get more slack.
STALE_AFTER_S = 0.5
TRANSITION = re.compile(r"transition (-?[\d.]+) s (\w+) -> (\w+): (.*)$")
LONG_S = 120.0  # "forever": the test stops the daemon


# --- helpers ---------------------------------------------------------------------------------
class Listener:
    """A NOTIFY_SOCKET: an AF_UNIX datagram socket collecting [KEY=value, ...] lists."""

    def __init__(self, path: Path) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.05)
        self.messages: list[list[str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.messages.append(self.sock.recv(65536).decode().split("\n"))
            except TimeoutError:
                continue
            except OSError:
                return

    def wait_for(self, field: str, start: int = 0, timeout_s: float = 60.0, proc=None) -> int:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for i, fields in enumerate(list(self.messages)[start:], start):
                if any(f.startswith(field) for f in fields):
                    return i
            if proc is not None and proc.poll() is not None:
                break
            time.sleep(0.01)
        raise AssertionError(f"no {field} datagram within {timeout_s} s: {self.messages}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()


class DaemonProcess:
    """``python -m ppcdm_ctrl.cli run --config FILE`` with a NOTIFY_SOCKET listener and its log
    collected line by line."""

    def __init__(self, config: Path) -> None:
        self.listener = Listener(config.parent / "notify.sock")
        env = {k: v for k, v in os.environ.items() if k not in SCRUBBED_ENV}
        env["NOTIFY_SOCKET"] = str(config.parent / "notify.sock")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ppcdm_ctrl.cli", "run", "--config", str(config)],
            cwd=config.parent,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        self.listener.wait_for("READY=1", timeout_s=timeout_s, proc=self.proc)

    def count(self, text: str) -> int:
        return sum(text in line for line in list(self.lines))

    def wait_log(self, text: str, n: int = 1, timeout_s: float = 10.0) -> bool:
        """Wait until *text* is in *n* log lines; False on timeout or when the daemon exits."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.count(text) >= n:
                return True
            if self.proc.poll() is not None:
                self._reader.join(5.0)
                return self.count(text) >= n
            time.sleep(0.01)
        return False

    def wait(self, timeout_s: float = 30.0) -> int:
        rc = self.proc.wait(timeout_s)
        self._reader.join(5.0)
        return rc

    def log(self) -> str:
        return "\n".join(self.lines)

    def transitions(self) -> list[tuple[float, str, str, str]]:
        out = []
        for line in self.lines:
            m = TRANSITION.search(line)
            if m:
                out.append((float(m.group(1)), m.group(2), m.group(3), m.group(4)))
        return out

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.wait(10.0)
        self.listener.close()


def demo_config(tmp_path: Path, **daemon) -> dict:
    """config/demo.yaml with its recordings and status socket in *tmp_path*."""
    cfg = yaml.safe_load(DEMO.read_text())
    cfg["daemon"].update(
        record_dir=str(tmp_path / "rec"), status_socket=str(tmp_path / "status.sock")
    )
    cfg["daemon"].update(daemon)
    cfg["controller"]["limits"]["stale_after_s"] = STALE_AFTER_S
    return cfg


def write_config(path: Path, cfg: dict | str) -> Path:
    """Write atomically, as an editor or a deployment tool would."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(cfg if isinstance(cfg, str) else yaml.safe_dump(cfg, sort_keys=False))
    os.replace(tmp, path)
    return path


@pytest.fixture
def start_daemon(tmp_path):
    started: list[DaemonProcess] = []

    def start(cfg: dict) -> DaemonProcess:
        d = DaemonProcess(write_config(tmp_path / "rig.yaml", cfg))
        started.append(d)
        return d

    yield start
    for d in started:
        d.close()


def line_index(lines: list[str], text: str) -> int:
    for i, line in enumerate(lines):
        if text in line:
            return i
    raise AssertionError(f"{text!r} not in the log")


def check_safe_stop(d: DaemonProcess, cause: str, ramp_s: float) -> None:
    """The log of a safe stop: ACTIVE -> STOPPING (cause), the full ramp, STOPPING -> IDLE,
    then the drives disabled after the loop ended."""
    log = d.log()
    tr = d.transitions()
    pairs = [(a, b) for _, a, b, _ in tr]
    assert ("ACTIVE", "STOPPING") in pairs, tr
    assert pairs[-1] == ("STOPPING", "IDLE"), tr
    i_stop = pairs.index(("ACTIVE", "STOPPING"))
    assert tr[i_stop][3] == cause, tr
    assert not {"FAULT", "SAFE", "HOLD"} & {b for _, b in pairs}, tr
    ramp = tr[-1][0] - tr[i_stop][0]
    assert ramp_s - 0.002 <= ramp <= ramp_s + 0.1, f"stop ramp {ramp:.3f} s, want {ramp_s} s"
    ended = line_index(d.lines, "loop ended in IDLE")
    assert line_index(d.lines, "drives disabled") > ended
    assert "CRITICAL" not in log and "Traceback" not in log


# --- SIGTERM / SIGINT ---------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_stop_signal_is_a_safe_stop_and_exit_0(tmp_path, start_daemon, sig):
    d = start_daemon(demo_config(tmp_path, duration_s=LONG_S))
    d.wait_ready()
    time.sleep(0.5)
    t = time.monotonic()
    d.proc.send_signal(sig)
    rc = d.wait(30.0)
    took = time.monotonic() - t
    assert rc == 0, d.log()
    assert took < 15.0  # the unit's TimeoutStopSec
    check_safe_stop(d, f"{sig.name} received", ramp_s=1.0)
    assert "stop signals received" not in d.log()
    stops = [m for m in d.listener.messages if m[0] == "STOPPING=1"]
    assert stops[0] == ["STOPPING=1", f"STATUS=safe stop: {sig.name} received"]


@pytest.mark.parametrize(
    "sigs",
    [(signal.SIGTERM, signal.SIGTERM), (signal.SIGINT, signal.SIGINT)],
    ids=["SIGTERM-SIGTERM", "SIGINT-SIGINT"],
)
def test_a_second_signal_during_the_stop_does_not_skip_the_ramp(tmp_path, start_daemon, sigs):
    cfg = demo_config(tmp_path, duration_s=LONG_S)
    cfg["controller"]["stop_ramp_s"] = 1.5
    d = start_daemon(cfg)
    d.wait_ready()
    time.sleep(0.3)
    d.proc.send_signal(sigs[0])
    d.listener.wait_for("STOPPING=1", timeout_s=5.0, proc=d.proc)  # the stop has begun
    time.sleep(0.1)
    d.proc.send_signal(sigs[1])
    rc = d.wait(30.0)
    assert rc == 0, d.log()
    check_safe_stop(d, f"{sigs[0].name} received", ramp_s=1.5)
    assert "2 stop signals received; the safe stop was not cut short" in d.log()


# --- SIGHUP -----------------------------------------------------------------------------------
def _wait_status(path: Path, pred, timeout_s: float = 5.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        doc = query(path)
        if pred(doc) or time.monotonic() > deadline:
            return doc
        time.sleep(0.05)


def test_sighup_applies_valid_tuning_and_refuses_the_rest(tmp_path, start_daemon):
    base = demo_config(tmp_path, duration_s=LONG_S)
    cfg_path = tmp_path / "rig.yaml"
    sock = tmp_path / "status.sock"
    d = start_daemon(base)
    d.wait_ready()
    assert query(sock)["reloads"] == {"applied": 0, "refused": 0}

    def reload(cfg: dict | str, outcome: str, n: int) -> str:
        write_config(cfg_path, cfg)
        d.proc.send_signal(signal.SIGHUP)
        assert d.wait_log(outcome, n), d.log()
        assert d.proc.poll() is None, d.log()
        return [line for line in d.lines if outcome in line][n - 1]

    # 1. a changed gain: validated and applied between two ticks
    good = copy.deepcopy(base)
    good["controller"]["hold"]["stiffness_n_m"] = 700.0
    reload(good, "reload validated", 1)
    doc = _wait_status(sock, lambda s: s["reloads"]["applied"] == 1)
    assert doc["reloads"] == {"applied": 1, "refused": 0}
    assert doc["state"] == "ACTIVE"

    # 2. a gain out of its range: refused with the key path, the running config stays
    bad = copy.deepcopy(good)
    bad["controller"]["hold"]["stiffness_n_m"] = 2.0e6
    line = reload(bad, "reload refused", 1)
    assert "controller.hold.stiffness_n_m" in line and "2000000" in line, line
    doc = _wait_status(sock, lambda s: s["reloads"]["refused"] == 1)
    assert doc["reloads"] == {"applied": 1, "refused": 1}
    assert doc["state"] == "ACTIVE"

    # 3. crane geometry is not tuning: refused, restart needed
    geo = copy.deepcopy(good)
    geo["crane"]["boom_length_m"] = 1.3
    line = reload(geo, "reload refused", 2)
    assert "crane" in line and "restart" in line, line

    # 4. the loop rate cannot change while running: refused, still 200 Hz
    rate = copy.deepcopy(good)
    rate["controller"]["rate_hz"] = 100.0
    line = reload(rate, "reload refused", 3)
    assert "controller.rate_hz" in line, line

    # 5. a broken file: refused
    line = reload("controller: [unclosed\n", "reload refused", 4)
    assert "YAML" in line, line

    # 6. limits and filter noise within their bounds: applied
    lim = copy.deepcopy(good)
    lim["controller"]["limits"]["t_max_n"] = 280.0
    lim["controller"]["estimator"]["sigma_meas_deg"] = 0.08
    reload(lim, "reload validated", 2)
    doc = _wait_status(sock, lambda s: s["reloads"]["applied"] == 2)
    assert doc["reloads"] == {"applied": 2, "refused": 4}
    assert doc["state"] == "ACTIVE"
    assert doc["rate_hz"] == pytest.approx(200.0)
    assert doc["law"] == "hold"

    d.proc.send_signal(signal.SIGTERM)
    assert d.wait(30.0) == 0, d.log()
    check_safe_stop(d, "SIGTERM received", ramp_s=1.0)
    # every SIGHUP: RELOADING=1 then READY=1 (tuning reloaded, or reload refused)
    rel = [m[0] for m in d.listener.messages if m[0] in ("RELOADING=1", "READY=1")]
    assert rel == ["READY=1"] + ["RELOADING=1", "READY=1"] * 6, rel


@pytest.mark.parametrize(
    "limits",
    [
        {"t_min_n": 200.0, "t_max_n": 100.0},  # each in range, together impossible
        {"t_pre_n": 290.0},  # above t_max - headroom
        {"t_pre_n": 5.0},  # below t_min
    ],
    ids=["t_min-above-t_max", "t_pre-above-t_max", "t_pre-below-t_min"],
)
def test_a_reload_with_inconsistent_limits_is_refused_and_the_daemon_keeps_running(
    tmp_path, start_daemon, limits
):
    """Each value is within its own range, the set is not: the reload must be refused in the
    helper thread, not 'validated' and then fail inside the tick."""
    base = demo_config(tmp_path, duration_s=LONG_S)
    d = start_daemon(base)
    d.wait_ready()
    bad = copy.deepcopy(base)
    bad["controller"]["limits"].update(limits)
    write_config(tmp_path / "rig.yaml", bad)
    d.proc.send_signal(signal.SIGHUP)
    refused = d.wait_log("reload refused", 1, timeout_s=5.0)
    time.sleep(0.5)
    assert refused and d.proc.poll() is None, d.log()
    assert "reload validated" not in d.log()
    doc = query(tmp_path / "status.sock")
    assert doc["reloads"] == {"applied": 0, "refused": 1}
    assert doc["state"] == "ACTIVE"
    d.proc.send_signal(signal.SIGTERM)
    assert d.wait(30.0) == 0, d.log()


def test_an_invalid_config_is_refused_before_the_drives_are_enabled(tmp_path):
    cfg = demo_config(tmp_path, duration_s=1.0)
    cfg["controller"]["hold"]["stiffness_n_m"] = -1.0
    path = write_config(tmp_path / "rig.yaml", cfg)
    r = subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "run", "--config", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert "controller.hold.stiffness_n_m" in r.stderr
    assert "drives enabled" not in r.stderr


def test_a_start_that_fails_after_enabling_the_drives_disables_them(tmp_path):
    cfg = demo_config(tmp_path, duration_s=1.0, status_group="no-such-group-ppcdm")
    path = write_config(tmp_path / "rig.yaml", cfg)
    r = subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "run", "--config", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode != 0
    assert "drives enabled" not in r.stderr or "drives disabled" in r.stderr, r.stderr


# --- the systemd unit file ------------------------------------------------------------------------
def _unit_settings(text: str) -> dict[str, dict[str, list[str]]]:
    sections: dict[str, dict[str, list[str]]] = {}
    current = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], {})
            continue
        key, _, value = line.partition("=")
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


def _verify(unit: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("systemd-analyze")
    assert exe, "systemd-analyze is missing (Debian: apt-get install systemd)"
    return subprocess.run([exe, "verify", str(unit)], capture_output=True, text=True, timeout=60)


def test_unit_file_passes_systemd_analyze_verify(tmp_path):
    """A copy whose ExecStart is this venv's ``ppcdm`` (the installed /opt/ppcdm is not here)."""
    ppcdm = Path(sys.executable).with_name("ppcdm")
    assert ppcdm.is_file()
    text = UNIT.read_text()
    assert "ExecStart=/opt/ppcdm/.venv/bin/ppcdm " in text
    unit = tmp_path / "ppcdm.service"
    unit.write_text(text.replace("/opt/ppcdm/.venv/bin/ppcdm ", f"{ppcdm} "))
    r = _verify(unit)
    # verify exits 0 on settings it ignores; they are reported on stderr, so that must be empty
    assert r.returncode == 0 and r.stderr.strip() == "" and r.stdout.strip() == "", r
    # ... which the check notices: a misspelt setting in a copy
    broken = tmp_path / "broken" / "ppcdm.service"
    broken.parent.mkdir()
    broken.write_text(unit.read_text().replace("Type=notify", "Type=notfy"))
    assert "notfy" in _verify(broken).stderr


def test_unit_file_settings():
    s = _unit_settings(UNIT.read_text())
    svc = s["Service"]

    def one(key: str) -> str:
        assert key in svc, f"{key}= missing"
        return svc[key][-1]

    assert one("Type") == "notify"
    assert one("NotifyAccess") in ("main", "exec")  # the loop sends from the main process
    wd = re.fullmatch(r"(\d+(?:\.\d+)?)\s*(ms|s)?", one("WatchdogSec"))
    assert wd and float(wd.group(1)) > 0
    assert one("Restart") == "on-failure"
    assert "-HUP" in one("ExecReload") or "SIGHUP" in one("ExecReload")
    if "KillSignal" in svc:
        assert one("KillSignal") == "SIGTERM"
    stop = re.fullmatch(r"(\d+)s?", one("TimeoutStopSec"))
    assert stop and int(stop.group(1)) >= 5  # room for the stop ramp
    # real time: SCHED_FIFO at the configured priority and locked memory are allowed
    rig = yaml.safe_load((REPO / "config" / "rig.yaml").read_text())
    prio = rig.get("daemon", {}).get("realtime", {}).get("priority", 80)
    assert int(one("LimitRTPRIO")) >= prio
    assert one("LimitMEMLOCK") == "infinity"
    if "RestrictRealtime" in svc:  # RestrictRealtime=yes would forbid SCHED_FIFO
        assert one("RestrictRealtime") in ("no", "false")
    assert "MemoryDenyWriteExecute" not in svc  # numba's JIT needs W+X pages
    # sandboxing
    assert one("NoNewPrivileges") in ("yes", "true")
    assert one("ProtectSystem") in ("strict", "full", "yes", "true")
    assert one("ProtectHome") in ("yes", "true", "read-only", "tmpfs")
    assert one("PrivateTmp") in ("yes", "true")
    families = " ".join(svc["RestrictAddressFamilies"]).split()
    assert set(families) == {"AF_CAN", "AF_UNIX"}, families
    assert one("IPAddressDeny") == "any"
