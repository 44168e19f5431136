"""The control socket: one JSON request per connection, authorised by peer credentials; a path
that holds anything but a stale socket is refused."""

from __future__ import annotations

import os
import socket

import pytest

from ppcdm_ctrl.runtime.control_socket import (
    Authoriser,
    ControlServer,
    Peer,
    SocketPathError,
    prepare_path,
    request,
)


def _server(path, auth=None, log=None):
    calls = [] if log is None else log

    def handle(command, peer):
        calls.append((command, peer.uid))
        return {"ok": True, "message": f"did {command}"}

    auth = auth or Authoriser(None, None)
    return ControlServer(path, lambda: {"state": "IDLE"}, handle, auth).start(), calls


def test_status_and_commands_reach_their_handlers(tmp_path):
    path = tmp_path / "ctl.sock"
    server, calls = _server(path)
    try:
        assert request(path, "status") == {"state": "IDLE"}
        assert request(path, "arm") == {"ok": True, "message": "did arm"}
        assert calls == [("arm", os.geteuid())]
        bad = request(path, "launch")
        assert not bad["ok"] and "unknown command" in bad["message"]
        # a client that sends nothing (and half-closes) gets the status
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.connect(str(path))
            s.shutdown(socket.SHUT_WR)
            assert b'"IDLE"' in s.recv(4096)
    finally:
        server.close()
    assert not path.exists()


def test_commands_need_the_operator_group_status_the_status_group():
    me = os.geteuid()
    auth = Authoriser(status_group=None, operator_group=None)
    stranger = Peer(pid=1, uid=me + 54321, gid=me + 54321)  # no such user, in no group
    assert auth.allows(Peer(1, 0, 0), "reset")  # root always
    assert auth.allows(Peer(1, me, 0), "arm")  # the daemon's own user always
    assert auth.allows(stranger, "status")  # no status group: anyone may read
    assert not auth.allows(stranger, "arm")
    assert not auth.allows(stranger, "reset")
    restricted = Authoriser(status_group="root", operator_group="root")
    assert not restricted.allows(stranger, "status")
    assert restricted.allows(Peer(1, me + 54321, 0), "arm")  # primary gid 0 = group root


def test_a_regular_file_at_the_socket_path_is_never_deleted(tmp_path):
    path = tmp_path / "status.sock"
    path.write_text("precious")
    with pytest.raises(SocketPathError, match="not a socket"):
        prepare_path(path)
    assert path.read_text() == "precious"


def test_a_live_socket_means_another_daemon_and_a_stale_one_is_replaced(tmp_path):
    path = tmp_path / "status.sock"
    server, _ = _server(path)
    try:
        with pytest.raises(SocketPathError, match="another daemon"):
            prepare_path(path)
    finally:
        server.close()
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(str(path))
    stale.close()  # the file stays, nobody listens: a crashed daemon's socket
    assert path.exists()
    server, _ = _server(path)
    try:
        assert request(path, "status") == {"state": "IDLE"}
    finally:
        server.close()
