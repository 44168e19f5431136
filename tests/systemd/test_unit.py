"""The rig install under a real systemd (``-m systemd``): systemd/ppcdm.service with the demo's
drop-in, installed as docs/systemd.md says inside a throw-away container whose PID 1 is systemd
252 (``../shared/tools/systemd-guest``, or the path in ``$SYSTEMD_GUEST``; needs root).

One guest run (guest_checks.py) drives the unit through every check and records what it saw;
each test here asserts one check and prints the unit's journal over that check when it fails.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.systemd

REPO = Path(__file__).resolve().parents[2]
GUEST_CHECKS = Path(__file__).with_name("guest_checks.py")
# the whole tier: boot, install, six daemon starts (the first compiles the plant), poweroff
GUEST_TIMEOUT_S = 420
EXPOSURE_MAX = 2.5


def _guest_tool() -> Path:
    tool = Path(os.environ.get("SYSTEMD_GUEST", REPO.parent / "shared/tools/systemd-guest"))
    if not os.access(tool, os.X_OK):
        pytest.fail(
            f"no systemd guest at {tool} (set SYSTEMD_GUEST to ../shared/tools/systemd-guest): "
            "the systemd tier cannot run"
        )
    if os.geteuid() != 0:
        pytest.fail("the systemd tier boots a container: run it as root")
    return tool


@pytest.fixture(scope="module")
def guest() -> dict:
    """Run every check in one guest; what each saw, by name (``install`` is the set-up)."""
    tool = _guest_tool()
    out = Path(tempfile.mkdtemp(prefix="ppcdm-systemd-", dir="/var/tmp"))
    env = {
        **os.environ,
        "SYSTEMD_GUEST_OUT": str(out),
        "SYSTEMD_GUEST_TIMEOUT": str(GUEST_TIMEOUT_S),
    }
    cmd = [str(tool), sys.executable, str(GUEST_CHECKS), str(REPO), str(out)]
    run = subprocess.run(
        cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=GUEST_TIMEOUT_S + 120
    )
    results = out / "results.json"
    if not results.exists():
        pytest.fail(f"the guest wrote no {results} (rc {run.returncode}):\n{run.stderr[-4000:]}")
    found = json.loads(results.read_text())
    install = found["install"]
    if install["rc"] != 0:
        pytest.fail(f"the documented install failed in the guest:\n{install['err']}")
    print(f"systemd tier: results and the whole journal in {out}")
    return found


def _check(guest: dict, name: str) -> dict:
    """One check's record; a check that raised fails with its traceback and journal."""
    if name not in guest:
        pytest.fail(f"check {name!r} did not run (an earlier one took the guest's time?)")
    rec = guest[name]
    if "error" in rec:
        pytest.fail(f"check {name!r} raised in the guest:\n{rec['error']}{_journal(rec)}")
    return rec


def _journal(rec: dict) -> str:
    return f"\n--- the unit's journal over this check ---\n{rec.get('journal', '')}"


def _ran(r: dict) -> str:
    """A command's outcome, for messages."""
    head = f"{' '.join(r['cmd'])}: rc {r['rc']}"
    return f"{head}\nstdout: {r['out'][-2000:]}\nstderr: {r['err'][-2000:]}"


def _new_pid_lines(journal: str, pid: int) -> list[str]:
    """The daemon's journal lines from process *pid* (``ppcdm[PID]: ...``)."""
    return [line for line in journal.splitlines() if f"ppcdm[{pid}]:" in line]


# --- (a) start --------------------------------------------------------------------------------
def test_start_returns_once_the_daemon_is_active(guest: dict) -> None:
    rec = _check(guest, "start")
    assert rec["start"]["rc"] == 0, _ran(rec["start"]) + _journal(rec)
    assert rec["show"]["ActiveState"] == "active", f"{rec['show']}" + _journal(rec)
    # READY=1 came once ACTIVE (autostart is on in the demo): the first status after
    # `systemctl start` returned is ACTIVE, not STARTING, IDLE or PRETENSION
    assert rec["status"].get("state") == "ACTIVE", f"{rec['status']}" + _journal(rec)


def test_recordings_are_not_world_readable(guest: dict) -> None:
    """UMask=0027: recordings readable by the service's group, nobody else."""
    rec = _check(guest, "start")
    modes = rec["record_modes"]
    assert modes, "no recording made" + _journal(rec)
    assert all(int(m, 8) & 0o007 == 0 for m in modes.values()), f"{modes}"


# --- (b) reload -------------------------------------------------------------------------------
def test_good_reload_succeeds(guest: dict) -> None:
    rec = _check(guest, "reload")
    assert rec["good"]["rc"] == 0, _ran(rec["good"]) + _journal(rec)
    before, after = rec["good_reloads"]
    assert after.get("applied", 0) == before.get("applied", 0) + 1, f"{rec['good_reloads']}"


def test_refused_reload_fails_and_the_daemon_runs_on(guest: dict) -> None:
    rec = _check(guest, "reload")
    for bad in rec["bad"]:
        what = f"{bad['edit']}: " + _ran(bad["reload"]) + _journal(rec)
        assert bad["reload"]["rc"] not in (0, None), what
        before, after = bad["reloads"]
        assert after.get("refused", 0) == before.get("refused", 0) + 1, what
        assert bad["pid"] == rec["pid_before"], what
        assert (bad["active"], bad["state"]) == ("active", "ACTIVE"), what


# --- who may command the daemon ----------------------------------------------------------------
def test_operator_group_member_may_reload(guest: dict) -> None:
    rec = _check(guest, "operator_access")
    assert rec["operator"]["rc"] == 0, _ran(rec["operator"]) + _journal(rec)
    before, after = rec["operator_reloads"]
    assert after.get("applied", 0) == before.get("applied", 0) + 1, f"{rec['operator_reloads']}"


def test_other_users_may_not_command(guest: dict) -> None:
    rec = _check(guest, "operator_access")
    out = rec["outsider"]
    assert out["rc"] == 1, _ran(out) + _journal(rec)
    assert out["err"].strip(), "refused without a reason on stderr: " + _ran(out)


# --- (f) a second instance ----------------------------------------------------------------------
def test_second_instance_exits_1_naming_the_lock_holder(guest: dict) -> None:
    rec = _check(guest, "second_instance")
    run = rec["run"]
    assert run["rc"] == 1, _ran(run) + _journal(rec)
    assert re.search(rf"\b{rec['pid']}\b", run["out"] + run["err"]), _ran(run)
    # and the unit's daemon is untouched: same process, still answering
    assert rec["pid_after"] == rec["pid"], _journal(rec)
    assert rec["status_after"].get("state") == "ACTIVE", f"{rec['status_after']}"


# --- (c) stop ---------------------------------------------------------------------------------
def test_stop_is_a_safe_stop_with_exit_0(guest: dict) -> None:
    rec = _check(guest, "stop")
    assert rec["stop"]["rc"] == 0, _ran(rec["stop"]) + _journal(rec)
    assert "drives disabled" in rec["journal"], _journal(rec)
    show = rec["show"]
    assert (show["ActiveState"], show["Result"], show["ExecMainStatus"]) == (
        "inactive",
        "success",
        "0",
    ), f"{show}" + _journal(rec)


# --- (d) SAFE state ---------------------------------------------------------------------------
def test_safe_state_stays_up_latched_without_restart(guest: dict) -> None:
    rec = _check(guest, "safe_state")
    assert rec["start"]["rc"] == 0, _ran(rec["start"]) + _journal(rec)
    assert rec["safe_status"], "never latched nor SAFE after the drive fell silent" + _journal(rec)
    after = rec["after_wait"]
    show, doc = after["show"], after["status"]
    # more than three watchdog periods in SAFE: still the same process, never restarted
    assert rec["waited_s"] > 3 * rec["watchdog_s"] > 0
    restarts = int(show["NRestarts"]) - rec["restarts_before"]
    assert (show["ActiveState"], restarts) == ("active", 0), f"{show}" + _journal(rec)
    assert int(show["MainPID"]) == rec["pid"], f"{show}" + _journal(rec)
    assert doc.get("latched") is True, f"{doc}" + _journal(rec)
    # no re-tension while latched
    assert "-> PRETENSION" not in after["journal"], after["journal"]


def test_reset_then_arm_clears_the_latch(guest: dict) -> None:
    rec = _check(guest, "safe_state")
    assert rec["reset"]["rc"] == 0, _ran(rec["reset"]) + _journal(rec)
    assert rec["arm"]["rc"] == 0, _ran(rec["arm"]) + _journal(rec)
    doc = rec["after_arm"]
    assert (doc.get("latched"), doc.get("armed")) == (False, True), f"{doc}" + _journal(rec)


# --- (e) kill -9 --------------------------------------------------------------------------------
def test_kill_9_restarts_disarmed(guest: dict) -> None:
    rec = _check(guest, "kill")
    assert rec["start"]["rc"] == 0, _ran(rec["start"]) + _journal(rec)
    assert rec["status_before"].get("armed") is True, f"{rec['status_before']}"
    new = rec["new_pid"]
    assert new not in (0, rec["pid"]), f"not restarted: {rec['show']}" + _journal(rec)
    assert int(rec["show"]["NRestarts"]) > rec["restarts_before"], f"{rec['show']}"
    doc = rec["status_later"]
    assert (doc.get("armed"), doc.get("latched")) == (False, True), f"{doc}" + _journal(rec)
    lines = _new_pid_lines(rec["journal"], new)
    assert lines, f"no journal lines from the restarted daemon {new}" + _journal(rec)
    retension = [line for line in lines if "-> PRETENSION" in line or "-> ACTIVE" in line]
    assert not retension, "\n".join(retension) + _journal(rec)


# --- hardening ----------------------------------------------------------------------------------
@pytest.mark.parametrize("unit", ["ppcdm", "ppcdm-rig"])
def test_exposure_is_at_most_2_5(guest: dict, unit: str) -> None:
    """``systemd-analyze security``: the demo's unit (drop-in on) and the rig's as shipped."""
    rec = _check(guest, "security")[unit]
    assert rec["exposure"] is not None, _ran(rec["report"])
    print(f"{unit}.service exposure {rec['exposure']}")
    assert rec["exposure"] <= EXPOSURE_MAX, rec["report"]["out"]


def test_rig_unit_gets_to_the_bus_under_full_hardening(guest: dict) -> None:
    """The rig's unit (MemoryDenyWriteExecute, the syscall filter) starts python, validates the
    config and fails only where the guest has no can0: exit 1, no signal, no 203/EXEC."""
    rec = _check(guest, "rig_unit")
    text = rec["rig_journal"]
    assert rec["start"]["rc"] != 0, "started without a CAN interface?\n" + text
    assert "ExecMainCode=1\n" in rec["show"] and "ExecMainStatus=1\n" in rec["show"], (
        rec["show"] + text
    )
    assert "configuring the HAL (can)" in text, text
    after = text.split("configuring the HAL (can)", 1)[1]
    failure = [line for line in after.splitlines() if "can0" in line]
    assert failure, text
    af_can = rec["af_can"]
    if af_can["rc"] == 0:  # a kernel with CAN: the socket is allowed, the interface missing
        assert "No such device" in failure[0], text
    else:  # no CAN in this kernel: the unit fails on exactly what the kernel says, no more
        errno = re.search(r"\[Errno \d+\]", af_can["err"])
        assert errno and errno.group() in failure[0], _ran(af_can) + text
        print(f"no AF_CAN in this kernel ({errno.group()}): the unit's filter is not exercised")


def test_rig_unit_with_the_can0_drop_in_waits_for_can0(guest: dict) -> None:
    """systemd/ppcdm-can0.conf makes the rig's unit require and follow the can0 device: the
    guest has none, so the start fails and the daemon never runs (no line from it)."""
    rec = _check(guest, "rig_can0")
    device = "sys-subsystem-net-devices-can0.device"
    assert device in rec["deps"]["Requires"].split(), rec["deps"]
    assert device in rec["deps"]["After"].split(), rec["deps"]
    text = rec["rig_journal"]
    assert rec["start"]["rc"] != 0, "started without can0?\n" + _ran(rec["start"]) + text
    assert rec["show"]["ActiveState"] != "active", f"{rec['show']}\n{text}"
    started = "ExecMainStartTimestampMonotonic"  # the last start of its process: unchanged
    assert rec["show"][started] == rec["show_before"][started], f"the daemon ran: {rec}\n{text}"
    assert "configuring the HAL" not in text and "ppcdm[" not in text, text


# --- the live view's unit -----------------------------------------------------------------------
def test_view_unit_serves_the_live_page_read_only_as_its_own_user(guest: dict) -> None:
    """systemd/ppcdm-view.service beside the demo daemon: the page on loopback, the daemon's
    state on its WebSocket, commands refused (read-only), its own unprivileged user."""
    rec = _check(guest, "view_unit")
    text = rec["view_journal"]
    assert rec["view_start"]["rc"] == 0, _ran(rec["view_start"]) + text
    assert rec["page"]["status"] == 200 and "<html" in rec["page"]["body"].lower(), (
        f"{rec['page']}\n{text}"
    )
    joined = "\n".join(rec["messages"])
    assert rec["messages"] and rec["daemon_status"].get("state") in joined, (
        f"{rec['daemon_status'].get('state')} not on the page's stream: {joined[:2000]}\n{text}"
    )
    assert rec["arm"]["status"] == 403 and "read-only" in rec["arm"]["body"], f"{rec['arm']}"
    assert (rec["show"]["ActiveState"], rec["uid"]) == ("active", "ppcdm-view"), (
        f"{rec['show']} {rec['uid']}\n{text}"
    )
    exposure = rec["security"]["exposure"]
    print(f"ppcdm-view.service exposure {exposure}")
    assert exposure is not None and exposure <= EXPOSURE_MAX, rec["security"]["report"]["out"]
