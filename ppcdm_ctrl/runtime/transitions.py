"""The supervisor's transitions, reported from a thread (the tick never logs nor writes files).

Every 0.2 s the reporter logs the transitions made since it last looked and, when one of them
entered FAULT, SAFE or DEGRADED, writes the latch to the state directory (atomic and fsynced)
so that the fault survives a restart (:mod:`ppcdm_ctrl.runtime.latch`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from ppcdm_ctrl.control.supervisor import State, Supervisor, Transition

log = logging.getLogger("ppcdm")
LATCHING = (State.FAULT, State.SAFE, State.DEGRADED)
WARN = (State.HOLD, State.FAULT, State.SAFE, State.DEGRADED)
PERIOD_S = 0.2


class TransitionReporter:
    """Logs new transitions and latches FAULT/SAFE through *on_latch*."""

    def __init__(
        self,
        supervisor: Supervisor,
        t0: Callable[[], float],
        on_latch: Callable[[Transition], None],
    ) -> None:
        self.supervisor = supervisor
        self.t0 = t0
        self.on_latch = on_latch
        self.seen = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ppcdm-report", daemon=True)

    def start(self) -> TransitionReporter:
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(PERIOD_S):
            self.report()

    def report(self) -> None:
        """Log (and latch) what happened since the last call."""
        sup = self.supervisor
        n = sup.n_transitions
        new = n - self.seen
        if new <= 0:
            return
        t0 = self.t0()
        for t in list(sup.transitions)[-new:]:
            level = logging.WARNING if t.target in WARN else logging.INFO
            log.log(
                level,
                "transition %.3f s %s -> %s: %s",
                t.t_s - t0,
                t.source.name,
                t.target.name,
                t.cause,
            )
            if t.target in LATCHING:
                try:
                    self.on_latch(t)
                except OSError as exc:  # said loudly; the supervisor still holds SAFE
                    log.critical("could not write the latch: %s", exc)
        self.seen = n

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.report()  # what the thread had not reported yet
