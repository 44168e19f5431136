"""``ppcdm view RECORDING``: a recording read as ``ppcdm replay`` reads it (the same refusals),
its transitions and operator events found, and played through the page's messages with a
position, a speed and seeks; commands are refused."""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from aiohttp.test_utils import TestClient, TestServer
from shipped_config import DEMO_FILE

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.recording.format import EVENT_START, recording_metadata
from ppcdm_ctrl.recording.schema import TICK_SCHEMA
from ppcdm_ctrl.recording.writer import Recorder
from ppcdm_ctrl.tools.replay import RecordingError
from ppcdm_ctrl.tools.view.playback import Player, load_recording
from ppcdm_ctrl.tools.view.server import Hub, make_app

RIG = load_rig(DEMO_FILE)
RATE_HZ = RIG.controller.rate_hz
N_ROWS = 600  # 3 s at 200 Hz
FAULT_ROW, SAFE_ROW = 300, 310


def _row(k: int) -> tuple:
    values: dict[str, object] = {name: 0.0 for name in TICK_SCHEMA.names}
    for name in TICK_SCHEMA.string_names:
        values[name] = ""
    state = State.ACTIVE if k < FAULT_ROW else State.FAULT if k < SAFE_ROW else State.SAFE
    values.update(
        t_s=500.0 + k / RATE_HZ,
        tick=float(k),
        dt_s=1.0 / RATE_HZ,
        state=float(state.value),
        theta_x_meas_rad=math.radians(0.1 * math.sin(k / 20)),
        theta_y_meas_rad=0.0,
        event_flags=float(EVENT_START) if k == 0 else 0.0,
        latency_s=1e-5,
        compute_s=4e-4,
        enable=1.0,
        slew_rad=RIG.crane.slew_rad,
        luff_rad=RIG.crane.luff_rad,
        hoist_m=RIG.payload.hoist_length_m,
    )
    if k >= FAULT_ROW:
        values["drive_fault"] = "drive 2 EMCY 0x2310"
    return tuple(values[n] for n in TICK_SCHEMA.names)


@pytest.fixture(scope="module")
def recording_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("rec")
    rec = Recorder(
        d,
        TICK_SCHEMA.names,
        metadata=recording_metadata(RIG, 0.0),
        string_columns=TICK_SCHEMA.string_names,
    ).start()
    for k in range(N_ROWS):
        rec.put(_row(k))
    rec.close()
    assert rec.written == N_ROWS
    return d


def test_a_recording_is_read_with_its_transitions_and_events(recording_dir):
    rec = load_recording([recording_dir])
    assert len(rec.rows) == N_ROWS and rec.duration_s == pytest.approx((N_ROWS - 1) / RATE_HZ)
    kinds = [(e["kind"], e.get("target"), e["row"]) for e in rec.events]
    assert kinds == [
        ("recorded", None, 0),
        ("transition", "FAULT", FAULT_ROW),
        ("transition", "SAFE", SAFE_ROW),
    ]
    assert "drive 2 EMCY" in rec.events[1]["cause"]
    assert "start" in rec.events[0]["message"]


def test_the_player_moves_at_its_speed_seeks_and_stops_at_the_end(recording_dir):
    p = Player(load_recording([recording_dir]))
    snap = p.snapshot()
    assert snap["config"]["playback"] is True and snap["config"]["read_only"] is True
    assert [t["state"] for t in snap["ticks"]] == ["ACTIVE"]
    assert snap["status"]["latency_us"]["p50"] == pytest.approx(10.0)
    out = p.advance(0.5)  # 0.5 s at 1x: row 100
    assert [m["type"] for m in out] == ["tick"] and p.row_at(p.position_s) == 100
    assert out[0]["theta_deg"][0] == pytest.approx(0.1 * math.sin(100 / 20), abs=1e-9)
    p.control({"type": "speed", "speed": 10.0})
    out = p.advance(0.12)  # 1.2 s more, to row 340: past the fault (row 300) and SAFE (310)
    assert [m.get("target") for m in out if m["type"] == "event"] == ["FAULT", "SAFE"]
    assert out[-1]["state"] == "SAFE"
    snap = p.control({"type": "seek", "position_s": 0.25})
    assert snap is not None and snap["ticks"][-1]["state"] == "ACTIVE"
    assert [e["kind"] for e in snap["events"]] == ["recorded"]  # only what came before
    assert p.control({"type": "speed", "speed": 3.3}) is None and p.speed == 10.0  # not offered
    p.advance(10.0)  # past the end
    assert p.position_s == pytest.approx(p.rec.duration_s) and p.playing is False
    again = p.control({"type": "play"})  # from the start again
    assert again is not None and p.position_s == 0.0 and p.playing


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize("what", ["missing", "empty dir", "no first file"])
def test_what_replay_refuses_view_refuses_in_the_same_words(tmp_path, recording_dir, what):
    if what == "missing":
        target = str(tmp_path / "nowhere")
    elif what == "empty dir":
        target = str(tmp_path)
    else:  # a copy of the run that lacks its file 0
        later = tmp_path / "later"
        later.mkdir()
        for f in sorted(recording_dir.glob("*.arrows")):
            (later / f.name).write_bytes(f.read_bytes())
        import pyarrow as pa

        f = sorted(later.glob("*.arrows"))[0]
        table = pa.ipc.open_stream(f.read_bytes()).read_all()
        meta = {**table.schema.metadata, b"ppcdm.file_seq": b"1"}
        with (
            pa.OSFile(str(f), "wb") as sink,
            pa.ipc.new_stream(sink, table.schema.with_metadata(meta)) as w,
        ):
            w.write_table(table)
        target = str(later)
    view = _cli("view", target)
    replay = _cli("replay", target)
    assert view.returncode == 2 and replay.returncode == 2, view.stderr + replay.stderr
    assert view.stderr.startswith("ppcdm view: ")
    assert view.stderr.removeprefix("ppcdm view: ") == replay.stderr.removeprefix("ppcdm replay: ")
    with pytest.raises(RecordingError):
        load_recording([target])


def test_a_played_recording_reaches_the_page_and_refuses_commands(recording_dir):
    rec = load_recording([recording_dir])

    async def scenario() -> None:
        app = make_app(Hub("", read_only=True), None, "127.0.0.1", rec)
        client = TestClient(TestServer(app, host="127.0.0.1"))
        await client.start_server()
        origin = {"Origin": f"http://{client.host}:{client.port}"}
        try:
            ws = await client.ws_connect("/ws", headers=origin)
            snap = json.loads(await ws.receive_str())
            assert snap["type"] == "snapshot" and snap["config"]["playback"] is True
            await ws.send_str(json.dumps({"type": "seek", "position_s": 2.0}))
            async with asyncio.timeout(10):
                while True:
                    m = json.loads(await ws.receive_str())
                    if m["type"] == "snapshot":
                        break
            assert m["ticks"][-1]["state"] == "SAFE"
            assert [e.get("target") for e in m["events"] if e["kind"] == "transition"] == [
                "FAULT",
                "SAFE",
            ]
            await ws.close()
            r = await client.post("/api/command/arm", headers={**origin, "X-PPCDM-Token": "x"})
            assert r.status == 403 and "plays a recording" in (await r.json())["message"]
        finally:
            await client.close()

    asyncio.run(scenario())
