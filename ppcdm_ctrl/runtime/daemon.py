"""``ppcdm run``: the rig daemon. Validate config, configure the HAL, pretension, ACTIVE, and
run the fixed-rate loop in real time until told to stop; then stop safely.

* systemd's notify protocol: ``READY=1`` once the drives are enabled and the loop runs in
  ACTIVE, ``STATUS=`` once a second, ``WATCHDOG=1`` from the loop itself while the supervisor
  reports healthy (never from a free-running thread), ``STOPPING=1``, ``RELOADING=1``.
* SIGTERM / SIGINT: safe stop (law off, tensions ramp to the pretension, drives disabled in
  order), exit 0; a second signal during the stop is logged and does not skip the ramp.
* SIGHUP: reload the tuning (the ``controller`` section) in a helper thread; a file that fails
  validation, or that changes more than tuning, is refused with the reason and the running
  config stays; a valid one is applied between two ticks.
* Logs go to stderr with ``<N>`` syslog prefixes under journald (``JOURNAL_STREAM``), plain
  otherwise; no colour.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from hal.base import RigInterface
from hal.registry import backend_class, create_backend
from hal.types import SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.supervisor import State, Supervisor
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.recording.format import (
    EVENT_START,
    EVENT_STOP,
    EVENT_TUNING,
    META_RUN_ID,
    recording_metadata,
    rig_metadata,
)
from ppcdm_ctrl.recording.schema import TICK_SCHEMA, build_row
from ppcdm_ctrl.runtime.clock import MonotonicClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop
from ppcdm_ctrl.runtime.realtime import freeze_gc, setup_realtime, thaw_gc
from ppcdm_ctrl.runtime.sdnotify import SystemdNotifier
from ppcdm_ctrl.runtime.status import StatusServer

log = logging.getLogger("ppcdm")

# One row per tick: the snapshot the tick saw (read before it), its inputs (now, dt, the
# operator events of that tick), the command it produced and what the controller decided; the
# columns are defined once, in ppcdm_ctrl/recording/schema.py (these are its names, kept here
# for the code and tests that import them). ``ppcdm replay`` rebuilds the ticks from these and
# the config in the files' schema metadata (ppcdm_ctrl/recording/format.py).
RECORD_COLUMNS = list(TICK_SCHEMA.names)
RECORD_STRING_COLUMNS = TICK_SCHEMA.string_names
HEALTHY = (State.PRETENSION, State.ACTIVE, State.HOLD, State.STOPPING)
SYSLOG_LEVEL = {
    logging.DEBUG: 7,
    logging.INFO: 6,
    logging.WARNING: 4,
    logging.ERROR: 3,
    logging.CRITICAL: 2,
}


class _JournalFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"<{SYSLOG_LEVEL.get(record.levelno, 6)}>{super().format(record)}"


def setup_logging(level: int = logging.INFO) -> None:
    """stderr, in a form journald keeps well: ``<N>`` level prefixes under systemd."""
    handler = logging.StreamHandler(sys.stderr)
    if os.environ.get("JOURNAL_STREAM"):
        handler.setFormatter(_JournalFormatter("%(name)s: %(message)s"))
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    logging.getLogger("canopen").setLevel(logging.WARNING)  # its INFO is one line per SDO


class BackendProvider(Protocol):
    """What the daemon needs of the world it drives: the backend, and the crane base's height
    above the sway axis. The composition root (``ppcdm run``) passes the demo's emulated rig
    here; the rig itself uses :class:`RegistryBackends`."""

    base_z_m: float

    def create_backend(self, rig: Rig) -> RigInterface: ...

    def close(self, supervisor: Supervisor, t0: float) -> None: ...


class RegistryBackends:
    """The real rig: the configured backend from the registry, nothing beside it."""

    base_z_m = 0.0

    def create_backend(self, rig: Rig) -> RigInterface:
        return create_backend(rig.hal.backend, rig)

    def close(self, supervisor: Supervisor, t0: float) -> None:
        """Nothing runs beside the backend."""


class Daemon:
    """One run of the rig daemon."""

    def __init__(
        self, config_path: str | Path, rig: Rig, provider: BackendProvider | None = None
    ) -> None:
        self.config_path = Path(config_path)
        self.rig = rig
        self.provider = provider if provider is not None else RegistryBackends()
        self.notifier = SystemdNotifier()
        self.stop_signals = 0
        self.stop_cause = ""
        self._reload_event = threading.Event()
        # a validated reload and its recording metadata, handed from the reload worker to the tick
        self._pending_tuning: tuple[Rig, dict[str, str]] | None = None
        self._reload_lock = threading.Lock()
        self.reloads_applied = 0
        self.reloads_refused = 0
        self.started_wall = time.monotonic()
        self.ready_sent = False
        self.exit_code = 0
        self.recorder = None
        self.can_logger = None
        self.backend = None
        self.controller: Controller | None = None
        self.loop: FixedRateLoop | None = None
        self.snap = SensorSnapshot()
        self.base_z_m = 0.0
        self._t0 = math.nan  # monotonic time of the first tick
        self._reported = 0  # supervisor transitions already logged
        self._last_wd = -math.inf
        self._last_status = -math.inf

    # --- signals ----------------------------------------------------------------------------
    def _on_stop_signal(self, signum: int, frame) -> None:
        self.stop_signals += 1
        if self.stop_signals == 1:
            self.stop_cause = f"{signal.Signals(signum).name} received"
        # logging from a signal handler is unsafe; the loop reports the second signal

    def _on_hup(self, signum: int, frame) -> None:
        self._reload_event.set()

    def _reload_worker(self) -> None:
        while True:
            self._reload_event.wait()
            self._reload_event.clear()
            self.notifier.reloading()
            try:
                new = load_rig(self.config_path)
                problem = _tuning_only(self.rig, new)
                if problem:
                    raise ConfigError(self.config_path, [problem])
            except ConfigError as exc:
                self.reloads_refused += 1
                log.error("reload refused, running config kept: %s", exc)
                self.notifier.ready("reload refused")
                continue
            pending = (new, rig_metadata(new))  # the metadata built here, not in the tick
            with self._reload_lock:
                self._pending_tuning = pending
            log.info("reload validated; applying between two ticks")

    def _report_transitions(self) -> None:
        """Log the supervisor's transitions as they happen, from a thread (the tick never logs)."""
        while not self._reporter_stop.wait(0.2):
            n = self.controller.supervisor.n_transitions
            self._log_new_transitions(self._reported)
            self._reported = n

    def _log_new_transitions(self, seen: int) -> None:
        sup = self.controller.supervisor
        new = sup.n_transitions - seen
        if new <= 0:
            return
        for t in list(sup.transitions)[-new:]:
            level = (
                logging.WARNING
                if t.target in (State.HOLD, State.FAULT, State.SAFE)
                else logging.INFO
            )
            log.log(
                level,
                "transition %.3f s %s -> %s: %s",
                t.t_s - self._t0,
                t.source.name,
                t.target.name,
                t.cause,
            )

    # --- lifecycle --------------------------------------------------------------------------
    def run(self) -> int:
        rig = self.rig
        signal.signal(signal.SIGTERM, self._on_stop_signal)
        signal.signal(signal.SIGINT, self._on_stop_signal)
        signal.signal(signal.SIGHUP, self._on_hup)
        threading.Thread(target=self._reload_worker, name="ppcdm-reload", daemon=True).start()
        provider = self.provider
        base_z = provider.base_z_m
        self.base_z_m = base_z
        backend_class(rig.hal.backend)  # import it before memory is locked
        rt = rig.daemon.realtime
        if rt.enabled:
            # before the bus threads start: locking the memory stalls the process for up to
            # a second, which would age every heartbeat past its timeout (measured: 0.8 s)
            setup_realtime(rt.priority, rt.cpu)
        # everything that can fail on config comes before the drives are enabled
        self.controller = Controller(rig, base_z_m=base_z)
        status = StatusServer(
            rig.daemon.status_socket, self.status_document, rig.daemon.status_group
        ).start()
        log.info("status on %s", rig.daemon.status_socket)
        self.loop = FixedRateLoop(1.0 / rig.controller.rate_hz, MonotonicClock(), self._tick)
        self._reporter_stop = threading.Event()
        reporter = threading.Thread(
            target=self._report_transitions, name="ppcdm-report", daemon=True
        )
        reporter.start()
        try:
            log.info("configuring the HAL (%s)", rig.hal.backend)
            self.backend = provider.create_backend(rig)
            self.backend.configure()
            self._start_recording()
            self.backend.activate()
            log.info("drives enabled")
            freeze_gc()
            self.loop.run()
        finally:
            thaw_gc()
            self._reporter_stop.set()
            reporter.join(1.0)
            self._shutdown(status)
        return self.exit_code

    def _start_recording(self) -> None:
        d = self.rig.daemon
        if d.record:
            from ppcdm_ctrl.recording.writer import Recorder

            meta = recording_metadata(self.rig, self.base_z_m, config_path=self.config_path)
            self.recorder = Recorder(
                d.record_dir,
                RECORD_COLUMNS,
                rotate_bytes=int(d.rotate_mb * 2**20),
                rotate_s=d.rotate_s,
                metadata=meta,
                string_columns=RECORD_STRING_COLUMNS,
            ).start()
            log.info("recording ticks to %s (run %s)", d.record_dir, meta[META_RUN_ID])
        net = getattr(self.backend, "network", None)
        if d.can_log and net is not None:
            Path(d.record_dir).mkdir(parents=True, exist_ok=True)
            stamp = time.strftime("%Y%m%d-%H%M%S")
            from ppcdm_ctrl.recording.writer import can_log_writer

            self.can_logger = can_log_writer(
                Path(d.record_dir) / f"can-{stamp}.log", int(d.rotate_mb * 2**20), d.rotate_s
            )
            net.notifier.add_listener(self.can_logger)
            log.info("logging raw CAN traffic (candump format) to %s", d.record_dir)

    # --- the tick -----------------------------------------------------------------------------
    def _tick(self, now: float, dt: float) -> bool:
        ctl = self.controller
        sup = ctl.supervisor
        events = 0  # what happened before this tick (recorded: replay repeats it)
        meta = None
        # not on the first tick: the run's first file carries the config the controller was
        # built with (a reload validated before the loop started applies one tick later)
        if self._pending_tuning is not None and not math.isnan(self._t0):
            with self._reload_lock:
                (new, meta), self._pending_tuning = self._pending_tuning, None
            ctl.apply_tuning(new.controller)
            self.rig = new
            self.reloads_applied += 1
            self.notifier.ready("tuning reloaded")
            events |= EVENT_TUNING
        if math.isnan(self._t0):
            self._t0 = now
            ctl.start(now)
            events |= EVENT_START
        limit = self.rig.daemon.duration_s
        if limit is not None and now - self._t0 >= limit and not self.stop_signals:
            self.stop_signals = 1
            self.stop_cause = f"duration {limit:g} s reached"
        if self.stop_signals and sup.state not in (State.STOPPING, State.IDLE, State.SAFE):
            ctl.request_stop(now, self.stop_cause)
            self.notifier.stopping(f"safe stop: {self.stop_cause}")
            events |= EVENT_STOP
        snap = self.snap
        self.backend.read(now, snap)
        cmd = ctl.tick(now, dt, snap)
        self.backend.write(now, cmd)
        state = sup.state
        if state == State.ACTIVE and not self.ready_sent:
            self.ready_sent = True
            self.notifier.ready("ACTIVE")
        self._feed_watchdog(now, state)
        if self.recorder is not None:
            self._record(now, dt, snap, cmd, events, meta)
        if self.stop_signals:
            if state == State.IDLE:
                return False
            if state == State.SAFE:
                self.exit_code = 1 if "safe state" in sup.cause else 0
                return False
        return True

    def _feed_watchdog(self, now: float, state: State) -> None:
        n = self.notifier
        healthy = state in HEALTHY and self.backend.healthy()
        if n.watchdog_s is not None and healthy and now - self._last_wd >= n.watchdog_s / 2:
            self._last_wd = now
            n.watchdog()
        if now - self._last_status >= 1.0:
            self._last_status = now
            sup = self.controller.supervisor
            s = self.snap
            n.status(
                f"{sup.state.name}: theta {math.degrees(s.theta_x_rad):+.2f}/"
                f"{math.degrees(s.theta_y_rad):+.2f} deg, T {s.tension_n[0]:.0f}/"
                f"{s.tension_n[1]:.0f}/{s.tension_n[2]:.0f} N"
            )

    def _record(self, now, dt, snap, cmd, events, meta) -> None:
        """Hand this tick's row to the recorder: one tuple of the values already in memory (the
        snapshot is the one the tick read, the command the one it produced), built by the tick
        schema; the first tick under a reloaded config starts a new file carrying that config
        (*meta*)."""
        loop = self.loop
        n = loop.ticks  # this tick's index (the loop counts it when it returns)
        if n:
            i = (n - 1) % len(loop._latency_s)
            latency, compute = float(loop._latency_s[i]), float(loop._compute_s[i])
        else:
            latency = compute = math.nan
        row = build_row(now, dt, snap, cmd, self.controller.last, n, latency, compute, events)
        if meta is None:
            self.recorder.put(row)
        else:
            self.recorder.put_new_file(row, meta, "tuning")

    def _shutdown(self, status: StatusServer) -> None:
        """Disable the drives (whatever happened), close everything, say why we stopped."""
        sup = self.controller.supervisor
        if self.stop_signals > 1:
            log.warning(
                "%d stop signals received; the safe stop was not cut short", self.stop_signals
            )
        log.info("loop ended in %s (%s)", sup.state.name, sup.cause)
        st = self.loop.stats()
        log.info(
            "loop: %d ticks, %d overruns (%d cycles skipped), wake-up p50 %.0f us, p99 %.0f us, "
            "max %.0f us; tick p50 %.0f us, max %.0f us",
            st.ticks,
            st.overruns,
            st.skipped_cycles,
            st.latency_p50_s * 1e6,
            st.latency_p99_s * 1e6,
            st.latency_max_s * 1e6,
            st.compute_p50_s * 1e6,
            st.compute_max_s * 1e6,
        )
        self.notifier.stopping(f"stopped: {sup.cause}")
        try:
            if self.backend is not None:
                self.backend.deactivate()
                log.info("drives disabled")
        finally:
            close = getattr(self.backend, "close", None)
            if close is not None:
                close()
            self.provider.close(sup, self._t0)
            if self.recorder is not None:
                self.recorder.close()
                if self.recorder.error is not None:
                    log.error("recording failed: %r", self.recorder.error)
                log.info(
                    "recorded %d ticks (%d dropped) in %s",
                    self.recorder.written,
                    self.recorder.dropped,
                    ", ".join(str(p) for p in self.recorder.files),
                )
            if self.can_logger is not None:
                self.can_logger.stop()
            status.close()
            self._log_new_transitions(self._reported)  # what the reporter had not logged yet
            self._reported = sup.n_transitions

    # --- status -----------------------------------------------------------------------------
    def status_document(self) -> dict:
        ctl = self.controller
        loop = self.loop
        if ctl is None or loop is None:
            return {"state": "STARTING"}
        st = loop.stats()
        sup = ctl.supervisor
        s = self.snap
        us = 1e6
        return {
            "state": sup.state.name,
            "cause": sup.cause,
            "law": ctl.law,
            "uptime_s": time.monotonic() - self.started_wall,
            "rate_hz": 1.0 / loop.period_s,
            "ticks": st.ticks,
            "overruns": st.overruns,
            "skipped_cycles": st.skipped_cycles,
            "latency_us": {
                "p50": st.latency_p50_s * us,
                "p99": st.latency_p99_s * us,
                "p999": st.latency_p999_s * us,
                "max": st.latency_max_s * us,
            },
            "compute_us": {
                "p50": st.compute_p50_s * us,
                "p99": st.compute_p99_s * us,
                "max": st.compute_max_s * us,
            },
            "tension_n": list(s.tension_n),
            "lift_tension_n": s.lift_tension_n,
            "swing_deg": [math.degrees(s.theta_x_rad), math.degrees(s.theta_y_rad)],
            "active_faults": [sup.cause]
            if sup.state in (State.HOLD, State.FAULT, State.SAFE)
            else [],
            "transitions": [_describe(t, self._t0) for t in list(sup.transitions)[-10:]],
            "recorded": self.recorder.accepted if self.recorder else 0,
            "written": self.recorder.written if self.recorder else 0,
            "dropped": self.recorder.dropped if self.recorder else 0,
            "reloads": {"applied": self.reloads_applied, "refused": self.reloads_refused},
        }


def _describe(t, t0: float) -> str:
    return f"{t.t_s - t0:.3f} s {t.source.name}->{t.target.name}: {t.cause}"


def _tuning_only(old: Rig, new: Rig) -> str:
    """'' when *new* differs from *old* only in reloadable tuning, else why not."""
    a, b = old.model_dump(), new.model_dump()
    for key in a:
        if key != "controller" and a[key] != b[key]:
            return f"{key}: only the controller tuning can be reloaded; restart for this change"
    for key in ("law", "rate_hz"):
        if a["controller"][key] != b["controller"][key]:
            return f"controller.{key}: cannot change while running; restart for this change"
    return ""


def main(config_path: str, compose: Callable[[Rig], BackendProvider | None] | None = None) -> int:
    """``ppcdm run --config FILE``; *compose* builds what runs beside the daemon (the demo's
    emulated rig) from the validated config, or None for the rig's configured backend."""
    setup_logging()
    try:
        rig = load_rig(config_path)
        provider = compose(rig) if compose is not None else None
    except ConfigError as exc:
        log.error("%s", exc)
        return 2
    daemon = Daemon(config_path, rig, provider)
    try:
        return daemon.run()
    except Exception as exc:  # the daemon says why it stopped
        log.critical("stopped: %s: %s", type(exc).__name__, exc)
        daemon.notifier.stopping(f"failed: {exc}")
        return 1
