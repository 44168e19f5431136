"""systemd's notify protocol: ``SystemdNotifier`` against real AF_UNIX datagram listeners, and
the daemon (a real ``ppcdm run`` subprocess on the demo config) against a NOTIFY_SOCKET listener:
READY=1 only once the drives are enabled and the loop runs in ACTIVE, WATCHDOG=1 from the loop
at half the watchdog period, STATUS= lines, RELOADING=1 then READY=1 on SIGHUP, STOPPING=1 at
the end; and nothing at all outside systemd."""

from __future__ import annotations

import itertools
import os
import re
import signal
import socket
import statistics
import threading
import time
import uuid
from datetime import datetime
from types import SimpleNamespace

import pytest
import yaml
from daemon_harness import DEMO, DaemonProcess, Listener, find_datagram, write_demo_config

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.runtime.daemon import Daemon
from ppcdm_ctrl.runtime.sdnotify import SystemdNotifier

WATCHDOG_USEC = 1_000_000
_NUM = r"(?:[+-]?\d+\.\d\d|[+-]?nan)"
_INT = r"(-?\d+|nan)"
#: the periodic STATUS= line: state, armed or not, the latch, the bus's health, swing angles,
#: cable tensions (nan before the first samples)
STATUS_LINE = re.compile(
    rf"^STATUS=(IDLE|PRETENSION|ACTIVE|HOLD|STOPPING|FAULT|SAFE), (?:armed|disarmed)"
    rf"(?:, LATCHED: [^;]*)?; bus (?:ok|NOT HEALTHY); "
    rf"theta {_NUM}/{_NUM} deg, T {_INT}/{_INT}/{_INT} N$"
)


# --- helpers ---------------------------------------------------------------------------------
def log_time(lines: list[str], text: str) -> float:
    """Wall time (s) of the first log line containing *text* (asctime, ms floored)."""
    for line in lines:
        if text in line:
            return datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f").timestamp()
    raise AssertionError(f"{text!r} not in the log")


# --- SystemdNotifier unit tests ----------------------------------------------------------------
def test_outside_systemd_everything_is_a_silent_no_op():
    n = SystemdNotifier({})
    assert not n.enabled
    assert n.watchdog_s is None
    for send in (n.ready, n.watchdog, n.stopping, n.reloading):
        assert send() is False
    assert n.status("x") is False
    assert (n.sent, n.dropped) == (0, 0)
    n.close()


def test_each_message_is_one_datagram_to_a_path_socket(tmp_path):
    path = str(tmp_path / "notify")
    lis = Listener(path)
    try:
        n = SystemdNotifier({"NOTIFY_SOCKET": path})
        assert n.enabled
        assert n.ready("ACTIVE")
        assert n.status("ACTIVE: theta")
        assert n.watchdog()
        assert n.reloading()
        assert n.stopping("safe stop")
        assert n.ready()
        deadline = time.monotonic() + 2.0
        while len(lis.messages) < 6 and time.monotonic() < deadline:
            time.sleep(0.01)
        got = [m.fields for m in lis.messages]
        assert got[0] == ["READY=1", "STATUS=ACTIVE"]
        assert got[1] == ["STATUS=ACTIVE: theta"]
        assert got[2] == ["WATCHDOG=1"]
        assert got[3][0] == "RELOADING=1"
        # sd_notify(3): RELOADING=1 must carry MONOTONIC_USEC, CLOCK_MONOTONIC in microseconds
        m = re.fullmatch(r"MONOTONIC_USEC=(\d+)", got[3][1])
        assert m, got[3]
        now_us = time.clock_gettime(time.CLOCK_MONOTONIC) * 1e6
        assert 0 <= now_us - int(m.group(1)) < 2e6
        assert got[4] == ["STOPPING=1", "STATUS=safe stop"]
        assert got[5] == ["READY=1"]
        assert (n.sent, n.dropped) == (6, 0)
        n.close()
    finally:
        lis.close()


def test_abstract_namespace_address():
    name = f"ppcdm-test-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    lis = Listener("\0" + name)
    try:
        n = SystemdNotifier({"NOTIFY_SOCKET": "@" + name})
        assert n.ready("via @")
        lis.wait_for("READY=1", timeout_s=2.0)
        assert lis.messages[0].fields == ["READY=1", "STATUS=via @"]
        n.close()
    finally:
        lis.close()


@pytest.mark.parametrize("abstract", [False, True], ids=["path", "abstract"])
def test_a_gone_peer_drops_and_counts_without_raising(tmp_path, abstract):
    address = "\0ppcdm-gone-" + uuid.uuid4().hex if abstract else str(tmp_path / "notify")
    lis = Listener(address)
    env = "@" + address[1:] if abstract else address
    n = SystemdNotifier({"NOTIFY_SOCKET": env})
    assert n.watchdog()
    lis.close()  # the peer goes away (systemd restarted, or the socket file removed)
    if not abstract:
        os.unlink(address)
    assert n.watchdog() is False
    assert n.status("still here") is False
    assert (n.sent, n.dropped) == (1, 2)
    n.close()


def test_a_full_socket_never_blocks_the_sender(tmp_path):
    """The peer does not read: its queue fills; sends fail at once and are counted."""
    path = str(tmp_path / "notify")
    peer = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    peer.bind(path)
    try:
        n = SystemdNotifier({"NOTIFY_SOCKET": path})
        # A blocking send on a full datagram socket whose peer never reads waits forever, so
        # the sends returning at all (with drops) is the proof; the thread's join timeout only
        # keeps a regression from hanging the suite (no per-send timing: that is a benchmark's
        # job, and a loaded machine preempts any one send).
        sender = threading.Thread(target=lambda: [n.status("x" * 200) for _ in range(5000)])
        sender.start()
        sender.join(60.0)
        assert not sender.is_alive(), "a send blocked on the full socket"
        assert n.dropped > 0
        assert n.sent + n.dropped == 5000
        n.close()
    finally:
        peer.close()


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({"WATCHDOG_USEC": "1000000"}, 1.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}, 2.0),
        ({"WATCHDOG_USEC": "1000000", "WATCHDOG_PID": str(os.getpid() + 100000)}, None),
        ({"WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"}, None),
        ({"WATCHDOG_USEC": "soon"}, None),
        ({}, None),
    ],
    ids=["no-pid", "own-pid", "other-pid", "pid-1", "garbage", "unset"],
)
def test_watchdog_period_and_watchdog_pid(tmp_path, env, expected):
    n = SystemdNotifier({"NOTIFY_SOCKET": str(tmp_path / "nobody"), **env})
    assert n.watchdog_s == expected
    n.close()


def test_the_daemon_feeds_the_watchdog_in_every_state_while_the_loop_runs(tmp_path):
    """``Daemon._feed_watchdog`` (called from the tick) against a real listener, no daemon run:
    WATCHDOG=1 at most every watchdog_s / 2 in every state, healthy backend or not (the
    watchdog says the loop is alive: a latched SAFE must not be restarted by systemd); the
    health goes in STATUS= once a second whatever the state."""
    path = str(tmp_path / "notify")
    lis = Listener(path)
    try:
        d = Daemon(DEMO, load_rig(DEMO))
        d.notifier = SystemdNotifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000"})
        healthy = {"ok": True}
        d.backend = SimpleNamespace(healthy=lambda: healthy["ok"])
        sup = SimpleNamespace(state=State.ACTIVE)
        d.controller = SimpleNamespace(supervisor=sup)
        d.snap = SensorSnapshot()
        d.snap.theta_x_rad, d.snap.theta_y_rad = 0.01, -0.02
        d.snap.tension_n = [20.0, 21.0, 22.0]
        plan = [  # (t, state, backend healthy, expect a WATCHDOG=1)
            (0.00, State.PRETENSION, True, True),
            (0.25, State.ACTIVE, True, False),  # less than half a period since the last
            (0.50, State.ACTIVE, True, True),
            (1.00, State.HOLD, True, True),
            (1.50, State.STOPPING, True, True),
            (2.00, State.FAULT, True, True),
            (2.50, State.SAFE, True, True),
            (3.00, State.IDLE, True, True),
            (3.50, State.ACTIVE, False, True),  # the bus notifier died: STATUS says so
            (3.75, State.ACTIVE, False, False),  # less than half a period since the last
            (4.00, State.ACTIVE, True, True),
        ]
        for t, state, ok, want in plan:
            sent = d.notifier.sent
            healthy["ok"] = ok
            sup.state = state
            n_before = len(lis.messages)
            d._feed_watchdog(t, state)
            deadline = time.monotonic() + 1.0
            while len(lis.messages) < n_before + (d.notifier.sent - sent):
                assert time.monotonic() < deadline
                time.sleep(0.005)
            new = [m.fields for m in lis.messages[n_before:]]
            assert (["WATCHDOG=1"] in new) == want, (t, state, ok, new)
        statuses = [f for m in lis.messages for f in m.fields if f.startswith("STATUS=")]
        assert len(statuses) == 5  # t = 0, 1, 2, 3, 4
        assert statuses[2].startswith("STATUS=FAULT, disarmed; bus ok; ")
        assert statuses[3].startswith("STATUS=IDLE, disarmed; bus ok; ")
        assert all(STATUS_LINE.match(s) for s in statuses), statuses
        d.notifier.close()
    finally:
        lis.close()


# --- the daemon against a real NOTIFY_SOCKET listener ------------------------------------------
DURATION_S = 12.0  # room for a reload that takes seconds on a loaded machine (below)


@pytest.fixture(scope="module")
def notify_run(tmp_path_factory):
    """One daemon run: READY, ~2.5 s of ACTIVE, SIGHUP with a changed gain, then its
    ``duration_s`` ends it with a safe stop. Returns everything observed."""
    tmp = tmp_path_factory.mktemp("notify")
    cfg_path = write_demo_config(tmp, duration_s=DURATION_S)
    d = DaemonProcess(
        cfg_path, {"WATCHDOG_USEC": str(WATCHDOG_USEC)}, notify_socket=tmp / "notify.sock"
    )
    lis = d.listener
    try:
        i_ready = d.wait_ready(timeout_s=60.0)
        time.sleep(2.5)
        cfg = yaml.safe_load(cfg_path.read_text())
        cfg["controller"]["hold"]["stiffness_n_m"] = 700.0
        cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
        i_hup = len(lis.messages)
        t_hup = time.time()
        d.proc.send_signal(signal.SIGHUP)
        rc = d.wait(DURATION_S + 30.0)
        time.sleep(0.2)  # the last datagrams
    finally:
        d.close()
    return SimpleNamespace(
        rc=rc,
        lines=d.lines,
        log=d.log(),
        loop=d.loop_figures(),
        msgs=list(lis.messages),
        i_ready=i_ready,
        i_hup=i_hup,
        t_hup=t_hup,
    )


def test_daemon_run_ends_cleanly(notify_run):
    assert notify_run.rc == 0, notify_run.log
    assert "Traceback" not in notify_run.log


def test_ready_only_after_drives_enabled_and_the_loop_is_active(notify_run):
    r = notify_run
    msgs = r.msgs
    ready = msgs[r.i_ready]
    # READY=1 carries the state, and is the first READY of the run
    assert ready.fields == ["READY=1", "STATUS=ACTIVE"]
    assert find_datagram(msgs, "READY=1") == r.i_ready
    # ... it was sent after the drives were enabled (log time <= send time <= arrival time)
    assert ready.wall_s >= log_time(r.lines, "drives enabled")
    # ... and after the loop had run: a periodic STATUS from the first tick (PRETENSION) and a
    # WATCHDOG=1 came before it
    before = [f for m in msgs[: r.i_ready] for f in m.fields]
    assert any(STATUS_LINE.match(f) and f.startswith("STATUS=PRETENSION") for f in before), before
    assert "WATCHDOG=1" in before
    assert not any(f.startswith("STATUS=ACTIVE") for f in before)


def test_watchdog_from_the_loop_at_half_the_period_while_running(notify_run):
    r = notify_run
    msgs = r.msgs
    i_end = find_datagram(msgs, "STATUS=stopped")
    assert i_end is not None
    wd = [m.mono_s for m in msgs[:i_end] if m.fields == ["WATCHDOG=1"]]
    half = WATCHDOG_USEC / 2e6
    loop = r.loop
    # The loop sends on the first tick at least half a watchdog period after the last send
    # (loop time); a tick comes at most loop.max_tick_gap_s() late, as this run's own loop
    # figures say, and the listener's thread may wake late like the loop's did (its worst
    # wake-up latency, plus 50 ms): so every gap is within [half - recv, half + gap + recv].
    recv = 0.05 + loop.latency_max_s
    longest = half + loop.max_tick_gap_s() + recv
    span = loop.span_s()
    print(f"WATCHDOG=1 x{len(wd)} over {span:.2f} s of loop; {loop.describe()}")
    # the loop ran ~DURATION_S + the 1 s stop ramp: one WATCHDOG=1 per half period, never more
    assert span / longest - 2 <= len(wd) <= span / half + 1, (len(wd), span, longest)
    gaps = [b - a for a, b in itertools.pairwise(wd)]
    assert half * 0.9 <= statistics.median(gaps) <= half * 1.2, gaps
    assert half - recv <= min(gaps) and max(gaps) <= longest, (gaps, half - recv, longest)
    # none once the loop has ended (the last STOPPING=1 is sent after the loop)
    assert all(m.fields != ["WATCHDOG=1"] for m in msgs[i_end:])


def test_status_lines_carry_state_and_figures(notify_run):
    r = notify_run
    periodic = [(m.mono_s, f) for m in r.msgs for f in m.fields if STATUS_LINE.match(f)]
    states = {STATUS_LINE.match(f).group(1) for _, f in periodic}
    assert {"PRETENSION", "ACTIVE"} <= states, states
    # about once a second (loop time) over the ~8 s the loop ran: at most one per second,
    # at least one per second plus the longest tick gap this run's loop measured
    span, gap = notify_run.loop.span_s(), notify_run.loop.max_tick_gap_s()
    assert span / (1.0 + gap) - 2 <= len(periodic) <= span + 1, (len(periodic), span, gap)
    active = [f for _, f in periodic if f.startswith("STATUS=ACTIVE")]
    assert active
    for f in active:  # in ACTIVE every figure is a real one, the tensions within the limits
        assert "nan" not in f, f
        tensions = [int(x) for x in STATUS_LINE.match(f).groups()[1:]]
        assert all(5 <= t <= 300 for t in tensions), f


def test_stopping_at_the_end(notify_run):
    r = notify_run
    stops = [i for i, m in enumerate(r.msgs) if m.fields[0] == "STOPPING=1"]
    assert len(stops) == 2, [r.msgs[i].fields for i in stops]
    first, last = (r.msgs[i].fields for i in stops)
    assert first == ["STOPPING=1", f"STATUS=safe stop: duration {DURATION_S:g} s reached"]
    assert last == ["STOPPING=1", "STATUS=stopped: stopped"]
    assert stops[-1] == len(r.msgs) - 1  # the very last datagram
    assert find_datagram(r.msgs, "READY=1", stops[0]) is None


def test_sighup_sends_reloading_then_ready(notify_run):
    r = notify_run
    i_rel = find_datagram(r.msgs, "RELOADING=1", r.i_hup)
    assert i_rel is not None, [m.fields for m in r.msgs[r.i_hup :]]
    assert find_datagram(r.msgs, "RELOADING=1") == i_rel  # only after the SIGHUP
    rel = r.msgs[i_rel].fields
    assert rel[0] == "RELOADING=1"
    usec = int(re.fullmatch(r"MONOTONIC_USEC=(\d+)", rel[1]).group(1))
    assert abs(usec / 1e6 - r.msgs[i_rel].mono_s) < 1.0  # the same CLOCK_MONOTONIC as ours
    i_ready = find_datagram(r.msgs, "READY=1", i_rel)
    assert i_ready is not None
    assert r.msgs[i_ready].fields == ["READY=1", "STATUS=tuning reloaded"]
    # a bound against a reload that hangs, not a speed figure: the reload validates the file in
    # a child process (imports, the bus file's EDS files), 2.2-4.2 s on a loaded 2-core machine
    assert r.msgs[i_ready].wall_s - r.t_hup < 15.0
    assert "reload validated" in r.log


def test_watchdog_is_sent_from_the_loop_thread(tmp_path):
    """Instrumented run (a sitecustomize in PYTHONPATH wraps ``SystemdNotifier.watchdog``): every
    WATCHDOG=1 comes from the main thread with ``FixedRateLoop.run`` on the stack, never from
    a free-running thread."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(
        "import sys, threading\n"
        "from ppcdm_ctrl.runtime import sdnotify\n"
        "def watchdog(self):\n"
        "    f, in_loop = sys._getframe(1), False\n"
        "    while f is not None:\n"
        "        c = f.f_code\n"
        "        if c.co_name == 'run' and c.co_filename.endswith('loop.py'):\n"
        "            in_loop = True\n"
        "        f = f.f_back\n"
        "    who = threading.current_thread().name + (':loop' if in_loop else ':other')\n"
        "    return self.notify('WATCHDOG=1', 'X_TEST_SENDER=' + who)\n"
        "sdnotify.SystemdNotifier.watchdog = watchdog\n"
    )
    cfg_path = write_demo_config(tmp_path, duration_s=2.0)
    env = {
        "WATCHDOG_USEC": "200000",
        "PYTHONPATH": os.pathsep.join([str(hook), os.environ.get("PYTHONPATH", "")]),
    }
    d = DaemonProcess(cfg_path, env, notify_socket=tmp_path / "notify.sock")
    lis = d.listener
    try:
        rc = d.wait(60.0)
    finally:
        d.kill()
        time.sleep(0.1)
        d.close()
    assert rc == 0, d.log()
    senders = [f for m in lis.messages for f in m.fields if f.startswith("X_TEST_SENDER=")]
    # ~3 s of loop at one per 0.1 s, each up to the longest tick gap this run's loop measured
    loop = d.loop_figures()
    assert len(senders) >= loop.span_s() / (0.1 + loop.max_tick_gap_s()) - 2, (senders, loop)
    assert set(senders) == {"X_TEST_SENDER=MainThread:loop"}


def test_no_notify_socket_no_datagram_no_error(tmp_path):
    """Outside systemd the daemon runs the same way, silently: a listener that it is not told
    about hears nothing, the log has no error, and the run is the usual safe one."""
    cfg_path = write_demo_config(tmp_path, duration_s=1.0)
    lis = Listener(tmp_path / "notify.sock")
    d = DaemonProcess(cfg_path, {"WATCHDOG_USEC": str(WATCHDOG_USEC)})
    try:
        rc = d.wait(60.0)
    finally:
        d.kill()
        lis.close()
    log = d.log()
    assert rc == 0, log
    assert lis.messages == []
    bad = [
        line
        for line in d.lines
        if re.search(r"\b(WARNING|ERROR|CRITICAL)\b|Traceback", line) and "real-time:" not in line
    ]
    assert bad == [], bad
    for text in ("drives enabled", "PRETENSION -> ACTIVE", "STOPPING -> IDLE", "drives disabled"):
        assert text in log
