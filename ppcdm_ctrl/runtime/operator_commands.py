"""The operator's commands to the daemon (``ppcdm arm | stop | reset | reload``), carried out
for a client of the control socket.

A command runs on the socket's client thread; it never touches the drives' commands itself
but asks the loop's tick through the daemon's flags and waits (up to
:data:`COMMAND_TIMEOUT_S`) until the tick has carried it out. Arming enables the drives here,
off the loop, while the tick leaves them alone (``_hal_busy``). One command at a time.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from hal.errors import HalError
from hal.types import SensorSnapshot, Status
from ppcdm_ctrl.control.supervisor import State, Supervisor
from ppcdm_ctrl.runtime.control_socket import COMMANDS, Peer

if TYPE_CHECKING:
    from ppcdm_ctrl.runtime.daemon import Daemon

log = logging.getLogger("ppcdm")
COMMAND_TIMEOUT_S = 20.0  # how long a command waits for the tick to carry it out
DRIVE_STATE_FAULT = "drive fault: drive "  # the supervisor's cause for a drive's own state


class OperatorCommands:
    """Carries out the operator's commands on one daemon."""

    def __init__(self, daemon: Daemon) -> None:
        self.daemon = daemon
        self._handlers: dict[str, Callable[[Peer], tuple[bool, str]]] = {
            "arm": self._arm,
            "stop": self._stop,
            "reset": self._reset,
            "reload": self._reload,
        }
        assert set(self._handlers) == set(COMMANDS), "the socket's commands, each handled here"

    def handle(self, command: str, peer: Peer) -> dict:
        """Carry out *command* for *peer*; the outcome as the client's answer."""
        d = self.daemon
        log.info("command %s from %s (uid %d, pid %d)", command, peer.user, peer.uid, peer.pid)
        handler = self._handlers[command]  # the socket passes only COMMANDS
        if d.controller is None or d.loop is None or d.backend is None:
            ok, message = False, "the daemon is still starting"
        else:
            with d._command_lock:
                ok, message = handler(peer)
        log.log(logging.INFO if ok else logging.WARNING, "command %s: %s", command, message)
        if d.stream is not None:
            d.stream.publish("command", command=command, user=peer.user, ok=ok, message=message)
        sup = d.controller.supervisor if d.controller is not None else None
        return {
            "ok": ok,
            "message": message,
            "state": sup.state.name if sup is not None else "STARTING",
            "armed": d.armed,
            "latched": d.latch_cause() is not None,
        }

    def _arm(self, peer: Peer) -> tuple[bool, str]:
        d = self.daemon
        assert d.controller is not None and d.backend is not None  # handle() checks
        sup = d.controller.supervisor
        if d.stop_signals:
            return False, "the daemon is shutting down"
        if d.latch is not None:
            return False, f"latched: {d.latch.describe()}; `ppcdm reset` first"
        if d.armed or d._hal_busy or sup.state != State.IDLE:
            return False, f"already armed ({sup.state.name})"
        d._hal_busy = True
        try:
            d._activate()
        except (HalError, OSError) as exc:
            with _LogSuppressed():
                d.backend.deactivate()
            d.armed = False
            return False, f"arm failed, drives disabled: {exc}"
        finally:
            d._hal_busy = False
        d._start_request = True
        if not wait_until(lambda: not d._start_request):
            return False, "armed, but the loop did not start the controller"
        return True, f"armed by {peer.user}: {sup.state.name}"

    def _stop(self, peer: Peer) -> tuple[bool, str]:
        d = self.daemon
        assert d.controller is not None  # handle() checks
        sup = d.controller.supervisor
        state = sup.state
        if state == State.STOPPING:
            return True, "already stopping"
        if state in (State.SAFE, State.DEGRADED):
            return False, f"in {state.name}: nothing to ramp; `ppcdm reset` brings it to rest"
        if state not in (State.PRETENSION, State.ACTIVE, State.HOLD):
            return False, f"nothing to stop: {state.name}, drives disabled"
        d._stop_request = f"operator stop by {peer.user}"
        if not wait_until(lambda: not d.armed and not d._hal_busy):
            return False, f"stop requested; still {sup.state.name} after {COMMAND_TIMEOUT_S:g} s"
        return True, f"stopped ({sup.state.name}): drives disabled"

    def _reset(self, peer: Peer) -> tuple[bool, str]:
        d = self.daemon
        assert d.controller is not None and d.backend is not None  # handle() checks
        sup = d.controller.supervisor
        state = sup.state
        latched = state in (State.SAFE, State.DEGRADED)
        if d.latch is None and not latched:
            return False, "nothing to reset: no fault is latched"
        if state == State.FAULT or (d.latch is not None and d.armed and not latched):
            return False, f"wait: {state.name} is still settling"
        if latched:
            blocker = persisting_fault(sup, d.snap, d.loop_now())
            if blocker:
                return False, f"reset refused: the cause persists: {blocker}"
            d._reset_request = True
            if not wait_until(lambda: sup.state == State.IDLE and not d.armed):
                return False, f"reset requested; still {sup.state.name}"
        elif not d.backend.healthy():
            return False, "reset refused: the bus is not healthy (receive thread stopped)"
        was = d.latch.cause if d.latch is not None else sup.cause
        d.state_dir.clear_latch()
        d.latch = None
        d._fault_reset_granted = True
        return True, f"reset by {peer.user}: latch cleared (was: {was}); `ppcdm arm` to start"

    def _reload(self, peer: Peer) -> tuple[bool, str]:
        reloader = self.daemon.reloader
        ok, message = reloader.reload_now()
        if ok and not wait_until(lambda: not reloader.has_pending, 5.0):
            return False, "reload validated but not applied within 5 s"
        return ok, "reload applied" if ok else message


def wait_until(done: Callable[[], bool], timeout_s: float = COMMAND_TIMEOUT_S) -> bool:
    """Poll *done* every 10 ms until it holds (True) or *timeout_s* passed (False)."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def persisting_fault(sup: Supervisor, snap: SensorSnapshot, now_s: float) -> str:
    """What of the supervisor's hard-fault conditions still holds on *snap* ('' if none): a
    reset of SAFE or DEGRADED is refused while its cause persists (in DEGRADED the lost drive
    is judged like any other: its lost heartbeat blocks the reset). A drive's own fault state
    (its FAULT, its emergency) does not count: only the fault reset on the arm after the reset
    can clear it, and that arm fails if the drive's cause persists."""
    cause = sup._hard_fault(now_s, snap, Status.OK, Status.OK, sup.limits, exempt_lost=False)
    return "" if cause.startswith(DRIVE_STATE_FAULT) else cause


class _LogSuppressed:
    """``contextlib.suppress(Exception)`` that also logs what it swallowed."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: object, exc: BaseException | None, tb: object) -> bool:
        if exc is not None and isinstance(exc, Exception):
            log.warning("%s: %s", type(exc).__name__, exc)
            return True
        return False
