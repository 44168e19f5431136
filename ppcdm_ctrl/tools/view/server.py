"""The view's web server (aiohttp): one page, a WebSocket that carries the daemon's stream to it,
and the operator commands.

* **The stream.** One task subscribes on the daemon's socket (``subscribe``,
  :mod:`ppcdm_ctrl.runtime.stream`) and turns each row into the page's tick message
  (:mod:`ppcdm_ctrl.tools.view.derive`). It keeps the last minute of ticks, the latest status
  and the last events, so that a page opened later starts with them. When the daemon is not
  there, every page is told so and the task tries again every second.
* **Pages.** Each WebSocket gets its own bounded queue; a page that falls that far behind is
  closed (the browser's script reconnects), never waited for.
* **Commands** (``POST /api/command/{arm,stop,reset}``): refused in a read-only view, from
  another origin (the ``Origin`` header must be this server's), or without the token in the
  ``X-PPCDM-Token`` header; then sent to the daemon's socket as the user this process runs as,
  so that the daemon's ``operator_group`` check decides. The answer is the daemon's.

Every response carries a Content-Security-Policy of ``'self'`` only and may not be framed.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import logging
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import TYPE_CHECKING

from aiohttp import WSMsgType, web

from ppcdm_ctrl.runtime.control_socket import request
from ppcdm_ctrl.runtime.stream import SUBSCRIBE, clean
from ppcdm_ctrl.tools.view.derive import RowReader, page_config
from ppcdm_ctrl.tools.view.token import matches

if TYPE_CHECKING:
    from ppcdm_ctrl.tools.view.playback import Recording

log = logging.getLogger("ppcdm.view")

STATIC = Path(__file__).with_name("static")
COMMANDS = ("arm", "stop", "reset")
HISTORY_S = 60.0
MAX_EVENTS = 50
PAGE_QUEUE = 256  # messages a page may lag behind before it is closed
RETRY_S = 1.0
MAX_LINE_BYTES = 4 * 2**20
TOKEN_HEADER = "X-PPCDM-Token"
COMMAND_TIMEOUT_S = 30.0
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1", "[::1]")
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
)


class Hub:
    """The daemon's stream as the pages see it, and the pages that see it."""

    def __init__(self, socket_path: str, read_only: bool) -> None:
        self.socket_path = socket_path
        self.read_only = read_only
        self.config: dict | None = None
        self.status: dict | None = None
        self.daemon: dict = {"type": "daemon", "up": False, "why": "connecting"}
        self.events: collections.deque[dict] = collections.deque(maxlen=MAX_EVENTS)
        self.ticks: collections.deque[dict] = collections.deque(maxlen=25 * int(HISTORY_S))
        self.pages: dict[web.WebSocketResponse, asyncio.Queue] = {}
        self.reader: RowReader | None = None
        self._closing: set[asyncio.Future] = set()  # closes of pages that fell behind
        self.sinks: list[Callable[[dict], None]] = []  # e.g. Foxglove: every tick and event

    # --- the daemon's side ---------------------------------------------------------------
    async def follow(self) -> None:
        """Subscribe to the daemon, again and again: it may restart."""
        while True:
            why = await self._follow_once()
            if self.daemon.get("up") or self.daemon.get("why") != why:
                self.daemon = {"type": "daemon", "up": False, "why": why, "wall_s": time.time()}
                self.broadcast(self.daemon)
            await asyncio.sleep(RETRY_S)

    async def _follow_once(self) -> str:
        """One subscription until it ends; why it ended."""
        try:
            reader, writer = await asyncio.open_unix_connection(
                self.socket_path, limit=MAX_LINE_BYTES
            )
        except OSError as exc:
            return f"no ppcdm daemon answers on {self.socket_path}: {exc.strerror or exc}"
        try:
            writer.write(json.dumps({"command": SUBSCRIBE}).encode() + b"\n")
            await writer.drain()
            first = True
            while True:
                line = await reader.readline()
                if not line:
                    return f"the daemon closed the stream on {self.socket_path}"
                message = json.loads(line)
                if first and message.get("type") != "hello":
                    return f"the daemon refused the stream: {message.get('message', message)}"
                first = False
                self.take(message)
        except (OSError, ValueError, asyncio.LimitOverrunError) as exc:
            return f"stream from {self.socket_path} broken: {exc}"
        finally:
            writer.close()
            with contextlib.suppress(OSError):
                await writer.wait_closed()

    def take(self, message: dict) -> None:
        """One message of the daemon's stream."""
        kind = message.get("type")
        if kind == "hello":
            self.reader = RowReader.from_hello(message)
            self.config = page_config(message, self.read_only)
            hz = float(message.get("stream_hz") or 25.0)
            self.ticks = collections.deque(maxlen=max(1, int(hz * HISTORY_S)))
            self.status = message.get("status")
            self.events.clear()
            self.events.extend(message.get("transitions", []))
            self.daemon = {"type": "daemon", "up": True, "why": "", "wall_s": time.time()}
            self.broadcast(self.snapshot())
        elif kind == "tick" and self.reader is not None:
            tick = self.reader.tick(message)
            self.ticks.append(tick)
            self.broadcast(tick)
            self._sink(tick)
        elif kind == "status":
            self.status = message.get("doc")
            self.broadcast({"type": "status", "doc": self.status})
        elif kind == "event":
            self.events.append(message)
            self.broadcast(message)
            self._sink(message)

    def _sink(self, message: dict) -> None:
        for sink in self.sinks:
            try:
                sink(message)
            except Exception as exc:  # a sink must not stop the page's stream
                log.error("view: %s: %s", type(exc).__name__, exc)

    def snapshot(self) -> dict:
        """What a page starts from."""
        return {
            "type": "snapshot",
            "daemon": self.daemon,
            "config": self.config or {"type": "config", "read_only": self.read_only},
            "status": self.status,
            "events": list(self.events),
            "ticks": list(self.ticks),
        }

    # --- the pages' side -----------------------------------------------------------------
    def broadcast(self, message: dict) -> None:
        text = _json(message)
        for ws, queue in list(self.pages.items()):
            try:
                queue.put_nowait(text)
            except asyncio.QueueFull:  # a page that cannot keep up: it reconnects
                self.pages.pop(ws, None)
                self._closing.add(asyncio.ensure_future(ws.close(message=b"too far behind")))

    async def page(self, ws: web.WebSocketResponse) -> None:
        queue: asyncio.Queue = asyncio.Queue(maxsize=PAGE_QUEUE)
        queue.put_nowait(_json(self.snapshot()))
        self.pages[ws] = queue
        sender = asyncio.ensure_future(self._send(ws, queue))
        try:
            async for msg in ws:  # the page sends nothing; this notices when it goes
                if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                    break
        finally:
            self.pages.pop(ws, None)
            sender.cancel()

    async def _send(self, ws: web.WebSocketResponse, queue: asyncio.Queue) -> None:
        with contextlib.suppress(ConnectionError, RuntimeError):
            while not ws.closed:
                await ws.send_str(await queue.get())


def _json(message: dict) -> str:
    """*message* as JSON text (NaN and inf as null: JSON has neither)."""
    return json.dumps(clean(message), allow_nan=False, default=str)


def _origin_ok(req: web.Request) -> bool:
    """The request comes from a page of this server (its Origin is this Host)."""
    origin = req.headers.get("Origin")
    return origin is not None and origin == f"{req.scheme}://{req.host}"


def _host_ok(req: web.Request, listen_host: str) -> bool:
    """The Host header names this server (no DNS rebinding through another name)."""
    if listen_host in ("0.0.0.0", "::", ""):
        return True
    name = req.host.rsplit(":", 1)[0] if not req.host.startswith("[") else req.host.split("]")[0]
    name = name.strip("[]")
    return name in (listen_host.strip("[]"), *LOOPBACK_NAMES)


def make_app(
    hub: Hub, token: str | None, listen_host: str, recording: Recording | None = None
) -> web.Application:
    """The page, its assets, the WebSocket and the commands (None *token*: read-only); with a
    *recording*, each page plays it back instead of following the daemon."""

    @web.middleware
    async def guard(
        request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
    ) -> web.StreamResponse:
        if not _host_ok(request, listen_host):
            return web.json_response({"ok": False, "message": "unknown Host"}, status=421)
        resp = await handler(request)
        resp.headers["Content-Security-Policy"] = CSP
        resp.headers["X-Frame-Options"] = "DENY"
        resp.headers["X-Content-Type-Options"] = "nosniff"
        resp.headers["Referrer-Policy"] = "no-referrer"
        resp.headers["Cache-Control"] = "no-store"
        return resp

    async def index(req: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html")

    async def websocket(req: web.Request) -> web.StreamResponse:
        if req.headers.get("Origin") is not None and not _origin_ok(req):
            return web.json_response({"ok": False, "message": "cross-origin"}, status=403)
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096)
        await ws.prepare(req)
        if recording is not None:
            from ppcdm_ctrl.tools.view.playback import play

            await play(ws, recording)
        else:
            await hub.page(ws)
        return ws

    async def command(req: web.Request) -> web.StreamResponse:
        name = req.match_info["name"]
        if name not in COMMANDS:
            return _refuse(404, f"no command {name[:20]!r}; the page's commands: {COMMANDS}")
        if recording is not None:
            return _refuse(403, "this view plays a recording: no commands")
        if token is None:
            return _refuse(403, "this view is read-only (ppcdm view --read-only)")
        if not _origin_ok(req):
            return _refuse(403, "refused: the request does not come from this view's page")
        if not matches(req.headers.get(TOKEN_HEADER), token):
            return _refuse(403, "refused: wrong or missing token (printed by `ppcdm view`)")
        loop = asyncio.get_running_loop()
        try:
            answer = await loop.run_in_executor(
                None, lambda: request(hub.socket_path, name, COMMAND_TIMEOUT_S)
            )
        except OSError as exc:
            why = f"no ppcdm daemon answers on {hub.socket_path}: {exc.strerror or exc}"
            return _refuse(503, why)
        log.info("command %s from the page: %s", name, answer.get("message"))
        return web.json_response(answer)

    app = web.Application(middlewares=[guard], client_max_size=4096)
    app.router.add_get("/", index)
    app.router.add_get("/ws", websocket)
    app.router.add_post("/api/command/{name}", command)
    app.router.add_static("/static/", STATIC, show_index=False, follow_symlinks=False)
    return app


def _refuse(status: int, message: str) -> web.Response:
    return web.json_response({"ok": False, "message": message}, status=status)


async def serve(
    hub: Hub,
    token: str | None,
    host: str,
    port: int,
    ready: asyncio.Event | None = None,
    recording: Recording | None = None,
) -> None:
    """Serve until cancelled (following the daemon, or playing *recording*).

    :raises OSError: the address cannot be bound (in use, not this host's).
    """
    app = make_app(hub, token, host, recording)
    runner = web.AppRunner(app, access_log=None, handle_signals=False)
    await runner.setup()
    follower = asyncio.ensure_future(hub.follow() if recording is None else asyncio.sleep(0))
    try:
        site = web.TCPSite(runner, host, port, reuse_address=False)
        await site.start()
        if ready is not None:
            ready.set()
        await asyncio.Event().wait()
    finally:
        follower.cancel()
        for ws in list(hub.pages):
            with contextlib.suppress(Exception):
                await ws.close()
        await runner.cleanup()
