"""The rig daemon as a real process (``python -m ppcdm_ctrl.cli.main run --config <copy of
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
import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from daemon_harness import REPO, DaemonProcess, write_config

from hal.types import Status
from ppcdm_ctrl.runtime.status import query

UNIT = REPO / "systemd" / "ppcdm.service"
TRANSITION = re.compile(r"transition (-?[\d.]+) s (\w+) -> (\w+): (.*)$")
LONG_S = 120.0  # "forever": the test stops the daemon


# --- helpers ---------------------------------------------------------------------------------
@pytest.fixture
def start_daemon(tmp_path):
    started: list[DaemonProcess] = []

    def start(cfg: dict) -> DaemonProcess:
        path = write_config(tmp_path / "rig.yaml", cfg)
        d = DaemonProcess(path, notify_socket=tmp_path / "notify.sock")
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


def transitions(lines: list[str]) -> list[tuple[float, str, str, str]]:
    """The supervisor's transitions in the log: (t s, from, to, reason)."""
    out = []
    for line in lines:
        m = TRANSITION.search(line)
        if m:
            out.append((float(m.group(1)), m.group(2), m.group(3), m.group(4)))
    return out


def check_safe_stop(d: DaemonProcess, cause: str, cfg: dict) -> None:
    """The log of a safe stop of a daemon run on *cfg*: ACTIVE -> STOPPING (cause), the full
    ramp, STOPPING -> IDLE, then the drives disabled after the loop ended.

    The ramp's last step is on the first tick at least ``stop_ramp_s`` after it began, and the
    supervisor judges the finished ramp on the tick after it (one judgement per tick: the
    controller's outcome of a tick is judged by the next one), so STOPPING -> IDLE comes at most
    two tick gaps later (the transition times are the ticks' wake-up times, logged to 1 ms);
    the longest gap is bounded by the run's own loop figures (a busy machine skips cycles), not
    by a fixed allowance."""
    log = d.log()
    tr = transitions(d.lines)
    pairs = [(a, b) for _, a, b, _ in tr]
    assert ("ACTIVE", "STOPPING") in pairs, tr
    assert pairs[-1] == ("STOPPING", "IDLE"), tr
    i_stop = pairs.index(("ACTIVE", "STOPPING"))
    assert tr[i_stop][3] == cause, tr
    assert not {"FAULT", "SAFE", "HOLD"} & {b for _, b in pairs}, tr
    ramp = tr[-1][0] - tr[i_stop][0]
    ramp_s = cfg["controller"]["stop_ramp_s"]
    loop = d.loop_figures()
    high = ramp_s + 2 * loop.max_tick_gap_s() + 0.001
    assert ramp_s - 0.001 <= ramp <= high, (
        f"stop ramp {ramp:.3f} s, want {ramp_s} s .. {high:.3f} s; loop: {loop.describe()}"
    )
    ended = line_index(d.lines, "loop ended in IDLE")
    assert line_index(d.lines, "drives disabled") > ended
    assert "CRITICAL" not in log and "Traceback" not in log


# --- SIGTERM / SIGINT ---------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_stop_signal_is_a_safe_stop_and_exit_0(demo_cfg, start_daemon, sig):
    cfg = demo_cfg(duration_s=LONG_S)
    d = start_daemon(cfg)
    d.wait_ready()
    time.sleep(0.5)
    t = time.monotonic()
    d.proc.send_signal(sig)
    rc = d.wait(30.0)
    took = time.monotonic() - t
    assert rc == 0, d.log()
    assert took < 15.0  # the unit's TimeoutStopSec
    check_safe_stop(d, f"{sig.name} received", cfg)
    assert "stop signals received" not in d.log()
    stops = [m for m in d.listener.fields() if m[0] == "STOPPING=1"]
    assert stops[0] == ["STOPPING=1", f"STATUS=safe stop: {sig.name} received"]


@pytest.mark.parametrize(
    "sigs",
    [(signal.SIGTERM, signal.SIGTERM), (signal.SIGINT, signal.SIGINT)],
    ids=["SIGTERM-SIGTERM", "SIGINT-SIGINT"],
)
def test_a_second_signal_during_the_stop_does_not_skip_the_ramp(demo_cfg, start_daemon, sigs):
    cfg = demo_cfg(duration_s=LONG_S)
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
    check_safe_stop(d, f"{sigs[0].name} received", cfg)
    assert "2 stop signals received; the safe stop was not cut short" in d.log()


# --- SIGHUP -----------------------------------------------------------------------------------
def _wait_status(path: Path, pred, timeout_s: float = 5.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        doc = query(path)
        if pred(doc) or time.monotonic() > deadline:
            return doc
        time.sleep(0.05)


def test_sighup_applies_valid_tuning_and_refuses_the_rest(tmp_path, demo_cfg, start_daemon):
    base = demo_cfg(duration_s=LONG_S)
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
    assert doc["state"] == "ACTIVE", (doc["transitions"], d.log()[-3000:])

    # 2. a gain out of its range: refused with the key path, the running config stays
    bad = copy.deepcopy(good)
    bad["controller"]["hold"]["stiffness_n_m"] = 2.0e6
    line = reload(bad, "reload refused", 1)
    assert "controller.hold.stiffness_n_m" in line and "2000000" in line, line
    doc = _wait_status(sock, lambda s: s["reloads"]["refused"] == 1)
    assert doc["reloads"] == {"applied": 1, "refused": 1}
    assert doc["state"] == "ACTIVE", (doc["transitions"], d.log()[-3000:])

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

    # 6. a safety limit is not tuning: refused while running, restart needed
    lim = copy.deepcopy(good)
    lim["controller"]["limits"]["t_max_n"] = 280.0
    line = reload(lim, "reload refused", 5)
    assert "controller.limits" in line and "restart" in line, line

    # 7. filter noise within its bounds: applied
    noise = copy.deepcopy(good)
    noise["controller"]["estimator"]["sigma_meas_deg"] = 0.08
    reload(noise, "reload validated", 2)
    doc = _wait_status(sock, lambda s: s["reloads"]["applied"] == 2)
    assert doc["reloads"] == {"applied": 2, "refused": 5}
    assert doc["state"] == "ACTIVE", (doc["transitions"], d.log()[-3000:])
    assert doc["rate_hz"] == pytest.approx(200.0)
    assert doc["law"] == "hold"

    d.proc.send_signal(signal.SIGTERM)
    assert d.wait(30.0) == 0, d.log()
    check_safe_stop(d, "SIGTERM received", base)
    # every SIGHUP: RELOADING=1 then READY=1 (tuning reloaded, or reload refused)
    rel = [m[0] for m in d.listener.fields() if m[0] in ("RELOADING=1", "READY=1")]
    assert rel == ["READY=1"] + ["RELOADING=1", "READY=1"] * 7, rel

    # the recording: a new file at each applied reload, carrying the config applied there
    # (the refused ones leave no trace), and the whole run replays exactly
    from ppcdm_ctrl.recording import format as rf
    from ppcdm_ctrl.tools import replay as rp
    from ppcdm_ctrl.tools.replay_output import format_result

    run = rp.load_run([tmp_path / "rec"])
    reasons = [m["ppcdm.file_reason"] for m in run.metadata]
    assert reasons == ["start", "tuning", "tuning"], reasons
    ctl = [json.loads(m["ppcdm.rig"])["controller"] for m in run.metadata]
    assert [c["hold"]["stiffness_n_m"] for c in ctl] == [600.0, 700.0, 700.0]
    assert [c["limits"]["t_max_n"] for c in ctl] == [300.0, 300.0, 300.0]
    assert [c["estimator"]["sigma_meas_deg"] for c in ctl] == [0.06, 0.06, 0.08]
    from ppcdm_ctrl.recording.writer import read_recording

    ev = np.concatenate(
        [read_recording(f).column("event_flags").to_numpy().astype(int) for f in run.files]
    )
    assert np.flatnonzero(ev & rf.EVENT_TUNING).tolist() == run.first_rows[1:]
    result = rp.replay(run)
    assert result.identical and result.tunings_applied == 2, format_result(result)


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
    tmp_path, demo_cfg, start_daemon, limits
):
    """Each value is within its own range, the set is not: the reload must be refused in the
    helper thread, not 'validated' and then fail inside the tick."""
    base = demo_cfg(duration_s=LONG_S)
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
    assert doc["state"] == "ACTIVE", (doc["transitions"], d.log()[-3000:])
    d.proc.send_signal(signal.SIGTERM)
    assert d.wait(30.0) == 0, d.log()


def test_an_invalid_config_is_refused_before_the_drives_are_enabled(tmp_path, demo_cfg):
    cfg = demo_cfg(duration_s=1.0)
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


def test_a_start_that_fails_after_enabling_the_drives_disables_them(tmp_path, demo_cfg):
    cfg = demo_cfg(duration_s=1.0, status_group="no-such-group-ppcdm")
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


def test_unit_file_settings(rig_yaml):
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
    # the reload asks the daemon and exits with its verdict: a refused reload fails
    assert one("ExecReload").split()[-3:-2] == ["reload"] or " reload " in one("ExecReload")
    if "KillSignal" in svc:
        assert one("KillSignal") == "SIGTERM"
    stop = re.fullmatch(r"(\d+)s?", one("TimeoutStopSec"))
    assert stop and int(stop.group(1)) >= 5  # room for the stop ramp
    # real time: SCHED_FIFO at the configured priority and locked memory are allowed
    prio = rig_yaml.get("daemon", {}).get("realtime", {}).get("priority", 80)
    assert int(one("LimitRTPRIO")) >= prio
    assert one("LimitMEMLOCK") == "infinity"
    if "RestrictRealtime" in svc:  # RestrictRealtime=yes would forbid SCHED_FIFO
        assert one("RestrictRealtime") in ("no", "false")
    # the rig daemon JITs nothing; the demo's drop-in (numba's JIT needs W+X pages) turns it off
    assert one("MemoryDenyWriteExecute") in ("yes", "true")
    demo = _unit_settings((UNIT.parent / "ppcdm-demo.conf").read_text())["Service"]
    assert demo["MemoryDenyWriteExecute"][-1] in ("no", "false")
    # sandboxing
    assert one("NoNewPrivileges") in ("yes", "true")
    assert one("ProtectSystem") in ("strict", "full", "yes", "true")
    assert one("ProtectHome") in ("yes", "true", "read-only", "tmpfs")
    assert one("PrivateTmp") in ("yes", "true")
    # AF_NETLINK: `ip -details link show can0` at start reads the OS's CAN bitrate
    families = " ".join(svc["RestrictAddressFamilies"]).split()
    assert set(families) == {"AF_CAN", "AF_UNIX", "AF_NETLINK"}, families
    assert one("IPAddressDeny") == "any"
    # can0 comes with the rig's drop-in, not the unit: the demo runs the unit without it
    device = "sys-subsystem-net-devices-can0.device"
    assert device not in UNIT.read_text()
    rig = _unit_settings((UNIT.parent / "ppcdm-can0.conf").read_text())["Unit"]
    assert rig["Requires"] == [device] and rig["After"] == [device], rig


# --- the recording of each tick (in process, simulated clock) ----------------------------------
class _FakeRig:
    """A HAL backend whose sensors are functions of time; keeps a copy of each tick's snapshot
    as read and of each command as written."""

    def __init__(self, weight_n: float) -> None:
        self.weight_n = weight_n
        self.reads: list[dict] = []
        self.writes: list[tuple] = []

    def healthy(self) -> bool:
        return True

    def read(self, now, snap) -> Status:
        import math

        k = len(self.reads)
        snap.swing_t_s = now - 0.002
        snap.theta_x_rad = 0.01 * math.sin(3.0 * now) + 1e-5 * (k % 7)
        snap.theta_y_rad = 0.005 * math.cos(2.0 * now)
        snap.load_t_s = now - 0.001
        snap.tension_n[:] = [15.0 + 0.1 * (k % 5), 15.2, 14.9]
        snap.lift_tension_n = 0.95 * self.weight_n
        snap.ship_t_s = now - 0.005
        snap.roll_rad, snap.pitch_rad = 0.02 * math.sin(now), 0.01 * math.cos(now)
        snap.roll_rate_rad_s, snap.pitch_rate_rad_s = 0.02 * math.cos(now), -0.01 * math.sin(now)
        snap.crane_t_s = now
        snap.hoist_m, snap.slew_rad, snap.luff_rad = 1.0, 0.0, math.radians(60.0)
        snap.winch_t_s = now
        snap.drum_angle_rad[:] = [0.1 * k, -0.1 * k, 0.05 * k]
        snap.drives_ok = True
        snap.drive_fault = ""
        self.reads.append(
            {
                "t_s": now,
                "swing_t_s": snap.swing_t_s,
                "theta_x_meas_rad": snap.theta_x_rad,
                "T1_meas_n": snap.tension_n[0],
                "ship_t_s": snap.ship_t_s,
                "roll_rate_rad_s": snap.roll_rate_rad_s,
                "drum2_rad": snap.drum_angle_rad[1],
                "drives_ok": 1.0,
            }
        )
        return Status.OK

    def write(self, now, cmd) -> Status:
        self.writes.append(
            (1.0 if cmd.enable else 0.0, float(cmd.mode), *cmd.torque_n_m, *cmd.cable_speed_m_s)
        )
        return Status.OK


def test_each_tick_records_the_snapshot_it_read_the_command_it_wrote_and_the_events(
    tmp_path, demo_cfg
):
    """The daemon's own tick on a simulated clock: every row holds what the backend read before
    the tick and the command written after it; the start, a tuning reload (with its config at
    the head of a new file) and the stop request are flagged; and the replay is identical."""
    from ppcdm_ctrl.control.controller import Controller
    from ppcdm_ctrl.control.supervisor import State
    from ppcdm_ctrl.model.params import Rig, load_rig
    from ppcdm_ctrl.recording import format as rf
    from ppcdm_ctrl.recording.writer import read_recording, read_schema, schema_metadata
    from ppcdm_ctrl.runtime.clock import SimulatedClock
    from ppcdm_ctrl.runtime.daemon import RECORD_COLUMNS, Daemon
    from ppcdm_ctrl.runtime.loop import FixedRateLoop
    from ppcdm_ctrl.tools import replay as rp
    from ppcdm_ctrl.tools.replay_output import format_result

    cfg = demo_cfg(duration_s=2.0)
    rig = Rig.model_validate(cfg)
    tuned = copy.deepcopy(cfg)
    tuned["controller"]["hold"]["stiffness_n_m"] = 750.0
    path = write_config(tmp_path / "rig.yaml", tuned)
    d = Daemon(path, rig)
    d.backend = _FakeRig(rig.weight_n)
    d.controller = Controller(rig, base_z_m=0.0)
    d.loop = FixedRateLoop(1.0 / rig.controller.rate_hz, SimulatedClock(100.0), d._tick)
    d._start_recording()
    # a reload validated before the first tick is applied on the second one
    new = load_rig(path)
    d.reloader._pending = (new, rf.rig_metadata(new))
    d.armed = d._start_request = True  # as after an autostart: the drives are enabled
    d.loop.run(max_ticks=2000)
    d.recorder.close()
    assert d.recorder.error is None and d.recorder.dropped == 0
    n = len(d.backend.reads)
    assert d.recorder.written == n == d.loop.ticks

    files = d.recorder.files
    assert len(files) == 2
    metas = [schema_metadata(read_schema(f)) for f in files]
    assert [m["ppcdm.file_reason"] for m in metas] == ["start", "tuning"]
    assert [m["ppcdm.first_row"] for m in metas] == ["0", "1"]
    stiffness = [json.loads(m["ppcdm.rig"])["controller"]["hold"]["stiffness_n_m"] for m in metas]
    assert stiffness == [600.0, 750.0]
    table = pa.concat_tables([read_recording(f).replace_schema_metadata(None) for f in files])
    assert table.column_names == RECORD_COLUMNS and table.num_rows == n
    ev = table.column("event_flags").to_numpy().astype(int).tolist()
    stop = int(np.flatnonzero(np.array(ev) & rf.EVENT_STOP)[0])
    assert ev[:2] == [rf.EVENT_START, rf.EVENT_TUNING]
    assert [k for k, e in enumerate(ev) if e] == [0, 1, stop]
    state = table.column("state").to_numpy()
    assert state[stop - 1] == State.ACTIVE and state[stop] == State.STOPPING
    assert state[-1] == State.IDLE
    # the snapshot the tick read (the backend's copy), exactly
    for column in d.backend.reads[0]:
        want = np.array([r[column] for r in d.backend.reads])
        np.testing.assert_array_equal(table.column(column).to_numpy(), want, err_msg=column)
    dt = table.column("dt_s").to_numpy()
    np.testing.assert_array_equal(dt[1:], np.diff(table.column("t_s").to_numpy()))
    # ... and the command it wrote
    cmd_cols = "enable mode torque1_n_m torque2_n_m torque3_n_m v1_cmd_m_s v2_cmd_m_s v3_cmd_m_s"
    got = np.column_stack([table.column(c).to_numpy() for c in cmd_cols.split()])
    np.testing.assert_array_equal(got, np.array(d.backend.writes))
    # the whole run replays exactly, and not without the reload's config
    result = rp.replay(rp.load_run([tmp_path / "rec"]))
    assert result.identical and result.tunings_applied == 1, format_result(result)
    first_meta = {**metas[1], "ppcdm.rig": metas[0]["ppcdm.rig"]}
    with (
        pa.OSFile(str(files[1]), "wb") as sink,
        pa.ipc.new_stream(sink, read_schema(files[0]).with_metadata(first_meta)) as w,
    ):
        w.write_table(table.slice(1).replace_schema_metadata(first_meta))
    assert not rp.replay(rp.load_run([tmp_path / "rec"])).identical
