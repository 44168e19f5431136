"""``ppcdm run``: the rig daemon. Validate config, configure the HAL, and run the fixed-rate loop
in real time until told to stop; arm, stop and reset on an operator's command.

* **Armed or not.** The daemon comes up with the bus configured and the drives disabled. It arms
  (drives enabled, PRETENSION -> ACTIVE) on ``ppcdm arm``, or by itself at start when
  ``daemon.autostart`` is on, and never while a fault is latched. ``ppcdm stop`` is a safe stop
  (tensions ramp to the pretension, drives disabled) after which the daemon stays up, disarmed.
* **A fault stays latched** until an operator's ``ppcdm reset``: entering FAULT/SAFE writes the
  latch to the state directory, and a daemon that starts with a latch there, or after a previous
  daemon died without its clean stop, comes up disarmed (:mod:`ppcdm_ctrl.runtime.latch`). A
  drive in fault is fault-reset only on the arm that follows an operator's reset.
* systemd's notify protocol: ``READY=1`` once the daemon is where it rests (ACTIVE after an
  autostart, else running disarmed), ``STATUS=`` once a second with the health,
  ``WATCHDOG=1`` from the loop itself in every state while the loop runs (a hung or stalled
  loop is killed by systemd; a latched SAFE is not), ``STOPPING=1``, ``RELOADING=1``.
* SIGTERM / SIGINT: safe stop (law off, tensions ramp to the pretension, drives disabled in
  order), exit 0; a second signal during the stop is logged and does not skip the ramp.
* SIGHUP or ``ppcdm reload``: reload the tuning (:mod:`ppcdm_ctrl.runtime.reload`).
* One daemon per rig (an exclusive lock in the state directory); the status/command socket is
  authorised by peer credentials (:mod:`ppcdm_ctrl.runtime.control_socket`).
* The commands are carried out by :mod:`ppcdm_ctrl.runtime.operator_commands`, the status
  document is built by :mod:`ppcdm_ctrl.runtime.status_document`; this module is the
  lifecycle and the tick.
* The live stream (``subscribe`` on that socket, :mod:`ppcdm_ctrl.runtime.stream`): the tick
  leaves its row for a publisher thread, which sends every ``daemon.stream_hz``-th of a second's
  newest row and every event to the subscribers (``ppcdm view``).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from hal.base import RigInterface
from hal.registry import backend_class, create_backend
from hal.types import DriveCommand, SensorSnapshot, Status
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.supervisor import State, Supervisor, Transition
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.recording.format import (
    EVENT_RESET,
    EVENT_START,
    EVENT_STOP,
    EVENT_TUNING,
    META_RUN_ID,
    recording_metadata,
)
from ppcdm_ctrl.recording.schema import TICK_SCHEMA, build_row
from ppcdm_ctrl.runtime.clock import MonotonicClock
from ppcdm_ctrl.runtime.control_socket import (
    Authoriser,
    ControlServer,
    Peer,
    SocketPathError,
    group_id,
)
from ppcdm_ctrl.runtime.latch import LatchRecord, StateDir, StateDirError, utc_now
from ppcdm_ctrl.runtime.logsetup import setup_logging
from ppcdm_ctrl.runtime.loop import FixedRateLoop
from ppcdm_ctrl.runtime.operator_commands import OperatorCommands, wait_until
from ppcdm_ctrl.runtime.realtime import freeze_gc, setup_realtime, thaw_gc
from ppcdm_ctrl.runtime.reload import Reloader
from ppcdm_ctrl.runtime.sdnotify import SystemdNotifier
from ppcdm_ctrl.runtime.status_document import latch_cause, status_document
from ppcdm_ctrl.runtime.stream import StreamPublisher
from ppcdm_ctrl.runtime.transitions import TransitionReporter

if TYPE_CHECKING:  # imported where used: pyarrow and python-can load only when recording
    import can

    from ppcdm_ctrl.recording.writer import Recorder

log = logging.getLogger("ppcdm")
__all__ = ["RECORD_COLUMNS", "Daemon", "main", "setup_logging"]

# One row per tick: the snapshot the tick saw (read before it), its inputs (now, dt, the
# operator events of that tick), the command it produced and what the controller decided; the
# columns are defined once, in ppcdm_ctrl/recording/schema.py (these are its names, kept here
# for the code and tests that import them). ``ppcdm replay`` rebuilds the ticks from these and
# the config in the files' schema metadata (ppcdm_ctrl/recording/format.py).
RECORD_COLUMNS = list(TICK_SCHEMA.names)
RECORD_STRING_COLUMNS = TICK_SCHEMA.string_names
ARMED_STATES = (State.PRETENSION, State.ACTIVE, State.HOLD, State.STOPPING)
STREAM_STATS_TICKS = 2048  # the stream's loop percentiles: the newest ticks (10 s at 200 Hz)


class BackendProvider(Protocol):
    """What the daemon needs of the world it drives: the backend, and the crane base's height
    above the sway axis when the world fixes it (an emulated rig's scenario; None: the rig
    file's ``ship.base_above_sway_axis_m``). The composition root (``ppcdm run``) passes the
    demo's emulated rig here; the rig itself uses :class:`RegistryBackends`."""

    base_z_m: float | None

    def create_backend(self, rig: Rig) -> RigInterface: ...

    def close(self, supervisor: Supervisor, t0: float) -> None: ...


class RegistryBackends:
    """The real rig: the configured backend from the registry, nothing beside it."""

    base_z_m: float | None = None  # the rig file's ship.base_above_sway_axis_m

    def create_backend(self, rig: Rig) -> RigInterface:
        return create_backend(rig.hal.backend, rig)

    def close(self, supervisor: Supervisor, t0: float) -> None:
        """Nothing runs beside the backend."""


def sway_lever_m(rig: Rig, provider: BackendProvider) -> float:
    """The crane base's height above the sway axis the controller uses: the emulated world's
    when the provider fixes one (its scenario), else the rig file's
    ``ship.base_above_sway_axis_m``."""
    world = provider.base_z_m
    return rig.ship.base_above_sway_axis_m if world is None else world


class StartRefusedError(RuntimeError):
    """The daemon cannot start as configured (lock held, socket in use, unwritable dirs)."""


class Daemon:
    """One run of the rig daemon: lifecycle, signals, operator commands and the loop's tick."""

    def __init__(
        self, config_path: str | Path, rig: Rig, provider: BackendProvider | None = None
    ) -> None:
        self.config_path = Path(config_path)
        self.rig = rig
        self.provider = provider if provider is not None else RegistryBackends()
        self.notifier = SystemdNotifier()
        d = rig.daemon
        self.state_dir = StateDir(d.state_dir if d.state_dir is not None else d.record_dir)
        self.reloader = Reloader(
            self.config_path,
            lambda: self.rig,
            on_start=lambda: self.notifier.reloading(),
            on_refused=lambda: self.notifier.ready("reload refused"),
            on_verdict=self._reload_verdict,
        )
        self.stop_signals = 0
        self.stop_cause = ""
        self.started_wall = time.monotonic()
        self.ready_sent = False
        self.exit_code = 0
        self.recorder: Recorder | None = None
        self._configured = False  # the backend's configure() succeeded (the bus is ours)
        self.can_logger: can.Listener | None = None
        self.backend: RigInterface | None = None
        self.controller: Controller | None = None
        self.loop: FixedRateLoop | None = None
        self.reporter: TransitionReporter | None = None
        self.stream: StreamPublisher | None = None
        self.snap = SensorSnapshot()
        self.base_z_m = 0.0
        self.run_id = ""
        self.latch: LatchRecord | None = None
        self._t0 = math.nan  # monotonic time of the first tick
        self._last_wd = -math.inf
        self._last_status = -math.inf
        # Who owns the drives. The tick writes commands unless a worker is enabling or
        # disabling them (``_hal_busy``); operator requests reach the tick as flags.
        self.armed = False  # drives enabled (activate() done, deactivate() not yet)
        self._hal_busy = False
        self._start_request = False  # armed: the next tick starts the controller
        self._stop_request = ""  # an operator stop, with its cause
        self._reset_request = False  # an operator reset of SAFE
        self._disarm = threading.Event()  # the tick asks the HAL worker to disable the drives
        self._fault_reset_granted = False  # an operator reset allows one drive fault reset
        self._command_lock = threading.Lock()  # one operator command at a time
        self.commands = OperatorCommands(self)
        self._write_status = Status.OK  # the last write's, judged by the next tick

    # --- signals ----------------------------------------------------------------------------
    def _on_stop_signal(self, signum: int, frame: object) -> None:
        self.stop_signals += 1
        if self.stop_signals == 1:
            self.stop_cause = f"{signal.Signals(signum).name} received"
        # logging from a signal handler is unsafe; the loop reports the second signal

    def _on_hup(self, signum: int, frame: object) -> None:
        self.reloader.request()

    # --- lifecycle --------------------------------------------------------------------------
    def run(self) -> int:
        """Run until stopped; the exit status."""
        signal.signal(signal.SIGTERM, self._on_stop_signal)
        signal.signal(signal.SIGINT, self._on_stop_signal)
        signal.signal(signal.SIGHUP, self._on_hup)
        self._take_state_dir()
        try:
            return self._run_locked()
        finally:
            self.state_dir.release()

    def _take_state_dir(self) -> None:
        """The instance lock, the latch in force, and a previous daemon's unclean exit."""
        try:
            self.state_dir.acquire()
        except (OSError, StateDirError) as exc:
            raise StartRefusedError(str(exc)) from None
        self.latch = self.state_dir.latch()
        unclean = self.state_dir.previous_unclean_exit()
        if unclean is not None and self.latch is None:
            pid = unclean.get("pid")
            self.latch = LatchRecord(
                cause=f"the previous daemon (pid {pid}) ended without its safe stop",
                state="UNCLEAN-EXIT",
                utc=utc_now(),
                run_id=str(unclean.get("run_id", ""))[:64],
                pid=pid if isinstance(pid, int) else 0,
            )
            self.state_dir.write_latch(self.latch)
        if self.latch is not None:
            log.warning(
                "latched: %s; the drives stay disabled until an operator's `ppcdm reset`",
                self.latch.describe(),
            )

    def _check_start(self) -> None:
        """What can be refused before anything is enabled: groups, writable directories."""
        d = self.rig.daemon
        for key, group in (("status_group", d.status_group), ("operator_group", d.operator_group)):
            if group is not None:
                try:
                    group_id(group)
                except KeyError:
                    why = f"daemon.{key}: no group {group!r} on this host"
                    raise StartRefusedError(why) from None
        if d.record:
            _check_writable(Path(d.record_dir), "daemon.record_dir")

    def _run_locked(self) -> int:
        rig = self.rig
        d = rig.daemon
        self.base_z_m = sway_lever_m(rig, self.provider)
        backend_class(rig.hal.backend)  # import it before memory is locked
        self._check_start()
        rt = d.realtime
        if rt.enabled:
            # before the bus threads start: locking the memory stalls the process for up to
            # a second, which would age every heartbeat past its timeout (measured: 0.8 s)
            setup_realtime(rt.priority, rt.cpu)
        # everything that can fail on config comes before the drives are enabled
        self.controller = Controller(rig, base_z_m=self.base_z_m)
        self.loop = FixedRateLoop(1.0 / rig.controller.rate_hz, MonotonicClock(), self._tick)
        self.stream = StreamPublisher(
            d.stream_hz,
            self.controller.supervisor,
            lambda: self._t0,
            self._stream_hello,
            lambda: self.status_document(STREAM_STATS_TICKS),
        )
        stream = self.stream
        server = ControlServer(
            d.status_socket,
            self.status_document,
            self.handle_command,
            Authoriser(d.status_group, d.operator_group),
            subscribe=lambda conn, peer: stream.subscribe(conn, peer.user),
        )
        try:
            server.start()
        except (OSError, SocketPathError) as exc:
            raise StartRefusedError(str(exc)) from None
        log.info("status on %s (and operator commands)", d.status_socket)
        self.reporter = TransitionReporter(
            self.controller.supervisor, lambda: self._t0, self._latch_transition
        ).start()
        self.reloader.start()
        self.stream.start()
        threading.Thread(target=self._hal_worker, name="ppcdm-drives", daemon=True).start()
        try:
            log.info("configuring the HAL (%s)", rig.hal.backend)
            self.backend = self.provider.create_backend(rig)
            self.backend.configure()
            self._configured = True
            self._start_recording()
            self.state_dir.mark_running(self.run_id)
            if d.autostart and self.latch is None:
                self._activate()
                self._start_request = True
            elif self.latch is None:
                log.info("disarmed: drives disabled, waiting for `ppcdm arm`")
            freeze_gc()
            self.loop.run()
        finally:
            thaw_gc()
            self.reporter.stop()
            self.stream.stop()
            self._shutdown(server)
        return self.exit_code

    def _activate(self) -> None:
        """Enable the drives (slow, off the loop); a drive fault is reset only when an
        operator's reset allowed it."""
        assert self.backend is not None
        grant, self._fault_reset_granted = self._fault_reset_granted, False
        self.backend.activate(fault_reset=grant)
        self.armed = True
        log.info("drives enabled")

    def _hal_worker(self) -> None:
        """Disables the drives when the tick asks (after a stop or a reset reached IDLE)."""
        while True:
            self._disarm.wait()
            self._disarm.clear()
            try:
                assert self.backend is not None
                self.backend.deactivate()
                log.info("drives disabled")
            except Exception as exc:  # said loudly; the brakes hold with the drives off anyway
                log.error("disabling the drives failed: %s", exc)
            finally:
                self.armed = False
                self._hal_busy = False

    def _latch_transition(self, t: Transition) -> None:
        """FAULT or SAFE entered: latch it on disk (from the reporter thread)."""
        self.latch = LatchRecord(
            cause=t.cause, state=t.target.name, utc=utc_now(), run_id=self.run_id, pid=os.getpid()
        )
        self.state_dir.write_latch(self.latch)
        if self.stream is not None:
            self.stream.publish("latch", state=t.target.name, cause=t.cause)

    def _reload_verdict(self, ok: bool, message: str) -> None:
        """A reload validated or refused (from the thread that validated it)."""
        if self.stream is not None:
            self.stream.publish("reload", ok=ok, message=message)

    def _stream_hello(self) -> dict:
        """What a subscriber needs to read the stream: the columns, rates and the config."""
        return {
            "columns": RECORD_COLUMNS,
            "units": [TICK_SCHEMA.units[c] for c in RECORD_COLUMNS],
            "rate_hz": self.rig.controller.rate_hz,
            "run_id": self.run_id,
            "rig": self.rig.model_dump(mode="json"),
        }

    def _start_recording(self) -> None:
        d = self.rig.daemon
        if d.record:
            from ppcdm_ctrl.recording.writer import Recorder

            meta = recording_metadata(self.rig, self.base_z_m, config_path=self.config_path)
            self.run_id = meta[META_RUN_ID]
            self.recorder = Recorder(
                d.record_dir,
                RECORD_COLUMNS,
                rotate_bytes=int(d.rotate_mb * 2**20),
                rotate_s=d.rotate_s,
                metadata=meta,
                string_columns=RECORD_STRING_COLUMNS,
            ).start()
            log.info("recording ticks to %s (run %s)", d.record_dir, meta[META_RUN_ID])
        else:
            log.warning("daemon.record is off: this run is not recorded")
        net = getattr(self.backend, "network", None)
        if d.can_log and net is not None:
            Path(d.record_dir).mkdir(parents=True, exist_ok=True)
            stamp = time.strftime("%Y%m%d-%H%M%S")
            from ppcdm_ctrl.recording.writer import can_log_writer

            self.can_logger = can_log_writer(
                Path(d.record_dir) / f"can-{stamp}-{os.getpid()}.log",
                int(d.rotate_mb * 2**20),
                d.rotate_s,
            )
            net.notifier.add_listener(self.can_logger)
            log.info("logging raw CAN traffic (candump format) to %s", d.record_dir)

    # --- the tick -----------------------------------------------------------------------------
    def _tick(self, now: float, dt: float) -> bool:
        ctl = self.controller
        assert ctl is not None and self.backend is not None
        sup = ctl.supervisor
        events = 0  # what happened before this tick (recorded: replay repeats it)
        meta: dict[str, str] | None = None
        first = math.isnan(self._t0)
        # not on the first tick: the run's first file carries the config the controller was
        # built with (a reload validated before the loop started applies one tick later)
        if not first and self.reloader.has_pending:
            pending = self.reloader.take()
            if pending is not None:
                new, meta = pending
                ctl.apply_tuning(new.controller)
                self.rig = new
                self.notifier.ready("tuning reloaded")
                events |= EVENT_TUNING
        if first:
            self._t0 = now
        events |= self._operator_events(now)
        snap = self.snap
        read_status = self.backend.read(now, snap)
        cmd = ctl.tick(now, dt, snap, read_status, self._write_status)
        if not self._hal_busy:
            self._write_status = self.backend.write(now, cmd)
        state = sup.state
        if (
            self.armed
            and state == State.IDLE
            and not (self._hal_busy or self._start_request or self.stop_signals)
        ):  # a stop or a reset brought the rig to rest: disable the drives, off the loop
            self._hal_busy = True
            self._disarm.set()
        if not self.ready_sent and self._at_rest(state):
            self.ready_sent = True
            self.notifier.ready(state.name if self.armed else "disarmed")
        self._feed_watchdog(now, state)
        stream = self.stream
        if self.recorder is not None or (stream is not None and stream.active):
            self._record(now, dt, snap, cmd, events, meta)
        if self.stop_signals:
            if state == State.IDLE:
                if not self.armed and self.latch is not None and self.rig.daemon.autostart:
                    self.exit_code = 1  # asked to run, but a latched fault kept it disarmed
                return False
            if state == State.SAFE:
                self.exit_code = 1 if "safe state" in sup.cause else 0
                return False
        return True

    def _operator_events(self, now: float) -> int:
        """Carry out what operators and signals asked for since the last tick; its flags."""
        ctl = self.controller
        assert ctl is not None
        sup = ctl.supervisor
        events = 0
        if self._reset_request:
            self._reset_request = False
            sup.reset(now)
            events |= EVENT_RESET
        if self._start_request and self.armed:
            self._start_request = False
            ctl.start(now)
            events |= EVENT_START
        limit = self.rig.daemon.duration_s
        if limit is not None and now - self._t0 >= limit and not self.stop_signals:
            self.stop_signals = 1
            self.stop_cause = f"duration {limit:g} s reached"
        cause = self.stop_cause if self.stop_signals else self._stop_request
        if cause and sup.state in (State.PRETENSION, State.ACTIVE, State.HOLD, State.DEGRADED):
            ctl.request_stop(now, cause)
            self.notifier.stopping(f"safe stop: {cause}")
            self._stop_request = ""
            events |= EVENT_STOP
        return events

    def _at_rest(self, state: State) -> bool:
        """Where READY=1 is due: ACTIVE, the SAFE state, or disarmed and waiting."""
        if state in (State.ACTIVE, State.SAFE, State.DEGRADED):
            return True
        return not (self.armed or self._hal_busy or self._start_request)

    def _feed_watchdog(self, now: float, state: State) -> None:
        """WATCHDOG=1 while the loop runs, in every state; the health goes in STATUS=."""
        n = self.notifier
        if n.watchdog_s is not None and now - self._last_wd >= n.watchdog_s / 2:
            self._last_wd = now
            n.watchdog()
        if now - self._last_status >= 1.0:
            self._last_status = now
            s = self.snap
            latch = f", LATCHED: {self.latch.cause}" if self.latch is not None else ""
            bus = "ok" if self.backend is not None and self.backend.healthy() else "NOT HEALTHY"
            n.status(
                f"{state.name}, {'armed' if self.armed else 'disarmed'}{latch}; bus {bus}; "
                f"theta {math.degrees(s.theta_x_rad):+.2f}/{math.degrees(s.theta_y_rad):+.2f} "
                f"deg, T {s.tension_n[0]:.0f}/{s.tension_n[1]:.0f}/{s.tension_n[2]:.0f} N"
            )

    # --- operator commands (client threads of the control socket) ------------------------------
    def handle_command(self, command: str, peer: Peer) -> dict:
        """Carry out *command* for *peer* (:mod:`ppcdm_ctrl.runtime.operator_commands`)."""
        return self.commands.handle(command, peer)

    def loop_now(self) -> float:
        """The loop's clock (controller time)."""
        return time.monotonic()

    def _record(
        self,
        now: float,
        dt: float,
        snap: SensorSnapshot,
        cmd: DriveCommand,
        events: int,
        meta: dict[str, str] | None,
    ) -> None:
        """Hand this tick's row to the recorder and the stream: one tuple of the values already
        in memory (the snapshot is the one the tick read, the command the one it produced),
        built by the tick schema; the first tick under a reloaded config starts a new file
        carrying that config (*meta*). The stream gets a reference to the same tuple."""
        loop, ctl, recorder = self.loop, self.controller, self.recorder
        assert loop is not None and ctl is not None  # the tick runs
        n = loop.ticks  # this tick's index (the loop counts it when it returns)
        if n:
            i = (n - 1) % len(loop._latency_s)
            latency, compute = float(loop._latency_s[i]), float(loop._compute_s[i])
        else:
            latency = compute = math.nan
        row = build_row(now, dt, snap, cmd, ctl.last, n, latency, compute, events)
        if self.stream is not None:
            self.stream.latest = row
        if recorder is None:
            return
        if meta is None:
            recorder.put(row)
        else:
            recorder.put_new_file(row, meta, "tuning")

    def _shutdown(self, server: ControlServer) -> None:
        """Disable the drives (whatever happened), close everything, say why we stopped."""
        assert self.controller is not None and self.loop is not None  # built before the loop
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
        wait_until(lambda: not self._hal_busy, 5.0)  # a disarm in progress finishes first
        clean = False
        try:
            if self.backend is not None and self._configured:
                self.backend.deactivate()
                self.armed = False
                log.info("drives disabled")
            elif self.backend is not None:  # configure() failed: the drives were never touched
                log.info("the HAL was never configured: nothing was sent to the drives")
            clean = True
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
            server.close()
            if clean:  # the drives are off: the next start need not latch an unclean exit
                self.state_dir.mark_clean_exit()

    # --- status -----------------------------------------------------------------------------
    def latch_cause(self) -> str | None:
        """Why the rig is latched, or None (:func:`status_document.latch_cause`)."""
        return latch_cause(self)

    def status_document(self, last_ticks: int | None = None) -> dict:
        """The status document (:mod:`ppcdm_ctrl.runtime.status_document`)."""
        return status_document(self, last_ticks)


def _check_writable(directory: Path, key: str) -> None:
    """Make *directory* and check a file can be created there, or refuse the start."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / f".ppcdm-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise StartRefusedError(f"{key} {directory}: {exc.strerror or exc}") from None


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
    except StartRefusedError as exc:
        log.error("not started: %s", exc)
        daemon.notifier.stopping(f"not started: {exc}")
        return 1
    except Exception as exc:  # the daemon says why it stopped
        log.critical("stopped: %s: %s", type(exc).__name__, exc)
        daemon.notifier.stopping(f"failed: {exc}")
        return 1
