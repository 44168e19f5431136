"""The daemon's local unix socket: status for readers, commands for operators (no network).

One request per connection: the client sends one JSON line ``{"command": NAME}`` and reads one
JSON line back. ``status`` returns the status document; ``arm``, ``stop``, ``reset`` and
``reload`` return ``{"ok": bool, "message": str}``. ``subscribe`` keeps the connection open and
hands it to the live stream (:mod:`ppcdm_ctrl.runtime.stream`): it holds none of the
``MAX_CLIENTS`` slots, so subscribers never keep an operator's command out. Who may ask what is
decided by the peer's credentials (``SO_PEERCRED``), not by the socket file's mode:

* root and the daemon's own user: everything;
* ``status`` and ``subscribe``: anyone, or, when ``daemon.status_group`` is set, that group's
  members (and the operators);
* commands: the members of ``daemon.operator_group`` (none when it is unset).

A path that holds anything but a stale socket of ours is refused: an existing live socket means
another daemon answers there, and a regular file is never deleted.
"""

from __future__ import annotations

import contextlib
import errno
import grp
import json
import os
import pwd
import socket
import stat
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

MODE = 0o666  # authorisation is by peer credentials; the file only has to be reachable
MAX_REQUEST_BYTES = 4096
MAX_CLIENTS = 8
REQUEST_TIMEOUT_S = 2.0
STATUS = "status"
SUBSCRIBE = "subscribe"  # the live stream (ppcdm_ctrl.runtime.stream)
READS = (STATUS, SUBSCRIBE)
COMMANDS = ("arm", "stop", "reset", "reload")


class SocketPathError(RuntimeError):
    """The socket path cannot be used (another daemon, or a file that is not a socket)."""


@dataclass(frozen=True)
class Peer:
    """Who is on the other end of a connection."""

    pid: int
    uid: int
    gid: int

    @property
    def user(self) -> str:
        try:
            return pwd.getpwuid(self.uid).pw_name
        except KeyError:
            return str(self.uid)


def peer_of(conn: socket.socket) -> Peer:
    pid, uid, gid = struct.unpack("3i", conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, 12))
    return Peer(pid, uid, gid)


def group_id(name: str) -> int:
    """The gid of group *name*.

    :raises KeyError: no such group.
    """
    return grp.getgrnam(name).gr_gid


def _process_groups(pid: int) -> set[int]:
    """The supplementary groups of process *pid* (``/proc/PID/status``), or none where /proc
    does not show them (another user's process under ``ProtectProc=invisible``)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("Groups:"):
                    return {int(g) for g in line.split()[1:] if g.isdigit()}
    except OSError:
        pass
    return set()


def in_group(peer: Peer, group: str) -> bool:
    """Whether *peer* is a member of *group*: its primary gid, its process's supplementary
    groups, or the group database's member list."""
    try:
        g = grp.getgrnam(group)
    except KeyError:
        return False
    if peer.gid == g.gr_gid or g.gr_gid in _process_groups(peer.pid):
        return True
    try:
        pw = pwd.getpwuid(peer.uid)
    except KeyError:
        return False
    return pw.pw_gid == g.gr_gid or pw.pw_name in g.gr_mem


class Authoriser:
    """Decides who may ask for what (see the module docstring)."""

    def __init__(self, status_group: str | None, operator_group: str | None) -> None:
        self.status_group = status_group
        self.operator_group = operator_group
        self.own_uid = os.geteuid()

    def allows(self, peer: Peer, command: str) -> bool:
        if peer.uid in (0, self.own_uid):
            return True
        operator = self.operator_group is not None and in_group(peer, self.operator_group)
        if command in READS:
            return operator or self.status_group is None or in_group(peer, self.status_group)
        return operator


def prepare_path(path: Path) -> None:
    """Make *path* free for a new socket: remove a stale socket, refuse anything else.

    :raises SocketPathError: a daemon answers there, or the path is not a socket.
    """
    try:
        st = path.lstat()
    except FileNotFoundError:
        path.parent.mkdir(parents=True, exist_ok=True)
        return
    if not stat.S_ISSOCK(st.st_mode):
        raise SocketPathError(f"status socket {path} exists and is not a socket: refusing it")
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
        probe.settimeout(1.0)
        try:
            probe.connect(str(path))
        except OSError as exc:
            if exc.errno not in (errno.ECONNREFUSED, errno.ENOENT):
                raise SocketPathError(f"status socket {path}: {exc.strerror or exc}") from None
        else:
            raise SocketPathError(f"another daemon answers on {path}: refusing to start")
    path.unlink()


Handler = Callable[[str, Peer], dict]
#: takes a connection over as a stream subscriber (None), or says why not (the answer)
Subscribe = Callable[[socket.socket, Peer], dict | None]


class ControlServer:
    """Serves the status document and the operator commands on *path*."""

    def __init__(
        self,
        path: str | Path,
        status: Callable[[], dict],
        handle: Handler,
        auth: Authoriser,
        subscribe: Subscribe | None = None,
    ) -> None:
        self.path = Path(path)
        self.status = status
        self.handle = handle
        self.auth = auth
        self.subscribe = subscribe
        self.errors = 0
        self.refused = 0
        self._sock: socket.socket | None = None
        self._thread = threading.Thread(target=self._serve, name="ppcdm-control", daemon=True)
        self._stop = threading.Event()
        self._slots = threading.BoundedSemaphore(MAX_CLIENTS)

    def start(self) -> ControlServer:
        prepare_path(self.path)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.bind(str(self.path))
        os.chmod(self.path, MODE)
        sock.listen(MAX_CLIENTS)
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
            if not self._slots.acquire(blocking=False):  # a flood of clients: answer no more
                self.refused += 1
                conn.close()
                continue
            threading.Thread(
                target=self._answer, args=(conn,), name="ppcdm-client", daemon=True
            ).start()

    def _answer(self, conn: socket.socket) -> None:
        kept = False  # handed over to the stream
        try:
            conn.settimeout(REQUEST_TIMEOUT_S)
            peer = peer_of(conn)
            command = _read_request(conn)
            reply = self._reply(peer, command)
            if reply is None and self.subscribe is not None:
                reply = self.subscribe(conn, peer)
                kept = reply is None
            if not kept:
                conn.sendall(json.dumps(reply, default=str).encode() + b"\n")
        except Exception:  # a client must never take the daemon down
            self.errors += 1
        finally:
            if not kept:
                conn.close()
            self._slots.release()

    def _known(self) -> tuple[str, ...]:
        return (STATUS, *((SUBSCRIBE,) if self.subscribe is not None else ()), *COMMANDS)

    def _reply(self, peer: Peer, command: str | None) -> dict | None:
        """The answer to *command*; None for an authorised ``subscribe``."""
        if command is None:
            return {"ok": False, "message": 'bad request: send one JSON line {"command": ...}'}
        if command not in self._known():
            known = ", ".join(self._known())
            return {"ok": False, "message": f"unknown command {command[:40]!r}; known: {known}"}
        if not self.auth.allows(peer, command):
            who = self.auth.operator_group if command not in READS else self.auth.status_group
            return {"ok": False, "message": f"{peer.user} may not {command} (group {who})"}
        if command == STATUS:
            return self.status()
        if command == SUBSCRIBE:
            return None
        return self.handle(command, peer)

    def close(self) -> None:
        self._stop.set()
        if self._sock is not None:
            self._sock.close()
        self._thread.join(1.0)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def _read_request(conn: socket.socket) -> str | None:
    """The command of one request line; a client that sends nothing asks for the status."""
    data = b""
    while b"\n" not in data and len(data) <= MAX_REQUEST_BYTES:
        chunk = conn.recv(MAX_REQUEST_BYTES)
        if not chunk:
            break
        data += chunk
    if not data.strip():
        return STATUS
    try:
        doc = json.loads(data.split(b"\n", 1)[0])
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    command = doc.get("command") if isinstance(doc, dict) else None
    return command if isinstance(command, str) else None


def request(path: str | Path, command: str = STATUS, timeout_s: float = 30.0) -> dict:
    """Send *command* to the daemon on *path* and return its answer.

    :raises OSError: no daemon listening there (or no permission to connect).
    """
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        sock.connect(str(path))
        sock.sendall(json.dumps({"command": command}).encode() + b"\n")
        chunks = []
        while True:
            data = sock.recv(65536)
            if not data:
                break
            chunks.append(data)
    return json.loads(b"".join(chunks))
