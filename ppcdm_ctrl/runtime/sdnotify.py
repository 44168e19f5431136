"""systemd's notify protocol (sd_notify(3)), as gunicorn's ``systemd.py`` does it: a datagram to
``$NOTIFY_SOCKET``, a no-op outside systemd. Never blocks: a full socket drops the message and
counts it.
"""

from __future__ import annotations

import os
import socket
import time


class SystemdNotifier:
    """Sends ``READY=1``, ``STATUS=...``, ``WATCHDOG=1``, ``STOPPING=1``, ``RELOADING=1``."""

    def __init__(self, environ: dict[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        path = env.get("NOTIFY_SOCKET", "")
        self.enabled = bool(path)
        self.dropped = 0
        self.sent = 0
        self._sock: socket.socket | None = None
        self._addr = ""
        if self.enabled:
            self._addr = "\0" + path[1:] if path.startswith("@") else path
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.setblocking(False)
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        mine = not pid or pid == str(os.getpid())
        #: the watchdog period systemd expects (s), or None when no watchdog is configured
        self.watchdog_s: float | None = int(usec) / 1e6 if usec.isdigit() and mine else None

    def notify(self, *fields: str) -> bool:
        """Send the given ``KEY=value`` lines as one datagram; False when not sent."""
        if self._sock is None:
            return False
        try:
            self._sock.sendto("\n".join(fields).encode(), self._addr)
        except (BlockingIOError, OSError):
            self.dropped += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def stopping(self, status: str = "") -> bool:
        return self.notify("STOPPING=1", *([f"STATUS={status}"] if status else []))

    def reloading(self) -> bool:
        usec = int(time.clock_gettime(time.CLOCK_MONOTONIC) * 1e6)
        return self.notify("RELOADING=1", f"MONOTONIC_USEC={usec}")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
