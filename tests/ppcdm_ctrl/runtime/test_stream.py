"""The live stream: a subscriber gets the hello, the newest tick row at the stream's rate and
every event; a reader that stops reading is dropped without the publisher ever waiting for it;
subscribers hold none of the control socket's command slots; a real demo daemon streams."""

from __future__ import annotations

import collections
import json
import math
import os
import socket
import time

from daemon_harness import DaemonProcess, write_demo_config

from ppcdm_ctrl.control.supervisor import State, Transition
from ppcdm_ctrl.runtime.control_socket import (
    MAX_CLIENTS,
    Authoriser,
    ControlServer,
    Peer,
    request,
)
from ppcdm_ctrl.runtime.stream import (
    MAX_BACKLOG_BYTES,
    MAX_SUBSCRIBERS,
    StreamPublisher,
    clean,
    read_lines,
    subscribe,
)


class FakeSupervisor:
    """What the publisher reads of the supervisor: its transitions and their count."""

    def __init__(self) -> None:
        self.transitions: collections.deque[Transition] = collections.deque(maxlen=256)
        self.n_transitions = 0

    def add(self, t_s: float, source: State, target: State, cause: str) -> None:
        self.transitions.append(Transition(t_s, source, target, cause))
        self.n_transitions += 1


def _publisher(sup: FakeSupervisor, hz: float = 25.0) -> StreamPublisher:
    return StreamPublisher(
        hz, sup, lambda: 100.0, lambda: {"columns": ["t_s", "x"]}, lambda: {"state": "IDLE"}
    )


def _read_messages(sock: socket.socket) -> list[dict]:
    """Every complete line waiting on *sock* (non-blocking read until nothing is left)."""
    sock.setblocking(False)
    data = b""
    while True:
        try:
            chunk = sock.recv(65536)
        except BlockingIOError:
            break
        if not chunk:
            break
        data += chunk
    return [json.loads(line) for line in data.split(b"\n") if line]


def test_clean_replaces_non_finite_floats_for_json():
    assert clean({"a": [1.0, math.nan, "x"], "b": (math.inf, 2)}) == {
        "a": [1.0, None, "x"],
        "b": [None, 2],
    }


def test_a_subscriber_gets_the_hello_the_newest_row_and_every_event():
    sup = FakeSupervisor()
    sup.add(100.0, State.IDLE, State.PRETENSION, "start requested")  # before: in the hello
    pub = _publisher(sup)
    ours, theirs = socket.socketpair()
    try:
        assert not pub.active
        assert pub.subscribe(ours, "tester") is None
        assert pub.active
        pub.latest = (100.5, 1.0)
        pub.latest = (100.51, math.nan)  # the newest of a turn is what goes
        sup.add(100.6, State.ACTIVE, State.SAFE, "drive fault: drive 2 EMCY")
        pub.publish("command", command="reset", user="op", ok=True, message="latch cleared")
        pub.turn()
        pub.turn()  # nothing new: the same row is not sent twice
        got = _read_messages(theirs)
        kinds = [m["type"] for m in got]
        assert kinds[0] == "hello"
        hello = got[0]
        assert hello["columns"] == ["t_s", "x"] and hello["stream_hz"] == 25.0
        assert [t["cause"] for t in hello["transitions"]] == ["start requested"]
        ticks = [m for m in got if m["type"] == "tick"]
        assert [t["v"] for t in ticks] == [[100.51, None]]
        assert abs(ticks[0]["wall_s"] - (100.51 + time.time() - time.monotonic())) < 1.0
        events = [m for m in got if m["type"] == "event"]
        assert [(e["kind"], e.get("target"), e.get("command")) for e in events] == [
            ("transition", "SAFE", None),
            ("command", None, "reset"),
        ]
        assert events[0]["cause"] == "drive fault: drive 2 EMCY"
        assert math.isclose(events[0]["since_start_s"], 0.6)
        assert kinds.count("status") == 1  # once a second, not every turn
    finally:
        pub.stop()
        theirs.close()
    assert not pub.active


def test_a_reader_that_stops_reading_is_dropped_and_never_waited_for():
    sup = FakeSupervisor()
    pub = _publisher(sup)
    stuck, _peer = socket.socketpair()
    fine, fine_peer = socket.socketpair()
    try:
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        pub.subscribe(stuck, "stuck")
        pub.subscribe(fine, "fine")
        wide = tuple(float(i) for i in range(400))  # ~8 kB a row
        turns = 0
        while pub.subscribers == 2 and turns < 10 * MAX_BACKLOG_BYTES // 4000:
            pub.latest = (float(turns), *wide)
            pub.turn()  # would block forever on a blocking send to the stuck reader
            turns += 1
            _read_messages(fine_peer)  # the good reader keeps up
        assert pub.subscribers == 1, f"the stuck reader was never dropped in {turns} turns"
        assert pub.dropped_subscribers == 1
        pub.latest = (1e6, *wide)
        pub.turn()
        assert any(m.get("v", [0])[0] == 1e6 for m in _read_messages(fine_peer))
    finally:
        pub.stop()
        _peer.close()
        fine_peer.close()


def test_a_closed_reader_is_removed_without_counting_as_dropped():
    pub = _publisher(FakeSupervisor())
    ours, theirs = socket.socketpair()
    pub.subscribe(ours, "gone")
    theirs.close()
    for i in range(3):
        pub.latest = (float(i),)
        pub.turn()
    assert pub.subscribers == 0 and pub.dropped_subscribers == 0
    pub.stop()


def test_subscribers_are_bounded_and_hold_no_command_slot(tmp_path):
    path = tmp_path / "ctl.sock"
    pub = _publisher(FakeSupervisor()).start()
    server = ControlServer(
        path,
        lambda: {"state": "IDLE"},
        lambda command, peer: {"ok": True, "message": f"did {command}"},
        Authoriser(None, None),
        subscribe=lambda conn, peer: pub.subscribe(conn, peer.user),
    ).start()
    socks = []
    try:
        assert MAX_SUBSCRIBERS >= MAX_CLIENTS  # so that the test below fills every slot
        for _ in range(MAX_SUBSCRIBERS):
            s = subscribe(str(path))
            socks.append(s)
            assert next(read_lines(s))["type"] == "hello"
        # every subscriber is connected, and an operator still gets through
        assert request(path, "stop", timeout_s=5.0) == {"ok": True, "message": "did stop"}
        extra = subscribe(str(path))
        socks.append(extra)
        refusal = next(read_lines(extra))
        assert refusal["ok"] is False and "subscribers already" in refusal["message"]
        assert pub.subscribers == MAX_SUBSCRIBERS
    finally:
        for s in socks:
            s.close()
        server.close()
        pub.stop()


def test_subscribe_is_authorised_as_status():
    stranger = Peer(pid=1, uid=os.geteuid() + 54321, gid=os.geteuid() + 54321)
    assert Authoriser(None, None).allows(stranger, "subscribe")
    assert not Authoriser("root", None).allows(stranger, "subscribe")


def test_a_demo_daemon_streams_ticks_transitions_and_commands(tmp_path):
    config = write_demo_config(tmp_path, duration_s=None, autostart=True, stream_hz=20.0)
    d = DaemonProcess(config, notify_socket=tmp_path / "notify")
    try:
        d.wait_ready()
        sock = subscribe(str(tmp_path / "status.sock"))
        sock.settimeout(10.0)
        lines = read_lines(sock)
        hello = next(lines)
        assert hello["type"] == "hello" and hello["stream_hz"] == 20.0
        assert hello["columns"][0] == "t_s" and "T1_meas_n" in hello["columns"]
        assert hello["rig"]["controller"]["limits"]["t_max_n"] == 300.0
        assert [t["target"] for t in hello["transitions"]][-1] == "ACTIVE"
        answer = request(tmp_path / "status.sock", "reload")  # an event from a client thread
        ticks: list[dict] = []
        events: list[dict] = []
        start = time.monotonic()
        for m in lines:
            (ticks if m["type"] == "tick" else events).append(m)
            if time.monotonic() - start > 2.0 and any(e.get("kind") == "command" for e in events):
                break
        # the rate in the daemon's own time (the rows' t_s): a reader slowed by a busy machine
        # finds lines queued in the socket, so its wall clock would count them too fast
        span = ticks[-1]["t_s"] - ticks[0]["t_s"]
        rate = (len(ticks) - 1) / span
        assert 10.0 < rate < 30.0, f"{len(ticks)} ticks over {span:.2f} s of loop time at 20 Hz"
        i_state = hello["columns"].index("state")
        assert all(t["v"][i_state] == float(State.ACTIVE.value) for t in ticks)
        t = [x["t_s"] for x in ticks]
        assert t == sorted(t) and len(set(t)) == len(t)
        command = next(e for e in events if e.get("kind") == "command")
        assert command["command"] == "reload" and command["ok"] == answer["ok"]
        assert any(e.get("kind") == "reload" for e in events)
        assert any(m["type"] == "status" for m in events)
        sock.close()
        doc = request(tmp_path / "status.sock", "status")
        assert doc["stream"]["dropped_subscribers"] == 0
    finally:
        d.close()
