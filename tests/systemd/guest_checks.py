"""Runs inside a systemd guest (``../shared/tools/systemd-guest``; test_unit.py starts it as
root): installs ppcdm.service the documented way with the demo's drop-in, drives the daemon with
systemctl and ``ppcdm``, and writes what it saw to ``OUT/results.json``, one entry per check,
each with the unit's journal over that check. The assertions are the host side's (test_unit.py),
so that each check passes or fails on its own and prints its journal.

    python guest_checks.py REPO OUT

One daemon serves the checks in this order (each leaves it as the next expects): start (a),
reload (b), operator access, second instance (f), stop (c); then one each for the SAFE state
(d) and kill -9 (e); then the sandbox's exposure, the rig's unit without the demo drop-in, and
with the rig's can0 drop-in; last the read-only view's unit beside a running daemon.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import yaml

UNIT = "ppcdm"
CONFIG = Path("/etc/ppcdm/rig.yaml")
SCENARIO_DIR = Path("/etc/ppcdm/scenarios")
SOCKET = "/run/ppcdm/status.sock"
STATE_DIR = "/var/lib/ppcdm"
RECORD_DIR = f"{STATE_DIR}/recordings"
RIG_UNIT = "ppcdm-rig"
RIG_CONFIG = Path("/etc/ppcdm/rig-can0.yaml")
PPCDM = "/opt/ppcdm/.venv/bin/ppcdm"
OPERATOR_GROUP = "ppcdm-op"  # as docs/systemd.md makes it
NUMBA_CACHE_DIR = "/var/cache/ppcdm/numba"  # as the demo's drop-in sets it
# the plant's scenario runs this long (plant time): longer than any daemon run here, so that the
# emulated rig never reaches its end under a check; its truth record grows with it (~0.25 MB/s)
SCENARIO_S = 240.0
VIEW_UNIT = "ppcdm-view"
VIEW_URL = "http://127.0.0.1:8050"
FAULT_NODE = 1  # drive 1 falls silent under check (d): heartbeat lost -> FAULT -> SAFE
FAULT_START_S = 4.0
FAULT_DURATION_S = 3.0


def sh(*cmd: str, timeout: float = 60.0, env: dict[str, str] | None = None) -> dict:
    """Run *cmd*; its exit status, output and run time (rc None: killed at *timeout*, with its
    whole process group, so nothing it started outlives it)."""
    t0 = time.monotonic()
    p = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env,
    )
    try:
        out, err = p.communicate(timeout=timeout)
        rc: int | None = p.returncode
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        rc = None
    return {"cmd": list(cmd), "rc": rc, "out": out, "err": err, "s": time.monotonic() - t0}


def show(*props: str) -> dict[str, str]:
    """``systemctl show`` properties of the unit."""
    out = sh("systemctl", "show", UNIT, "-p", ",".join(props))["out"]
    return dict(line.split("=", 1) for line in out.splitlines() if "=" in line)


def main_pid() -> int:
    return int(show("MainPID")["MainPID"])


def status() -> dict:
    """The daemon's status document straight off its socket (as root), or the failure under
    ``error``: cheap enough to poll, where a ``ppcdm status`` per poll starts a python each
    time, and that CPU is what the daemon's tight timing lacks on a busy machine."""
    from ppcdm_ctrl.runtime.status import query

    try:
        return query(SOCKET)
    except (OSError, ValueError) as exc:
        return {"error": repr(exc)}


def status_cli() -> dict:
    """``ppcdm status --json`` as root: the document, or the command's outcome under ``error``."""
    r = sh(PPCDM, "status", "--socket", SOCKET, "--json", timeout=30)
    if r["rc"] != 0:
        return {"error": r}
    return json.loads(r["out"])


def command(name: str) -> dict:
    """An operator command (``ppcdm arm|stop|reset|reload``) against the installed config."""
    return sh(PPCDM, name, "--config", str(CONFIG), timeout=30)


def wait_for(pred: Callable[[], object], timeout_s: float, step_s: float = 0.25) -> object:
    """Poll *pred* until it returns something true, or *timeout_s*; its last value."""
    end = time.monotonic() + timeout_s
    while True:
        value = pred()
        if value or time.monotonic() >= end:
            return value
        time.sleep(step_s)


def cursor() -> str:
    """The whole journal's position now (its last entry), for ``--after-cursor``."""
    sh("journalctl", "--sync")
    out = sh("journalctl", "-n", "1", "--show-cursor", "--no-pager", "-o", "cat")["out"]
    for line in out.splitlines():
        if line.startswith("-- cursor: "):
            return line.removeprefix("-- cursor: ")
    return ""


def journal(after: str = "") -> str:
    """The unit's journal (after *after*, a cursor), systemd's lines included."""
    sh("journalctl", "--sync")
    args = ["journalctl", "-u", UNIT, "--no-pager", "-o", "short-monotonic"]
    if after:
        args += ["--after-cursor", after]
    return sh(*args)["out"]


def write_config(*, faulty: bool = False, edit: Callable[[dict], None] | None = None) -> dict:
    """/etc/ppcdm/rig.yaml: the demo's config running until stopped, recording and keeping its
    state under the unit's StateDirectory, on a long copy of its scenario (with drive 1 falling
    silent when *faulty*); *edit* changes the result before it is written."""
    repo = Path(sys.argv[1])
    cfg = yaml.safe_load((repo / "config/demo.yaml").read_text())
    d = cfg["daemon"]
    d["duration_s"] = None
    d["record_dir"] = RECORD_DIR
    d["status_socket"] = SOCKET
    # This tier tests the unit under systemd, not the loop's timing (benchmarks/ does): on a
    # shared machine the demo at 200 Hz with 50 ms staleness and 0.35 s heartbeat limits went
    # ACTIVE -> FAULT (load cells 78 ms old) under the guest's own load. So: 50 Hz, 0.5 s and
    # 1 s, and no CAN text log (formatting every frame is the dearest thing the demo does).
    cfg["controller"]["rate_hz"] = 50.0
    cfg["controller"]["limits"]["stale_after_s"] = 0.5
    cfg["hal"]["heartbeat_timeout_s"] = 1.0
    d["can_log"] = False
    keys = _daemon_keys()
    if "state_dir" in keys:
        d["state_dir"] = STATE_DIR
    if "operator_group" in keys:
        d["operator_group"] = OPERATOR_GROUP
    # the faulty run is reset and armed again: on a still ship (push without its push), since
    # arming into the rolling platform's swing can slacken a cable (docs/operations.md)
    scenario_name = "push" if faulty else cfg["plant"]["scenario"]
    scenario = yaml.safe_load((repo / f"config/scenarios/{scenario_name}.yaml").read_text())
    scenario.pop("push", None)
    scenario["duration_s"] = SCENARIO_S
    if faulty:
        scenario["name"] += "-drive-lost"
        scenario["device_faults"] = [
            {
                "kind": "silent",
                "node": FAULT_NODE,
                "start_s": FAULT_START_S,
                "duration_s": FAULT_DURATION_S,
            }
        ]
    SCENARIO_DIR.mkdir(parents=True, exist_ok=True)
    path = SCENARIO_DIR / f"{scenario['name']}.yaml"
    path.write_text(yaml.safe_dump(scenario, sort_keys=False))
    cfg["plant"]["scenario"] = str(path)
    if edit is not None:
        edit(cfg)
    CONFIG.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return cfg


def _daemon_keys() -> set[str]:
    """The daemon section's keys this checkout knows (``state_dir`` and ``operator_group``
    come with the operator commands)."""
    from ppcdm_ctrl.model.params import DaemonSettings

    return set(DaemonSettings.model_fields)


# --- the checks, in order -------------------------------------------------------------------
def check_start(rec: dict) -> None:
    """(a) ``systemctl start`` returns once the daemon is READY, which is once ACTIVE."""
    write_config()
    rec["start"] = sh("systemctl", "start", UNIT, timeout=240)
    rec["status"] = status_cli()  # at once: what READY=1 promised
    rec["show"] = show("ActiveState", "SubState", "MainPID", "NRestarts")
    # the recorder's thread opens its first file at its first flush (up to 0.5 s after the
    # start), which may come after READY=1
    wait_for(lambda: any(p.is_file() for p in Path(RECORD_DIR).glob("*.arrows")), 10.0)
    rec["record_modes"] = {
        p.name: oct(p.stat().st_mode & 0o777) for p in Path(RECORD_DIR).iterdir() if p.is_file()
    }


def check_reload(rec: dict) -> None:
    """(b) a good reload succeeds, a refused one fails ``systemctl reload``; the daemon runs on."""
    pid = main_pid()
    rec["pid_before"] = pid
    good = write_config(edit=_softer)
    before = status().get("reloads", {})
    rec["good"] = sh("systemctl", "reload", UNIT, timeout=60)
    rec["good_reloads"] = [before, _reloads_after(before, "applied")]
    bad = []
    # a YAML error, and a change beyond the tuning (the HAL's timeout needs a restart)
    edits = [
        ("yaml error", lambda: CONFIG.write_text(CONFIG.read_text() + "\ncontroller: [\n")),
        ("hal change", lambda: write_config(edit=_softer_and_hal)),
    ]
    for name, make in edits:
        CONFIG.write_text(yaml.safe_dump(good, sort_keys=False))
        make()
        before = status().get("reloads", {})
        r = sh("systemctl", "reload", UNIT, timeout=60)
        bad.append(
            {
                "edit": name,
                "reload": r,
                "reloads": [before, _reloads_after(before, "refused")],
                "pid": main_pid(),
                "state": status().get("state"),
                "active": show("ActiveState")["ActiveState"],
            }
        )
        # as it runs now, at once: a restart (watchdog, crash) must not find the broken file
        CONFIG.write_text(yaml.safe_dump(good, sort_keys=False))
    rec["bad"] = bad


def _softer(cfg: dict) -> None:
    """A tuning change (reloadable): a softer position hold."""
    cfg["controller"]["hold"]["stiffness_n_m"] = 550.0


def _softer_and_hal(cfg: dict) -> None:
    """The tuning change and one beyond the tuning (refused: needs a restart)."""
    _softer(cfg)
    cfg["hal"]["heartbeat_timeout_s"] = 1.5


def _reloads_after(before: dict, key: str) -> dict:
    """The reload counters once *key* moved past *before* (or after 5 s)."""
    got = wait_for(
        lambda: (r := status().get("reloads", {})).get(key, 0) > before.get(key, 0) and r,
        5.0,
    )
    return got or status().get("reloads", {})


def as_user(user: str, *cmd: str, timeout: float = 30.0) -> dict:
    """*cmd* as *user* (their own group and supplementary groups), with a bare environment."""
    env = {"PATH": "/usr/bin:/bin", "NUMBA_CACHE_DIR": NUMBA_CACHE_DIR, "LANG": "C.UTF-8"}
    group = sh("id", "-gn", user)["out"].strip()
    prefix = ("setpriv", f"--reuid={user}", f"--regid={group}", "--init-groups", "--")
    return sh(*prefix, *cmd, timeout=timeout, env=env)


def check_operator_access(rec: dict) -> None:
    """Commands over the socket: a member of the operator group may, another user may not."""
    sh("useradd", "--system", "--no-create-home", "--groups", OPERATOR_GROUP, "op1")
    sh("useradd", "--system", "--no-create-home", "outsider")
    before = status().get("reloads", {})
    rec["operator"] = as_user("op1", PPCDM, "reload", "--config", str(CONFIG))
    rec["operator_reloads"] = [before, _reloads_after(before, "applied")]
    rec["outsider"] = as_user("outsider", PPCDM, "reload", "--config", str(CONFIG))
    rec["outsider_status"] = as_user("outsider", PPCDM, "status", "--socket", SOCKET, "--json")


def check_second_instance(rec: dict) -> None:
    """(f) ``ppcdm run`` by hand as the service user, beside the unit: exits 1 naming the pid
    that holds the lock, and leaves the unit's daemon alone."""
    rec["pid"] = main_pid()
    # refused before the drives or the plant: the imports and the config take ~10 s here
    rec["run"] = as_user("ppcdm", PPCDM, "run", "--config", str(CONFIG), timeout=45)
    rec["status_after"] = status()
    rec["pid_after"] = main_pid()


def check_stop(rec: dict) -> None:
    """(c) ``systemctl stop``: a safe stop, the drives disabled, exit 0."""
    rec["stop"] = sh("systemctl", "stop", UNIT, timeout=60)
    rec["show"] = show("ActiveState", "Result", "ExecMainCode", "ExecMainStatus")


def fresh_start(rec: dict, *, faulty: bool = False) -> None:
    """The unit stopped, its failures forgotten, started anew on the demo's config; the restart
    counter it starts from in ``rec["restarts_before"]``."""
    sh("systemctl", "stop", UNIT, timeout=60)
    sh("systemctl", "reset-failed", UNIT)
    # an earlier check's latch (its SAFE, its kill -9) stays until a person resets it: the
    # operator's offline reset (no daemon running) clears it for the new start
    rec["offline_reset"] = command("reset")
    write_config(faulty=faulty)
    rec["restarts_before"] = int(show("NRestarts")["NRestarts"])
    rec["start"] = sh("systemctl", "start", UNIT, timeout=240)


def check_safe_state(rec: dict) -> None:
    """(d) a lost drive: SAFE, latched; the unit stays up without a restart or a re-tension
    until ``ppcdm reset`` and ``ppcdm arm``."""
    fresh_start(rec, faulty=True)
    pid = main_pid()
    rec["pid"] = pid
    rec["safe_status"] = wait_for(lambda: _latched_or_safe(status()), 30.0)
    c = cursor()
    period_s = _seconds(show("WatchdogUSec")["WatchdogUSec"])
    rec["watchdog_s"] = period_s
    wait_s = 3.5 * max(period_s, 1.0)
    time.sleep(wait_s)
    rec["waited_s"] = wait_s
    rec["after_wait"] = {
        "status": status_cli(),
        "show": show("ActiveState", "NRestarts", "MainPID"),
        "journal": journal(c),
    }
    rec["reset"] = command("reset")
    rec["after_reset"] = status()
    rec["arm"] = command("arm")
    rec["after_arm"] = wait_for(lambda: (s := status()).get("armed") and s, 10.0) or status()
    rec["stop"] = sh("systemctl", "stop", UNIT, timeout=60)


def _seconds(text: str) -> float:
    """A systemd time span as ``systemctl show`` prints it (``2s``, ``500ms``, ``0``)."""
    for suffix, scale in (("ms", 1e-3), ("us", 1e-6), ("min", 60.0), ("s", 1.0)):
        if text.endswith(suffix):
            return float(text.removesuffix(suffix)) * scale
    return float(text)


def _latched_or_safe(doc: dict) -> dict | None:
    return doc if doc.get("latched") or doc.get("state") == "SAFE" else None


def check_kill(rec: dict) -> None:
    """(e) ``kill -9`` of the main process: systemd restarts it, and it comes up disarmed."""
    fresh_start(rec)
    pid = main_pid()
    rec["pid"] = pid
    rec["status_before"] = status()
    rec["kill"] = sh("kill", "-9", str(pid))
    new = wait_for(
        lambda: (
            (p := main_pid()) not in (0, pid)
            and show("ActiveState")["ActiveState"] == "active"
            and p
        ),
        150.0,
        0.5,
    )
    rec["new_pid"] = new or main_pid()
    rec["status_after"] = wait_for(lambda: "error" not in (s := status()) and s, 30.0) or status()
    time.sleep(3.0)  # long enough for an autostart to show: pretension takes 0.1 s here
    rec["status_later"] = status_cli()
    rec["show"] = show("ActiveState", "NRestarts", "MainPID")
    rec["stop"] = sh("systemctl", "stop", UNIT, timeout=60)


def check_security(rec: dict) -> None:
    """``systemd-analyze security``: the demo's unit (with its drop-in) and the rig's (without)."""
    rig_unit()
    for unit in (UNIT, RIG_UNIT):
        r = sh("systemd-analyze", "security", "--no-pager", f"{unit}.service")
        rec[unit] = {"report": r, "exposure": _exposure(r["out"])}


def _exposure(report: str) -> float | None:
    """The figure of ``→ Overall exposure level for X.service: 1.4 OK``."""
    for line in report.splitlines():
        if "Overall exposure level" in line:
            return float(line.split(":", 1)[1].split()[0])
    return None


def rig_unit() -> None:
    """The rig's unit as shipped (no demo drop-in) as ``ppcdm-rig.service``, on a rig config:
    CANopen on SocketCAN can0, no plant."""
    repo = Path(sys.argv[1])
    text = (repo / "systemd/ppcdm.service").read_text().replace(str(CONFIG), str(RIG_CONFIG))
    Path(f"/etc/systemd/system/{RIG_UNIT}.service").write_text(text)
    cfg = yaml.safe_load((repo / "config/demo.yaml").read_text())
    cfg["plant"] = None
    cfg["hal"]["bus"] = {"interface": "socketcan", "channel": "can0", "bitrate": 1000000}
    cfg["daemon"].update(duration_s=None, record_dir=RECORD_DIR, status_socket=SOCKET)
    RIG_CONFIG.write_text(yaml.safe_dump(cfg, sort_keys=False))
    sh("systemctl", "daemon-reload")


def check_rig_unit(rec: dict) -> None:
    """The rig's unit with all its hardening (MemoryDenyWriteExecute too) gets as far as the
    bus: the guest has no can0, so it must fail there, and on nothing before."""
    # what an unsandboxed root gets from the kernel for the same socket: without CAN in the
    # kernel (this project's machines) the unit's failure must be that and nothing more
    rec["af_can"] = sh(
        sys.executable,
        "-c",
        "import socket; socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)",
    )
    c = cursor()
    rec["start"] = sh("systemctl", "start", f"{RIG_UNIT}.service", timeout=120)
    rec["show"] = sh("systemctl", "show", RIG_UNIT, "-p", "ExecMainCode,ExecMainStatus,Result")[
        "out"
    ]
    sh("systemctl", "stop", f"{RIG_UNIT}.service")
    sh("journalctl", "--sync")
    rec["rig_journal"] = (
        sh("journalctl", "-u", RIG_UNIT, "--no-pager", "--after-cursor", c)["out"]
        if c
        else sh("journalctl", "-u", RIG_UNIT, "--no-pager")["out"]
    )


def check_rig_can0(rec: dict) -> None:
    """The rig's unit with the rig's drop-in (systemd/ppcdm-can0.conf, as docs/systemd.md
    installs it): it requires SocketCAN can0, which the guest lacks, so the start fails before
    the daemon runs at all. (In a container systemd cannot follow devices and fails the device
    job at once; on a host the start waits for can0 up to the device job's timeout.)"""
    repo = Path(sys.argv[1])
    drop_in = Path(f"/etc/systemd/system/{RIG_UNIT}.service.d/can0.conf")
    drop_in.parent.mkdir(parents=True, exist_ok=True)
    drop_in.write_text((repo / "systemd/ppcdm-can0.conf").read_text())
    sh("systemctl", "daemon-reload")
    try:
        out = sh("systemctl", "show", RIG_UNIT, "-p", "Requires,After")["out"]
        rec["deps"] = dict(line.split("=", 1) for line in out.splitlines() if "=" in line)
        props = "ActiveState,ExecMainStartTimestampMonotonic"
        out = sh("systemctl", "show", RIG_UNIT, "-p", props)["out"]
        rec["show_before"] = dict(line.split("=", 1) for line in out.splitlines() if "=" in line)
        c = cursor()
        rec["start"] = sh("systemctl", "start", f"{RIG_UNIT}.service", timeout=150)
        out = sh("systemctl", "show", RIG_UNIT, "-p", props)["out"]
        rec["show"] = dict(line.split("=", 1) for line in out.splitlines() if "=" in line)
        sh("journalctl", "--sync")
        rec["rig_journal"] = sh("journalctl", "-u", RIG_UNIT, "--no-pager", "--after-cursor", c)[
            "out"
        ]
    finally:
        drop_in.unlink()
        sh("systemctl", "daemon-reload")


def _http(method: str, url: str, headers: dict[str, str] | None = None) -> dict:
    """One HTTP request on loopback: status, the first bytes of the body, or the error."""
    import urllib.error
    import urllib.request

    req = urllib.request.Request(
        url, method=method, headers=headers or {}, data=b"" if method == "POST" else None
    )
    try:
        with urllib.request.urlopen(req, timeout=5.0) as r:
            return {"status": r.status, "body": r.read(4096).decode(errors="replace")}
    except urllib.error.HTTPError as exc:
        return {"status": exc.code, "body": exc.read(4096).decode(errors="replace")}
    except OSError as exc:
        return {"status": None, "body": repr(exc)}


def _view_messages(seconds: float) -> list[str]:
    """What the view's WebSocket sends a page in *seconds* (the daemon's stream, derived)."""
    from websockets.sync.client import connect

    got: list[str] = []
    end = time.monotonic() + seconds
    with connect(VIEW_URL.replace("http", "ws") + "/ws", open_timeout=5.0) as ws:
        while time.monotonic() < end:
            try:
                msg = ws.recv(timeout=max(0.05, end - time.monotonic()))
            except TimeoutError:
                break
            got.append(msg if isinstance(msg, str) else msg.decode(errors="replace"))
    return got


def check_view_unit(rec: dict) -> None:
    """systemd/ppcdm-view.service installed as its header says, beside the demo daemon: it
    serves the page on loopback, streams the daemon's state to a page, refuses commands
    (read-only), runs as its own unprivileged user; and its sandbox's exposure."""
    repo = Path(sys.argv[1])
    sh(
        "useradd",
        "--system",
        "--no-create-home",
        "--home-dir",
        "/nonexistent",
        "--shell",
        "/usr/sbin/nologin",
        VIEW_UNIT,
    )
    unit = Path(f"/etc/systemd/system/{VIEW_UNIT}.service")
    unit.write_text((repo / "systemd/ppcdm-view.service").read_text())
    sh("systemctl", "daemon-reload")
    fresh_start(rec)
    rec["view_start"] = sh("systemctl", "start", VIEW_UNIT, timeout=60)
    rec["page"] = wait_for(
        lambda: (r := _http("GET", VIEW_URL + "/"))["status"] == 200 and r, 30.0
    ) or _http("GET", VIEW_URL + "/")
    rec["messages"] = _view_messages(4.0)
    rec["arm"] = _http("POST", VIEW_URL + "/api/command/arm", {"Origin": VIEW_URL})
    rec["daemon_status"] = status()
    out = sh("systemctl", "show", VIEW_UNIT, "-p", "ActiveState,User,MainPID,NRestarts")["out"]
    rec["show"] = dict(line.split("=", 1) for line in out.splitlines() if "=" in line)
    pid = rec["show"].get("MainPID", "0")
    rec["uid"] = sh("ps", "-o", "user=", "-p", pid)["out"].strip()
    r = sh("systemd-analyze", "security", "--no-pager", f"{VIEW_UNIT}.service")
    rec["security"] = {"report": r, "exposure": _exposure(r["out"])}
    sh("journalctl", "--sync")
    rec["view_journal"] = sh("journalctl", "-u", VIEW_UNIT, "--no-pager")["out"]
    sh("systemctl", "stop", VIEW_UNIT, timeout=30)


CHECKS = {
    "start": check_start,
    "reload": check_reload,
    "operator_access": check_operator_access,
    "second_instance": check_second_instance,
    "stop": check_stop,
    "safe_state": check_safe_state,
    "kill": check_kill,
    "security": check_security,
    "rig_unit": check_rig_unit,
    "rig_can0": check_rig_can0,
    "view_unit": check_view_unit,
}


def main() -> int:
    repo, out = Path(sys.argv[1]), Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    install = sh("bash", str(repo / "tests/systemd/install_in_guest.sh"), str(repo), sys.executable)
    results["install"] = install
    if install["rc"] == 0:
        for name, check in CHECKS.items():
            rec: dict = {}
            c = cursor()
            t0 = time.monotonic()
            try:
                check(rec)
            except Exception:
                rec["error"] = traceback.format_exc()
            rec["s"] = time.monotonic() - t0
            rec["journal"] = journal(c)
            results[name] = rec
            (out / "results.json").write_text(json.dumps(results, indent=1))
    sh("systemctl", "stop", UNIT)
    (out / "journal.txt").write_text(journal())
    (out / "results.json").write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
