"""``ppcdm status``: the running daemon's state over a local unix socket (no network listener).

The daemon serves one JSON document per connection from a thread; the document is built from
values the loop already keeps (read without locking: floats and small tuples). The socket file
is created with mode 0660, so only the service's user and the configured group may connect.
"""

from __future__ import annotations

import contextlib
import grp
import json
import os
import socket
import threading
from collections.abc import Callable
from pathlib import Path

MODE = 0o660


class StatusServer:
    """Serves ``snapshot()`` as JSON to whoever connects to *path*."""

    def __init__(self, path: str | Path, snapshot: Callable[[], dict], group: str | None = None):
        self.path = Path(path)
        self.snapshot = snapshot
        self.group = group
        self.errors = 0
        self._sock: socket.socket | None = None
        self._thread = threading.Thread(target=self._serve, name="ppcdm-status", daemon=True)
        self._stop = threading.Event()

    def start(self) -> StatusServer:
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old = os.umask(0o117)  # the socket file is born 0660
        try:
            sock.bind(str(self.path))
        finally:
            os.umask(old)
        os.chmod(self.path, MODE)
        if self.group:
            os.chown(self.path, -1, grp.getgrnam(self.group).gr_gid)
        sock.listen(4)
        sock.settimeout(0.2)
        self._sock = sock
        self._thread.start()
        return self

    def _serve(self) -> None:
        assert self._sock is not None
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            with conn:
                try:
                    conn.sendall(json.dumps(self.snapshot(), default=str).encode() + b"\n")
                except Exception:  # a status request must never take the daemon down
                    self.errors += 1

    def close(self) -> None:
        self._stop.set()
        if self._sock is not None:
            self._sock.close()
        self._thread.join(1.0)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def query(path: str | Path, timeout_s: float = 2.0) -> dict:
    """The daemon's status document.

    :raises OSError: no daemon listening there (or no permission).
    """
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        sock.connect(str(path))
        chunks = []
        while True:
            data = sock.recv(65536)
            if not data:
                break
            chunks.append(data)
    return json.loads(b"".join(chunks))


def format_status(doc: dict) -> str:
    """A short human-readable view of a status document."""
    lines = [
        f"state        {doc.get('state')}   ({doc.get('cause')})",
        f"uptime       {doc.get('uptime_s', 0):.1f} s   law {doc.get('law')}",
        f"loop         {doc.get('rate_hz', 0):.1f} Hz target, {doc.get('ticks')} ticks, "
        f"{doc.get('overruns')} overruns ({doc.get('skipped_cycles')} cycles skipped)",
    ]
    lat = doc.get("latency_us", {})
    comp = doc.get("compute_us", {})
    wake = {k: lat.get(k, float("nan")) for k in ("p50", "p99", "p999", "max")}
    lines.append(
        "wake-up      p50 {p50:.0f} us  p99 {p99:.0f} us  p99.9 {p999:.0f} us  "
        "max {max:.0f} us".format(**wake)
    )
    lines.append(
        "tick time    p50 {p50:.0f} us  p99 {p99:.0f} us  max {max:.0f} us".format(
            **{k: comp.get(k, float("nan")) for k in ("p50", "p99", "max")}
        )
    )
    t = doc.get("tension_n", [])
    lines.append(
        "tensions     "
        + "  ".join(f"{v:6.1f} N" for v in t)
        + f"   lifting {doc.get('lift_tension_n', float('nan')):.1f} N"
    )
    sw = doc.get("swing_deg", [])
    lines.append("swing        " + "  ".join(f"{v:+.2f} deg" for v in sw))
    lines.append(f"recording    {doc.get('recorded')} rows, {doc.get('dropped')} dropped")
    if doc.get("active_faults"):
        lines.append("faults       " + "; ".join(doc["active_faults"]))
    lines.append("transitions:")
    lines.extend(f"  {t}" for t in doc.get("transitions", []))
    return "\n".join(lines)
