"""Foxglove: ``ppcdm export --mcap`` read back with the ``mcap`` reader, and ``ppcdm view
--foxglove``'s WebSocket server read with a WebSocket client speaking Foxglove's protocol."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest
import websockets
from mcap.reader import make_reader
from test_view_playback import FAULT_ROW, N_ROWS, RATE_HZ, RIG, _row
from test_view_playback import recording_dir as recording_dir  # the fixture

from ppcdm_ctrl.recording.schema import TICK_SCHEMA
from ppcdm_ctrl.tools.view.foxglove_out import EVENT_TOPIC, TICK_TOPIC, FoxgloveServer
from ppcdm_ctrl.tools.view.playback import load_recording
from ppcdm_ctrl.tools.view.server import Hub


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", *args], capture_output=True, text=True, timeout=60
    )


def test_export_mcap_is_read_back_by_the_mcap_reader(tmp_path, recording_dir):
    out = tmp_path / "run.mcap"
    r = _cli("export", "--mcap", str(out), str(recording_dir))
    assert r.returncode == 0, r.stderr
    assert f"{N_ROWS} ticks and 3 events" in r.stdout
    rec = load_recording([recording_dir])
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {TICK_TOPIC, EVENT_TOPIC}
        assert all(c.message_encoding == "json" for c in topics.values())
        schema = summary.schemas[topics[TICK_TOPIC].schema_id]
        assert schema.encoding == "jsonschema" and b"theta_deg" in schema.data
        ticks, events = [], []
        for _, channel, message in reader.iter_messages(log_time_order=False):
            body = json.loads(message.data)
            (ticks if channel.topic == TICK_TOPIC else events).append((message.log_time, body))
    assert len(ticks) == N_ROWS
    assert [b["state"] for _, b in ticks[FAULT_ROW - 1 : FAULT_ROW + 1]] == ["ACTIVE", "FAULT"]
    k = 100
    assert ticks[k][1]["theta_deg"][0] == pytest.approx(math.degrees(_row(k)[2]))
    expect_ns = (rec.wall0_s + k / RATE_HZ) * 1e9
    assert abs(ticks[k][0] - expect_ns) < 1e3  # the tick's wall time, to the microsecond
    times = [t for t, _ in ticks]
    assert times == sorted(times)
    assert [b.get("target") for _, b in events] == [None, "FAULT", "SAFE"]
    assert "EMCY" in events[1][1]["cause"]


def test_export_refuses_what_replay_refuses(tmp_path):
    missing = str(tmp_path / "nowhere")
    export = _cli("export", "--mcap", str(tmp_path / "x.mcap"), missing)
    replay = _cli("replay", missing)
    assert export.returncode == 2 and replay.returncode == 2
    assert export.stderr.removeprefix("ppcdm export: ") == replay.stderr.removeprefix(
        "ppcdm replay: "
    )
    assert not (tmp_path / "x.mcap").exists()


def _hello() -> dict:
    return {
        "type": "hello",
        "columns": list(TICK_SCHEMA.names),
        "rate_hz": RATE_HZ,
        "stream_hz": 25.0,
        "run_id": "r",
        "rig": RIG.model_dump(mode="json"),
        "transitions": [],
    }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_foxglove_server_publishes_the_views_ticks(tmp_path):
    fox = FoxgloveServer("127.0.0.1", _free_port())
    hub = Hub(str(tmp_path / "none.sock"), read_only=True)
    hub.sinks.append(fox)
    hub.take(_hello())
    stop = threading.Event()

    def daemon_side() -> None:  # rows arriving from the daemon, as the hub takes them
        k = 0
        while not stop.is_set():
            hub.take({"type": "tick", "t_s": 1.0, "wall_s": time.time(), "v": list(_row(k))})
            k += 1
            time.sleep(0.02)

    async def client() -> dict:
        url = f"ws://127.0.0.1:{fox.port}"
        protocols = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
        async with websockets.connect(url, subprotocols=protocols) as ws:
            channels: dict[str, int] = {}
            async with asyncio.timeout(10):
                while TICK_TOPIC not in channels:
                    msg = await ws.recv()
                    if isinstance(msg, str):
                        doc = json.loads(msg)
                        if doc.get("op") == "advertise":
                            channels.update({c["topic"]: c["id"] for c in doc["channels"]})
                await ws.send(
                    json.dumps(
                        {
                            "op": "subscribe",
                            "subscriptions": [{"id": 7, "channelId": channels[TICK_TOPIC]}],
                        }
                    )
                )
                while True:
                    msg = await ws.recv()
                    if isinstance(msg, bytes) and msg[0] == 0x01:  # message data
                        sub, log_time = struct.unpack_from("<IQ", msg, 1)
                        assert sub == 7 and abs(log_time / 1e9 - time.time()) < 60
                        return json.loads(msg[13:])

    thread = threading.Thread(target=daemon_side, daemon=True)
    thread.start()
    try:
        body = asyncio.run(client())
    finally:
        stop.set()
        thread.join(5)
        fox.stop()
    assert body["state"] == "ACTIVE" and len(body["tension_n"]) == 3
    assert isinstance(body["theta_deg"][0], float)
