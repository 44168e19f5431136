"""``ppcdm view``'s process: the token, the server, the lines it prints, and its exit status."""

from __future__ import annotations

import asyncio
import contextlib
import errno
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ppcdm_ctrl.tools.view.server import Hub, serve
from ppcdm_ctrl.tools.view.token import TokenFileError, new_token, token_dir, write_token

if TYPE_CHECKING:
    from ppcdm_ctrl.tools.view.playback import Recording

EXIT_OK = 0
EXIT_FAILURE = 1


def url_host(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def run_view(
    socket_path: str,
    host: str,
    port: int,
    read_only: bool,
    recording: Recording | None = None,
    foxglove: tuple[str, int] | None = None,
) -> int:
    """Serve the view until SIGINT/SIGTERM; 0, or 1 with one line on stderr (port in use, the
    token file cannot be written). A *recording* is played back (no commands, no token).
    *foxglove* (host, port): the stream also through foxglove-sdk's WebSocket server."""
    hub = Hub(socket_path, read_only)
    fox = None
    if foxglove is not None:
        from ppcdm_ctrl.tools.view.foxglove_out import EVENT_TOPIC, TICK_TOPIC, FoxgloveServer

        try:
            fox = FoxgloveServer(*foxglove)
        except Exception as exc:  # foxglove-sdk's error for a port in use is a RuntimeError
            where = f"{url_host(foxglove[0])}:{foxglove[1]}"
            print(
                f"ppcdm view: cannot start the Foxglove server on {where}: {exc}", file=sys.stderr
            )
            return EXIT_FAILURE
        hub.sinks.append(fox)
        print(
            f"ppcdm view: Foxglove WebSocket on ws://{url_host(foxglove[0])}:{fox.port} "
            f"(topics {TICK_TOPIC}, {EVENT_TOPIC})",
            flush=True,
        )
    try:
        return _run_view(hub, host, port, read_only, recording)
    finally:
        if fox is not None:
            fox.stop()


def _run_view(hub: Hub, host: str, port: int, read_only: bool, recording: Recording | None) -> int:
    token = None if read_only or recording is not None else new_token()
    token_file: Path | None = None
    if token is not None:
        where, why = token_dir()
        token_file = where / f"token-{port}"
        try:
            write_token(token_file, token)
        except TokenFileError as exc:
            print(f"ppcdm view: {exc}", file=sys.stderr)
            return EXIT_FAILURE
    try:
        return asyncio.run(_main(hub, token, host, port, token_file, recording))
    except OSError as exc:
        why = (
            "address already in use" if exc.errno == errno.EADDRINUSE else str(exc.strerror or exc)
        )
        print(f"ppcdm view: cannot listen on {url_host(host)}:{port}: {why}", file=sys.stderr)
        return EXIT_FAILURE
    finally:
        if token_file is not None:
            with contextlib.suppress(FileNotFoundError):
                token_file.unlink()


async def _main(
    hub: Hub,
    token: str | None,
    host: str,
    port: int,
    token_file: Path | None,
    recording: Recording | None,
) -> int:
    ready = asyncio.Event()
    task = asyncio.ensure_future(serve(hub, token, host, port, ready, recording))
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, task.cancel)
    waiter = asyncio.ensure_future(ready.wait())
    await asyncio.wait({task, waiter}, return_when=asyncio.FIRST_COMPLETED)
    if task.done():  # it failed to start: the bind's error
        waiter.cancel()
        task.result()
    base = f"http://{url_host(host)}:{port}/"
    if recording is not None:
        print(
            f"ppcdm view: {base} (playing run {recording.run_id}, "
            f"{recording.duration_s:.1f} s, {len(recording.rows)} ticks; no commands)",
            flush=True,
        )
        for note in recording.notes:
            print(f"ppcdm view: {note}", flush=True)
        print("ppcdm view: Ctrl-C stops", flush=True)
        with contextlib.suppress(asyncio.CancelledError):
            await task
        return EXIT_OK
    if token is None:
        print(f"ppcdm view: {base} (read-only: no commands)", flush=True)
    else:
        print(f"ppcdm view: {base}#token={token}", flush=True)
        print(f"ppcdm view: operator token {token} (also in {token_file}, mode 0600)", flush=True)
    print(f"ppcdm view: following the daemon on {hub.socket_path}; Ctrl-C stops", flush=True)
    with contextlib.suppress(asyncio.CancelledError):
        await task
    return EXIT_OK
