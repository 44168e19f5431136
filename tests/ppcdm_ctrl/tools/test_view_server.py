"""``ppcdm view``'s server against an in-process daemon socket (the real ControlServer and
StreamPublisher, a fake supervisor): the page's messages, the command checks (read-only, origin,
token), the daemon going and coming back, the Host check, the token file and a port in use."""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import math
import os
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from aiohttp.test_utils import TestClient, TestServer
from shipped_config import DEMO_FILE

from ppcdm_ctrl.control.supervisor import State, Transition
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.recording.schema import TICK_SCHEMA
from ppcdm_ctrl.runtime.control_socket import Authoriser, ControlServer
from ppcdm_ctrl.runtime.stream import StreamPublisher
from ppcdm_ctrl.tools.view.server import TOKEN_HEADER, Hub, make_app
from ppcdm_ctrl.tools.view.token import write_token

TOKEN = "t0ken-for-the-tests"
RIG = load_rig(DEMO_FILE)


class FakeSupervisor:
    def __init__(self) -> None:
        self.transitions: collections.deque[Transition] = collections.deque(maxlen=256)
        self.n_transitions = 0


class FakeDaemon:
    """The daemon's socket with its stream: commands answered and recorded, rows set by hand."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.commands: list[str] = []
        self.sup = FakeSupervisor()
        self.pub = StreamPublisher(
            50.0,
            self.sup,
            lambda: 0.0,
            lambda: {
                "columns": list(TICK_SCHEMA.names),
                "rate_hz": 200.0,
                "run_id": "run-x",
                "rig": RIG.model_dump(mode="json"),
            },
            lambda: {"state": "ACTIVE", "armed": True, "latched": False},
        )
        self.server = ControlServer(
            path,
            lambda: {"state": "ACTIVE"},
            self.handle,
            Authoriser(None, None),
            subscribe=lambda conn, peer: self.pub.subscribe(conn, peer.user),
        )

    def handle(self, command, peer):
        self.commands.append(command)
        return {"ok": command != "reset", "message": f"{command} by {peer.user}"}

    def start(self) -> FakeDaemon:
        self.pub.start()
        self.server.start()
        return self

    def row(self, state: State, theta_x_rad: float) -> tuple:
        values = {name: 0.0 for name in TICK_SCHEMA.names}
        for name in TICK_SCHEMA.string_names:
            values[name] = ""
        values.update(
            t_s=1000.0 + theta_x_rad,
            state=float(state.value),
            theta_x_meas_rad=theta_x_rad,
            theta_y_meas_rad=math.nan,
            T1_meas_n=42.0,
            slew_rad=RIG.crane.slew_rad,
            luff_rad=RIG.crane.luff_rad,
            hoist_m=RIG.payload.hoist_length_m,
        )
        return tuple(values[n] for n in TICK_SCHEMA.names)

    def transition(self, source: State, target: State, cause: str) -> None:
        self.sup.transitions.append(Transition(1000.0, source, target, cause))
        self.sup.n_transitions += 1

    def stop(self) -> None:
        self.server.close()
        self.pub.stop()


async def _client(hub: Hub, token: str | None = TOKEN) -> TestClient:
    client = TestClient(TestServer(make_app(hub, token, "127.0.0.1"), host="127.0.0.1"))
    await client.start_server()
    return client


async def _next(ws, kind: str, timeout_s: float = 10.0, where=lambda m: True) -> dict:
    async with asyncio.timeout(timeout_s):
        while True:
            msg = json.loads(await ws.receive_str())
            if msg["type"] == kind and where(msg):
                return msg


def _origin(client: TestClient) -> dict[str, str]:
    return {"Origin": f"http://{client.host}:{client.port}"}


def test_the_page_gets_a_snapshot_ticks_events_and_the_daemon_coming_back(tmp_path):
    sock = tmp_path / "d.sock"

    async def scenario() -> None:
        hub = Hub(str(sock), read_only=False)
        follower = asyncio.ensure_future(hub.follow())
        client = await _client(hub)
        daemon = None
        try:
            page = await client.get("/")
            assert page.status == 200 and "theta-chart" in await page.text()
            assert "default-src 'self'" in page.headers["Content-Security-Policy"]
            script = await client.get("/static/view.js")
            assert script.status == 200
            ws = await client.ws_connect("/ws", headers=_origin(client))
            snap = await _next(ws, "snapshot")
            assert snap["daemon"]["up"] is False
            down = snap["daemon"]["why"]
            if "connecting" in down:
                down = (await _next(ws, "daemon"))["why"]
            assert "no ppcdm daemon answers" in down
            daemon = FakeDaemon(sock).start()  # the daemon comes up: the view reconnects
            snap = await _next(ws, "snapshot", where=lambda m: m["daemon"]["up"])
            assert snap["config"]["t_max_n"] == RIG.controller.limits.t_max_n
            assert snap["config"]["weight_n"] == pytest.approx(RIG.weight_n)
            assert snap["config"]["read_only"] is False
            daemon.pub.latest = daemon.row(State.ACTIVE, math.radians(0.5))
            tick = await _next(ws, "tick")
            assert tick["state"] == "ACTIVE"
            assert tick["theta_deg"][0] == pytest.approx(0.5)
            assert tick["theta_deg"][1] is None  # NaN in the row: no number on the page
            assert tick["tension_n"][0] == 42.0
            assert tick["deck_cm"][0] is None  # needs both angles
            daemon.pub.latest = daemon.row(State.ACTIVE, math.radians(0.25))
            daemon.row(State.ACTIVE, 0.0)
            # both angles: a deck position and three cable lengths
            row = list(daemon.row(State.SAFE, math.radians(1.0)))
            row[TICK_SCHEMA.names.index("theta_y_meas_rad")] = 0.0
            daemon.pub.latest = tuple(row)
            tick = await _next(ws, "tick", where=lambda m: m["state"] == "SAFE")
            assert tick["deck_cm"][0] is not None and all(x > 0 for x in tick["length_m"])
            daemon.transition(State.ACTIVE, State.SAFE, "drive fault: drive 2 EMCY 0x2310")
            event = await _next(ws, "event")
            assert event["kind"] == "transition" and "EMCY" in event["cause"]
            daemon.stop()  # the daemon goes: the page is told
            gone = await _next(ws, "daemon")
            assert gone["up"] is False
            await ws.close()
        finally:
            follower.cancel()
            await client.close()
            if daemon is not None:
                daemon.stop()

    asyncio.run(scenario())


def test_commands_need_this_origin_and_the_token_and_reach_the_daemon(tmp_path):
    sock = tmp_path / "d.sock"
    daemon = FakeDaemon(sock).start()

    async def scenario() -> None:
        client = await _client(Hub(str(sock), read_only=False))
        try:
            good = {**_origin(client), TOKEN_HEADER: TOKEN}
            for headers, why in (
                ({}, "does not come from this view"),
                ({TOKEN_HEADER: TOKEN}, "does not come from this view"),
                ({"Origin": "http://evil.example", TOKEN_HEADER: TOKEN}, "does not come"),
                (_origin(client), "wrong or missing token"),
                ({**_origin(client), TOKEN_HEADER: TOKEN + "x"}, "wrong or missing token"),
            ):
                r = await client.post("/api/command/arm", headers=headers)
                assert r.status == 403, headers
                assert why in (await r.json())["message"]
            assert daemon.commands == []  # nothing reached the daemon
            r = await client.post("/api/command/arm", headers=good)
            assert r.status == 200 and await r.json() == {"ok": True, "message": "arm by root"}
            r = await client.post("/api/command/reset", headers=good)
            answer = await r.json()
            assert r.status == 200 and answer["ok"] is False  # the daemon's refusal, passed on
            r = await client.post("/api/command/reload", headers=good)
            assert r.status == 404  # not a command of the page
            assert daemon.commands == ["arm", "reset"]
            r = await client.get("/", headers={"Host": "rebound.example:8050"})
            assert r.status == 421
        finally:
            await client.close()

    try:
        asyncio.run(scenario())
    finally:
        daemon.stop()


def test_a_read_only_view_refuses_commands_and_says_so(tmp_path):
    async def scenario() -> None:
        hub = Hub(str(tmp_path / "none.sock"), read_only=True)
        client = await _client(hub, token=None)
        try:
            r = await client.post("/api/command/stop", headers=_origin(client))
            assert r.status == 403 and "read-only" in (await r.json())["message"]
            ws = await client.ws_connect("/ws", headers=_origin(client))
            assert (await _next(ws, "snapshot"))["config"]["read_only"] is True
            await ws.close()
        finally:
            await client.close()

    asyncio.run(scenario())


def test_a_command_with_no_daemon_is_a_clear_503(tmp_path):
    async def scenario() -> None:
        client = await _client(Hub(str(tmp_path / "none.sock"), read_only=False))
        try:
            r = await client.post(
                "/api/command/arm", headers={**_origin(client), TOKEN_HEADER: TOKEN}
            )
            assert r.status == 503 and "no ppcdm daemon answers" in (await r.json())["message"]
        finally:
            await client.close()

    asyncio.run(scenario())


def test_the_token_file_is_owner_only(tmp_path):
    path = tmp_path / "rt" / "ppcdm-view" / "token-8050"
    path.parent.parent.mkdir()
    write_token(path, "abc")
    assert path.read_text() == "abc\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    write_token(path, "def")  # a new view replaces it
    assert path.read_text() == "def\n"


def _view(*args: str, env: dict | None = None, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "view", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **(env or {})},
        **kw,
    )


def test_a_port_in_use_is_one_line_and_exit_1(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        env = {"XDG_RUNTIME_DIR": str(tmp_path)}
        p = _view("--socket", str(tmp_path / "s.sock"), "--listen", f"127.0.0.1:{port}", env=env)
        out, err = p.communicate(timeout=60)
    assert p.returncode == 1, out + err
    assert err.strip() == f"ppcdm view: cannot listen on 127.0.0.1:{port}: address already in use"
    assert not (tmp_path / "ppcdm-view" / f"token-{port}").exists()  # removed again


@pytest.mark.parametrize(
    ("listen", "why"),
    [("8050", "give HOST:PORT"), ("127.0.0.1:99999", "not in 1..65535"), ("example.com:80", "")],
)
def test_a_bad_listen_address_is_bad_input(listen, why):
    p = _view("--listen", listen)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2 and why in err


def test_the_view_prints_its_address_and_token_and_stops_on_sigterm(tmp_path):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = {"XDG_RUNTIME_DIR": str(tmp_path)}
    p = _view("--socket", str(tmp_path / "s.sock"), "--listen", f"127.0.0.1:{port}", env=env)
    try:
        first = p.stdout.readline()
        assert first.startswith(f"ppcdm view: http://127.0.0.1:{port}/#token="), first
        token = first.strip().rsplit("=", 1)[1]
        token_file = tmp_path / "ppcdm-view" / f"token-{port}"
        assert token_file.read_text().strip() == token
        assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
        p.terminate()
        assert p.wait(30) == 0
        assert not token_file.exists()
    finally:
        with contextlib.suppress(ProcessLookupError):
            p.kill()
        p.communicate(timeout=10)
