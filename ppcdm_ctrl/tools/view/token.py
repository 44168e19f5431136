"""The operator token of one ``ppcdm view``: random, printed at start, and kept in a file only
its user can read (``$XDG_RUNTIME_DIR/ppcdm-view/``, or ``/tmp/ppcdm-view-UID/`` where no
runtime directory is set), removed when the view stops."""

from __future__ import annotations

import contextlib
import hmac
import os
import secrets
import stat
from pathlib import Path

TOKEN_BYTES = 32


class TokenFileError(RuntimeError):
    """The token's directory or file cannot be made safely (names the path and why)."""


def token_dir() -> tuple[Path, str]:
    """Where the token goes, and in words where that is."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime:
        return Path(runtime) / "ppcdm-view", "$XDG_RUNTIME_DIR"
    return Path(f"/tmp/ppcdm-view-{os.geteuid()}"), "no $XDG_RUNTIME_DIR set: /tmp"


def _private_dir(path: Path) -> None:
    """Make *path* a directory of ours with mode 0700, or refuse."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = path.lstat()
    except OSError as exc:
        raise TokenFileError(f"token directory {path}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.geteuid():
        raise TokenFileError(f"token directory {path} is not a directory of this user: refusing")
    if st.st_mode & 0o077:
        os.chmod(path, 0o700)


def write_token(path: Path, token: str) -> None:
    """Write *token* to *path*, owner read/write only (0600), replacing an old one."""
    _private_dir(path.parent)
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    except OSError as exc:
        raise TokenFileError(f"token file {path}: {exc.strerror or exc}") from None
    with os.fdopen(fd, "w") as f:
        os.fchmod(f.fileno(), 0o600)
        f.write(token + "\n")


def new_token() -> str:
    return secrets.token_urlsafe(TOKEN_BYTES)


def matches(given: str | None, token: str) -> bool:
    """Whether *given* is the token (in constant time)."""
    return given is not None and hmac.compare_digest(given.encode(), token.encode())
