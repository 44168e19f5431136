"""The view's stream for Foxglove (and PlotJuggler) users: the same tick and event messages the
page gets, published through foxglove-sdk's WebSocket server (``ppcdm view --foxglove``), and
a recording exported to MCAP (``ppcdm export --mcap``), both JSON-encoded with a JSON schema.

Topics: ``/ppcdm/tick`` (the page's tick message: state, θ in degrees, tensions and targets,
lifting cable, deck-plane position, cable lengths and speeds, roll, pitch, faults) and
``/ppcdm/events`` (transitions with causes, operator commands, reloads, latches; from a
recording: the transitions and the recorded operator events). Log times are the tick's
wall-clock time in nanoseconds (a recording's: its start plus the loop's time).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import foxglove

from ppcdm_ctrl.runtime.stream import clean
from ppcdm_ctrl.tools.view.derive import RowReader

TICK_TOPIC = "/ppcdm/tick"
EVENT_TOPIC = "/ppcdm/events"

_NUMBER = {"type": ["number", "null"]}
_THREE = {"type": "array", "items": _NUMBER, "minItems": 3, "maxItems": 3}
_TWO = {"type": "array", "items": _NUMBER, "minItems": 2, "maxItems": 2}
TICK_SCHEMA_JSON: dict[str, Any] = {
    "title": "ppcdm.Tick",
    "type": "object",
    "properties": {
        "t_s": {"type": "number", "description": "loop clock (s)"},
        "wall_s": {"type": "number", "description": "Unix time of the tick (s)"},
        "state": {"type": "string", "description": "supervisor state"},
        "theta_deg": {**_TWO, "description": "measured swing angles x, y (deg)"},
        "theta_est_deg": {**_TWO, "description": "estimated swing angles x, y (deg)"},
        "tension_n": {**_THREE, "description": "anti-swing cable tensions I-III (N)"},
        "target_n": {**_THREE, "description": "their targets (N)"},
        "lift_n": {**_NUMBER, "description": "lifting-cable tension (N)"},
        "deck_cm": {**_TWO, "description": "payload in the deck plane x, y (cm)"},
        "length_m": {**_THREE, "description": "cable lengths, straight cable (m)"},
        "speed_m_s": {**_THREE, "description": "measured cable speeds r dphi/dt (m/s)"},
        "speed_cmd_m_s": {**_THREE, "description": "commanded cable speeds (m/s)"},
        "roll_deg": _NUMBER,
        "pitch_deg": _NUMBER,
        "hoist_m": _NUMBER,
        "drives_ok": {"type": "boolean"},
        "drive_fault": {"type": "string"},
        "sensor_fault": {"type": "string"},
    },
}
EVENT_SCHEMA_JSON: dict[str, Any] = {
    "title": "ppcdm.Event",
    "type": "object",
    "properties": {
        "kind": {"type": "string", "description": "transition, command, reload, latch, recorded"},
        "wall_s": {"type": "number"},
        "source": {"type": "string"},
        "target": {"type": "string"},
        "cause": {"type": "string"},
        "command": {"type": "string"},
        "user": {"type": "string"},
        "ok": {"type": "boolean"},
        "message": {"type": "string"},
    },
}


def _ns(wall_s: Any) -> int | None:
    return int(wall_s * 1e9) if isinstance(wall_s, int | float) else None


class Channels:
    """The two channels on one foxglove context."""

    def __init__(self, context: foxglove.Context) -> None:
        self.tick = foxglove.Channel(TICK_TOPIC, schema=TICK_SCHEMA_JSON, context=context)
        self.event = foxglove.Channel(EVENT_TOPIC, schema=EVENT_SCHEMA_JSON, context=context)

    def log(self, message: dict) -> None:
        """One page message: ticks and events go out, the rest is not for Foxglove."""
        kind = message.get("type")
        channel = self.tick if kind == "tick" else self.event if kind == "event" else None
        if channel is None:
            return
        body = {k: v for k, v in clean(message).items() if k != "type" and v is not None}
        channel.log(body, log_time=_ns(message.get("wall_s")))


class FoxgloveServer:
    """foxglove-sdk's WebSocket server with the view's channels (``ppcdm view --foxglove``)."""

    def __init__(self, host: str, port: int) -> None:
        self.context = foxglove.Context()
        self.channels = Channels(self.context)
        self.server = foxglove.start_server(
            name="ppcdm view", host=host, port=port, context=self.context
        )

    @property
    def port(self) -> int:
        return int(self.server.port)

    def __call__(self, message: dict) -> None:
        self.channels.log(message)

    def stop(self) -> None:
        self.server.stop()


def export_mcap(recording: Any, out: Path) -> int:
    """Write every tick and event of *recording* (:class:`playback.Recording`) to *out*; the
    number of tick messages written."""
    context = foxglove.Context()
    channels = Channels(context)
    reader = RowReader.from_hello(recording.hello)
    writer = foxglove.open_mcap(str(out), allow_overwrite=True, context=context)
    events = iter(recording.events)
    pending = next(events, None)
    try:
        for k, row in enumerate(recording.rows):
            while pending is not None and pending["row"] <= k:
                channels.log(pending)
                pending = next(events, None)
            wall = recording.wall0_s + float(recording.t_s[k] - recording.t_s[0])
            channels.log(reader.tick({"t_s": row[0], "wall_s": wall, "v": row}))
    finally:
        writer.close()
    return len(recording.rows)
