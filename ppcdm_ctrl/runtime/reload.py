"""Reloading the tuning while the rig runs (SIGHUP or ``ppcdm reload``).

The file is parsed and validated off the loop, in a child process (so that no parse can hold
the GIL for long: a hostile file cannot stall the loop), started from the reloader's own thread
(SIGHUP) or from the asking client's thread (``ppcdm reload``, which waits for the verdict and
so lets ``systemctl reload`` fail when the reload is refused). A valid file that changes only the
reloadable tuning is handed to the tick as one pending pair (the new config and its recording
metadata) and applied between two ticks; anything else is refused with the reason and the
running config stays. Any exception is a refused reload, never a dead thread.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from pathlib import Path

from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.isolated_load import load_rig_isolated
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.model.reload_rules import reload_problem
from ppcdm_ctrl.recording.format import rig_metadata

log = logging.getLogger("ppcdm")


class Reloader:
    """Validates reloads off the loop and hands the tick what to apply."""

    def __init__(
        self,
        config_path: Path,
        current: Callable[[], Rig],
        on_start: Callable[[], object] = lambda: None,
        on_refused: Callable[[], object] = lambda: None,
        on_verdict: Callable[[bool, str], object] = lambda ok, message: None,
    ) -> None:
        self.config_path = config_path
        self.current = current
        self.on_start = on_start  # e.g. systemd's RELOADING=1
        self.on_refused = on_refused  # e.g. READY=1 again, the running config kept
        self.on_verdict = on_verdict  # every verdict (validated or refused), e.g. to the stream
        self.applied = 0
        self.refused = 0
        self._lock = threading.Lock()
        self._pending: tuple[Rig, dict[str, str]] | None = None
        self._event = threading.Event()
        self._thread = threading.Thread(target=self._worker, name="ppcdm-reload", daemon=True)

    def start(self) -> Reloader:
        self._thread.start()
        return self

    def request(self) -> None:
        """From the SIGHUP handler: validate in the reloader's thread."""
        self._event.set()

    def _worker(self) -> None:
        while True:
            self._event.wait()
            self._event.clear()
            self.reload_now()

    def reload_now(self) -> tuple[bool, str]:
        """Validate the file now; (True, message) when it will be applied, else (False, why)."""
        self.on_start()
        try:
            new = load_rig_isolated(self.config_path)  # a child process: the GIL stays free
            problem = reload_problem(self.current(), new)
            if problem:
                raise ConfigError(self.config_path, [problem])
            pending = (new, rig_metadata(new))  # the metadata built here, not in the tick
        except ConfigError as exc:
            return self._refuse(str(exc))
        except Exception as exc:  # a reload must never kill the reloader
            return self._refuse(f"{type(exc).__name__}: {exc}")
        with self._lock:
            self._pending = pending
        log.info("reload validated; applying between two ticks")
        message = "reload validated; applied between two ticks"
        self.on_verdict(True, message)
        return True, message

    def _refuse(self, why: str) -> tuple[bool, str]:
        self.refused += 1
        log.error("reload refused, running config kept: %s", why)
        self.on_refused()
        message = f"reload refused, running config kept: {why}"
        self.on_verdict(False, message)
        return False, message

    @property
    def has_pending(self) -> bool:
        return self._pending is not None

    def take(self) -> tuple[Rig, dict[str, str]] | None:
        """The pending reload, once (called by the tick)."""
        if self._pending is None:
            return None
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            self.applied += 1
        return pending
