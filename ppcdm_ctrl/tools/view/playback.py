"""``ppcdm view RECORDING...``: a daemon recording played through the live page, with a time
slider, play/pause and a speed, so the same view serves debugging after the fact.

The recording is read as ``ppcdm replay`` reads it (:func:`ppcdm_ctrl.tools.replay.load_run`:
one run, every file from the first, no gap; the same refusals), with the config its files
carry. Each page gets its own position: the page sends ``play``, ``pause``, ``seek`` and
``speed``; the view sends what the live stream would have, at the recording's pace times the
speed: the row at the position (25 a second of the page's time), the events whose tick it
passed, and a ``playback`` message for the slider. A seek sends a fresh snapshot.

What a recording does not hold is said so, never made up: the causes of transitions (a
transition shows the drive's or the sensor's fault text when one is recorded at that tick),
the bus's health and the daemon's status; the loop's figures come from the recorded per-tick
wake-up and tick times.
"""

from __future__ import annotations

import asyncio
import bisect
import datetime
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.recording.format import (
    EVENT_RESET,
    EVENT_START,
    EVENT_STOP,
    EVENT_TUNING,
    META_STARTED,
)
from ppcdm_ctrl.runtime.stream import clean
from ppcdm_ctrl.tools.replay import RecordingError, load_run, rig_from_metadata
from ppcdm_ctrl.tools.view.derive import RowReader, page_config, state_name

FRAME_S = 0.04  # one message a 40 ms of the page's time (25 Hz, as the live stream)
HISTORY_S = 60.0
SPEEDS = (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0)
STATS_ROWS = 2048
FLAG_EVENTS = (
    (EVENT_START, "start: the controller started (an arm)"),
    (EVENT_STOP, "stop requested"),
    (EVENT_TUNING, "tuning reloaded"),
    (EVENT_RESET, "reset of SAFE by an operator"),
)
HARD_STATES = (State.HOLD.name, State.FAULT.name, State.SAFE.name)


@dataclass
class Recording:
    """One run's rows (in column order), its config and what was noted while reading it."""

    run_id: str
    columns: list[str]
    rows: list[tuple]
    t_s: np.ndarray
    wall0_s: float  # Unix time of the first row (from the run's start time)
    hello: dict
    notes: list[str]
    events: list[dict]

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) else 0.0


def load_recording(paths: Sequence[str | Path], run: str | None = None) -> Recording:
    """Read the run in *paths* as ``ppcdm replay`` does.

    :raises RecordingError: what ``ppcdm replay`` refuses, or a run with no rows.
    """
    from ppcdm_ctrl.recording.writer import read_recording_checked

    recorded = load_run(paths, run=run)
    notes = list(recorded.skipped)
    rig = rig_from_metadata(recorded.meta)
    columns = list(recorded.schema.names)
    rows: list[tuple] = []
    for f in recorded.files:
        table, torn = read_recording_checked(f)
        if torn:
            notes.append(f"{f}: ends in a torn batch (a crash mid-write): its last ticks are lost")
        have = [c for c in columns if c in table.column_names]
        data = [table.column(c).to_pylist() for c in have]
        missing = [c for c in columns if c not in have]
        defaults = recorded.schema.defaults
        for c in missing:
            data.append([defaults.get(c, math.nan)] * table.num_rows)
        order = [*have, *missing]
        index = [order.index(c) for c in columns]
        rows.extend(tuple(values[k] for k in index) for values in zip(*data, strict=True))
    if not rows:
        raise RecordingError(f"run {recorded.run_id}: its files hold no ticks")
    t = np.array([r[0] for r in rows], dtype=float)
    try:
        started = datetime.datetime.fromisoformat(recorded.meta.get(META_STARTED, ""))
        wall0 = started.timestamp()
    except ValueError:
        wall0 = 0.0
        notes.append("the run's start time is not recorded: times are from its first tick")
    hello = {
        "type": "hello",
        "columns": columns,
        "rate_hz": rig.controller.rate_hz,
        "stream_hz": 1.0 / FRAME_S,
        "run_id": recorded.run_id,
        "rig": rig.model_dump(mode="json"),
    }
    rec = Recording(recorded.run_id, columns, rows, t, wall0, hello, notes, [])
    rec.events = _events(rec)
    return rec


def _events(rec: Recording) -> list[dict]:
    """The transitions (state changes between rows) and operator events (event flags)."""
    i_state = rec.columns.index("state")
    i_flags = rec.columns.index("event_flags")
    i_drive = rec.columns.index("drive_fault")
    i_sensor = rec.columns.index("sensor_fault") if "sensor_fault" in rec.columns else None
    out: list[dict] = []
    prev = None
    for k, row in enumerate(rec.rows):
        wall = _wall(rec, k)
        flags = row[i_flags]
        if isinstance(flags, float) and math.isfinite(flags) and flags:
            for bit, text in FLAG_EVENTS:
                if int(flags) & bit:
                    out.append(
                        {
                            "type": "event",
                            "kind": "recorded",
                            "row": k,
                            "wall_s": wall,
                            "message": text,
                        }
                    )
        state = state_name(row[i_state])
        if prev is not None and state != prev:
            why = [x for x in (row[i_drive], row[i_sensor] if i_sensor is not None else "") if x]
            cause = "; ".join(why) if why and state in HARD_STATES else "(cause not recorded)"
            out.append(
                {
                    "type": "event",
                    "kind": "transition",
                    "row": k,
                    "wall_s": wall,
                    "source": prev,
                    "target": state,
                    "cause": cause,
                }
            )
        prev = state
    return out


def _wall(rec: Recording, k: int) -> float:
    return rec.wall0_s + float(rec.t_s[k] - rec.t_s[0])


class Player:
    """One page's position in a recording, and the messages it sends."""

    def __init__(self, rec: Recording) -> None:
        self.rec = rec
        self.reader = RowReader.from_hello(rec.hello)
        self.config = page_config(rec.hello, read_only=True) | {
            "playback": True,
            "duration_s": rec.duration_s,
            "speeds": SPEEDS,
            "notes": rec.notes,
        }
        self.position_s = 0.0  # from the first tick
        self.speed = 1.0
        self.playing = True
        self._event_rows = [e["row"] for e in rec.events]
        self._sent_row = -1

    def row_at(self, position_s: float) -> int:
        t = self.rec.t_s
        return max(0, min(len(t) - 1, int(np.searchsorted(t, t[0] + position_s, "right")) - 1))

    def tick_message(self, k: int) -> dict:
        row = self.rec.rows[k]
        return self.reader.tick({"t_s": row[0], "wall_s": _wall(self.rec, k), "v": row})

    def status(self, k: int) -> dict:
        """A status document from what the recording holds about the loop."""
        c = self.rec.columns
        lo = max(0, k - STATS_ROWS + 1)
        lat = np.array([r[c.index("latency_s")] for r in self.rec.rows[lo : k + 1]], float)
        comp = np.array([r[c.index("compute_s")] for r in self.rec.rows[lo : k + 1]], float)
        dt = np.array([r[c.index("dt_s")] for r in self.rec.rows[: k + 1]], float)
        period = 1.0 / self.rec.hello["rate_hz"]
        skipped = int(np.nansum(np.maximum(np.round(dt / period) - 1, 0)))

        def pct(x: np.ndarray) -> dict:
            x = x[np.isfinite(x)] * 1e6
            if not x.size:
                return {"p50": None, "p99": None, "max": None}
            p50, p99 = np.percentile(x, (50, 99))
            return {"p50": float(p50), "p99": float(p99), "max": float(x.max())}

        state = state_name(self.rec.rows[k][c.index("state")])
        return {
            "state": state,
            "armed": self.rec.rows[k][c.index("enable")] == 1.0,
            "latched": state in (State.FAULT.name, State.SAFE.name),
            "latch_cause": "(recorded: see the events)",
            "run_id": self.rec.run_id,
            "rate_hz": self.rec.hello["rate_hz"],
            "ticks": k + 1,
            "overruns": "not recorded",
            "skipped_cycles": skipped,
            "latency_us": pct(lat),
            "compute_us": pct(comp),
            "uptime_s": float(self.rec.t_s[k] - self.rec.t_s[0]),
            "health": {"recording": "played back", "hal_read_errors": "–", "hal_write_errors": "–"},
            "recorded": len(self.rec.rows),
            "dropped": "–",
        }

    def snapshot(self) -> dict:
        k = self.row_at(self.position_s)
        t_now = self.rec.t_s[k]
        first = int(np.searchsorted(self.rec.t_s, t_now - HISTORY_S, "left"))
        step = max(1, round(FRAME_S * self.rec.hello["rate_hz"]))
        ticks = [self.tick_message(j) for j in range(first, k + 1, step)]
        self._sent_row = k
        return {
            "type": "snapshot",
            "daemon": {"type": "daemon", "up": True, "why": ""},
            "config": self.config,
            "status": self.status(k),
            "events": [e for e in self.rec.events if e["row"] <= k][-50:],
            "ticks": ticks,
        }

    def playback(self) -> dict:
        return {
            "type": "playback",
            "position_s": self.position_s,
            "speed": self.speed,
            "playing": self.playing,
            "duration_s": self.rec.duration_s,
        }

    def advance(self, elapsed_s: float) -> list[dict]:
        """The messages for *elapsed_s* of the page's time at the current speed."""
        if self.playing:
            self.position_s = min(self.rec.duration_s, self.position_s + elapsed_s * self.speed)
            if self.position_s >= self.rec.duration_s:
                self.playing = False
        k = self.row_at(self.position_s)
        out: list[dict] = []
        if k != self._sent_row:
            lo = bisect.bisect_right(self._event_rows, self._sent_row)
            hi = bisect.bisect_right(self._event_rows, k)
            if k > self._sent_row:
                out.extend(self.rec.events[lo:hi])
            out.append(self.tick_message(k))
            self._sent_row = k
        return out

    def control(self, msg: dict) -> dict | None:
        """Apply a page's request; a new snapshot when the position jumped."""
        kind = msg.get("type")
        if kind == "play":
            if self.position_s >= self.rec.duration_s:
                self.position_s = 0.0
                self.playing = True
                return self.snapshot()
            self.playing = True
        elif kind == "pause":
            self.playing = False
        elif kind == "speed" and msg.get("speed") in SPEEDS:
            self.speed = float(msg["speed"])
        elif kind == "seek" and isinstance(msg.get("position_s"), int | float):
            self.position_s = max(0.0, min(self.rec.duration_s, float(msg["position_s"])))
            return self.snapshot()
        return None


async def play(ws: Any, rec: Recording) -> None:
    """Serve one page: frames at FRAME_S while it is open, its requests as they come."""
    from aiohttp import WSMsgType

    player = Player(rec)
    send = ws.send_str

    async def frames() -> None:
        loop = asyncio.get_running_loop()
        last = loop.time()
        while not ws.closed:
            await asyncio.sleep(FRAME_S)
            now = loop.time()
            for m in player.advance(now - last):
                await send(_text(m))
            await send(_text(player.playback()))
            last = now

    await send(_text(player.snapshot()))
    await send(_text(player.playback()))
    task = asyncio.ensure_future(frames())
    try:
        async for msg in ws:
            if msg.type != WSMsgType.TEXT:
                break
            try:
                request = json.loads(msg.data)
            except ValueError:
                continue
            if isinstance(request, dict):
                reply = player.control(request)
                if reply is not None:
                    await send(_text(reply))
    except ConnectionError:
        pass
    finally:
        task.cancel()


def _text(message: dict) -> str:
    return json.dumps(clean(message), allow_nan=False, default=str)
