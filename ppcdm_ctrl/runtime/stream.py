"""The daemon's live stream: decimated tick rows and every event, as JSON lines, to the clients
that sent ``{"command": "subscribe"}`` on the control socket (same authorisation as ``status``).

Off the hot path by construction:

* the tick only stores a reference to the row it already built (``publisher.latest = row``):
  no lock, no allocation, no system call; it builds the row at all only while someone
  subscribes or the recorder runs;
* a publisher thread wakes ``stream_hz`` times a second, takes the newest row (the decimation:
  rows in between are not sent), the supervisor's new transitions and the events other threads
  queued (:meth:`StreamPublisher.publish`: operator commands, reloads, latches), and once a
  second the status document, encodes them once and writes them to every subscriber;
* each subscriber's socket is non-blocking with a bounded backlog: a reader that falls
  ``MAX_BACKLOG_BYTES`` behind (slow, stuck, or gone) is dropped and counted, never waited for.

Messages (one JSON object per line, NaN/inf sent as null):

* ``hello`` first: the columns of the tick row (:data:`~ppcdm_ctrl.recording.schema.TICK_SCHEMA`),
  the rates, the run's config (``rig``), the recent transitions and the status document;
* ``tick``: ``t_s`` (loop clock), ``wall_s`` (the same instant in Unix time, for latency
  measurements by a reader on this host) and ``v``, the row's values in column order;
* ``event``: ``kind`` = ``transition`` (``source``, ``target``, ``cause``), ``command``
  (``command``, ``user``, ``ok``, ``message``), ``reload`` (``ok``, ``message``), ``latch``
  (``cause``), with ``wall_s``;
* ``status``: the status document (``doc``), once a second.
"""

from __future__ import annotations

import collections
import json
import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from ppcdm_ctrl.control.supervisor import Supervisor, Transition
from ppcdm_ctrl.runtime.control_socket import SUBSCRIBE

log = logging.getLogger("ppcdm")

MAX_SUBSCRIBERS = 8
MAX_BACKLOG_BYTES = 256 * 1024  # about 2 s of ticks at 25 Hz, then the subscriber is dropped
STATUS_EVERY_S = 1.0
MAX_QUEUED_EVENTS = 1024
RECENT_TRANSITIONS = 20


def clean(value: Any) -> Any:
    """*value* with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    return value


def encode(message: dict) -> bytes:
    """One stream line."""
    return json.dumps(clean(message), default=str, allow_nan=False).encode() + b"\n"


def wall_offset_s() -> float:
    """Unix time minus the loop's monotonic clock, now."""
    return time.time() - time.monotonic()


def transition_event(t: Transition, t0: float, offset: float) -> dict:
    return {
        "type": "event",
        "kind": "transition",
        "t_s": t.t_s,
        "since_start_s": t.t_s - t0 if math.isfinite(t0) else None,
        "wall_s": t.t_s + offset,
        "source": t.source.name,
        "target": t.target.name,
        "cause": t.cause,
    }


class _Subscriber:
    __slots__ = ("backlog", "sock", "user")

    def __init__(self, sock: socket.socket, user: str, first: bytes) -> None:
        self.sock = sock
        self.user = user
        self.backlog = bytearray(first)


class StreamPublisher:
    """Fans the tick's newest row and the daemon's events out to the subscribers.

    :param stream_hz: how often the newest row is sent (the decimation).
    :param supervisor: whose transitions become events.
    :param t0: the loop's first tick time (nan before it).
    :param hello: the start of a subscription (columns, rates, config), built in the
        subscribing client's thread.
    :param status: the status document (sent once a second while anyone subscribes).
    """

    def __init__(
        self,
        stream_hz: float,
        supervisor: Supervisor,
        t0: Callable[[], float],
        hello: Callable[[], dict],
        status: Callable[[], dict],
    ) -> None:
        if not (math.isfinite(stream_hz) and stream_hz > 0):
            raise ValueError(f"stream_hz must be finite and > 0, got {stream_hz!r}")
        self.period_s = 1.0 / stream_hz
        self.supervisor = supervisor
        self.t0 = t0
        self.hello = hello
        self.status = status
        self.latest: tuple | None = None  # set by the tick: its row, nothing else
        self.active = False  # anyone subscribed (read by the tick)
        self.sent_ticks = 0
        self.dropped_subscribers = 0
        self.errors = 0
        self.turn_max_s = 0.0  # the longest publishing turn (it holds the GIL for part of it)
        self._subs: list[_Subscriber] = []
        self._lock = threading.Lock()  # the subscriber list: publisher and client threads
        self._events: collections.deque[dict] = collections.deque(maxlen=MAX_QUEUED_EVENTS)
        self._seen = supervisor.n_transitions
        self._last_row: tuple | None = None
        self._last_status = -math.inf
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ppcdm-stream", daemon=True)

    # --- from other threads ------------------------------------------------------------------
    def start(self) -> StreamPublisher:
        self._thread.start()
        return self

    def publish(self, kind: str, **fields: Any) -> None:
        """Queue an event (any thread but the tick's); sent at the next turn."""
        self._events.append({"type": "event", "kind": kind, "wall_s": time.time(), **fields})

    def subscribe(self, sock: socket.socket, user: str) -> dict | None:
        """Take *sock* over as a subscriber (None), or the refusal to answer on it."""
        with self._lock:
            full = len(self._subs) >= MAX_SUBSCRIBERS
        if full:
            return {"ok": False, "message": f"{MAX_SUBSCRIBERS} subscribers already: try later"}
        offset = wall_offset_s()
        sup = self.supervisor
        recent = list(sup.transitions)[-RECENT_TRANSITIONS:]
        hello = {
            "type": "hello",
            **self.hello(),
            "stream_hz": 1.0 / self.period_s,
            "wall_s": time.time(),
            "transitions": [transition_event(t, self.t0(), offset) for t in recent],
            "status": self.status(),
        }
        first = encode(hello)
        sock.setblocking(False)
        with self._lock:
            self._subs.append(_Subscriber(sock, user, first))
            self.active = True
        log.info("stream: %s subscribed (%d now)", user, len(self._subs))
        return None

    @property
    def subscribers(self) -> int:
        return len(self._subs)

    def stop(self) -> None:
        """Stop the thread and close every subscription."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        with self._lock:
            subs, self._subs = self._subs, []
            self.active = False
        for s in subs:
            s.sock.close()
        if self.sent_ticks:
            log.info(
                "stream: %d rows sent, %d subscribers dropped, longest turn %.0f us",
                self.sent_ticks,
                self.dropped_subscribers,
                self.turn_max_s * 1e6,
            )

    # --- the publisher thread ----------------------------------------------------------------
    def _run(self) -> None:
        next_t = time.monotonic()
        while True:
            next_t += self.period_s
            delay = next_t - time.monotonic()
            if delay < 0:  # behind (a stalled machine): no burst of catch-up turns
                next_t, delay = time.monotonic(), 0.0
            if self._stop.wait(delay):
                return
            try:
                t = time.perf_counter()
                self.turn()
                self.turn_max_s = max(self.turn_max_s, time.perf_counter() - t)
            except Exception as exc:  # the stream must never take the daemon down
                self.errors += 1
                log.error("stream: %s: %s", type(exc).__name__, exc)

    def turn(self) -> None:
        """One publishing turn: what happened since the last, to every subscriber."""
        lines = self._event_lines()
        if not self._subs:
            self._last_row = None
            return
        row = self.latest
        if row is not None and row is not self._last_row:
            self._last_row = row
            t = row[0]
            lines.append(
                encode({"type": "tick", "t_s": t, "wall_s": t + wall_offset_s(), "v": row})
            )
            self.sent_ticks += 1
        now = time.monotonic()
        if now - self._last_status >= STATUS_EVERY_S:
            self._last_status = now
            lines.append(encode({"type": "status", "doc": self.status()}))
        if lines:
            self._send(b"".join(lines))

    def _event_lines(self) -> list[bytes]:
        """The transitions since the last turn and the queued events, encoded."""
        lines = []
        sup = self.supervisor
        n = sup.n_transitions
        new = min(n - self._seen, len(sup.transitions))
        if new > 0:
            offset, t0 = wall_offset_s(), self.t0()
            for t in list(sup.transitions)[-new:]:
                lines.append(encode(transition_event(t, t0, offset)))
        self._seen = n
        events = self._events
        while events:
            lines.append(encode(events.popleft()))
        return lines if self._subs else []

    def _send(self, data: bytes) -> None:
        with self._lock:
            subs = list(self._subs)
        gone = []
        for s in subs:
            s.backlog += data
            try:
                while s.backlog:
                    n = s.sock.send(s.backlog)
                    del s.backlog[:n]
            except BlockingIOError:
                pass
            except OSError:  # the reader went away
                gone.append((s, "closed"))
                continue
            if len(s.backlog) > MAX_BACKLOG_BYTES:
                gone.append((s, f"more than {MAX_BACKLOG_BYTES} bytes behind"))
        for s, why in gone:
            self._drop(s, why)

    def _drop(self, s: _Subscriber, why: str) -> None:
        with self._lock:
            if s in self._subs:
                self._subs.remove(s)
            self.active = bool(self._subs)
        if why != "closed":
            self.dropped_subscribers += 1
        s.sock.close()
        log.info("stream: %s dropped (%s; %d left)", s.user, why, len(self._subs))


def subscribe(path: str, timeout_s: float = 5.0) -> socket.socket:
    """Connect to the daemon's socket at *path* and subscribe; the connected socket (read its
    lines; :func:`read_lines`).

    :raises OSError: no daemon listening there (or no permission to connect).
    """
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.settimeout(timeout_s)
        sock.connect(str(path))
        sock.sendall(json.dumps({"command": SUBSCRIBE}).encode() + b"\n")
    except OSError:
        sock.close()
        raise
    return sock


def read_lines(sock: socket.socket):
    """The JSON messages on a subscribed socket, as they come, until it closes."""
    buf = b""
    while True:
        data = sock.recv(65536)
        if not data:
            return
        buf += data
        *lines, buf = buf.split(b"\n")
        for line in lines:
            if line:
                yield json.loads(line)
