"""The demo's emulated rig, composed beside the daemon (``ppcdm run`` with a ``plant``).

The daemon knows only a :class:`~ppcdm_ctrl.runtime.daemon.BackendProvider`; this module is the
composition root that puts the software rig's CANopen devices on the configured bus and, at the
end, says what the emulated rig's truth measured:

* ``hal.bus.interface: udp_multicast`` (the demo): the rig runs in a child process, ``ppcdm
  plant --clocking sync-wall --until-stdin-closes``, on python-can's CAN-over-UDP bus on the
  config's interface-local group and a port of its own (``hal.bus.port: 0``: a free one picked
  for this run, so parallel runs do not hear each other). Its physics then has a Python
  interpreter (and a GIL) of its own, so the control loop's threads never queue behind it. It
  starts at the normal scheduling policy and takes the daemon's real-time priority once its
  nodes are up. It stops when we close its standard input (or when we die); it leaves its truth
  in a file that :meth:`DemoPlant.close` reads.
* ``virtual``: the rig on python-can's in-process bus in this process (one process, as the HIL
  tests do).
* ``socketcan``: the plant runs elsewhere (``ppcdm plant``); nothing is started here.

The rig daemon without a ``plant`` never imports this module.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can
import numpy as np
import yaml

from hal.base import RigInterface
from hal.canopen.bus_open import open_bus
from hal.errors import HalConfigurationError
from hal.registry import create_backend
from ppcdm_ctrl.control.supervisor import State, Supervisor
from ppcdm_ctrl.model.params import Rig
from sim_plant.devices.emulated_rig import EmulatedRig, rig_bus_layout
from sim_plant.metrics import compute_metrics
from sim_plant.scenario import load_scenario

log = logging.getLogger("ppcdm")

#: the child's start-up: imports, and the first run's numba compilation (10-20 s, cached after)
PLANT_START_TIMEOUT_S = 120.0
#: the child's stop: it saves its truth (a few MB) and exits
PLANT_STOP_TIMEOUT_S = 15.0
HEARTBEAT_BASE = 0x700


def realtime_priority() -> int | None:
    """This process's SCHED_FIFO / SCHED_RR priority (the daemon's real-time set-up), or None."""
    if os.sched_getscheduler(0) not in (os.SCHED_FIFO, os.SCHED_RR):
        return None
    return os.sched_getparam(0).sched_priority


def free_udp_port() -> int:
    """A UDP port nobody on this host has bound now (the kernel's pick; nothing is sent)."""
    with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as s:
        s.bind(("::", 0))
        return s.getsockname()[1]


class PlantProcess:
    """``ppcdm plant`` as a child process on a udp_multicast group and port, with its truth
    saved to a temporary directory that :meth:`stop` reads and removes."""

    def __init__(self, rig: Rig, group: str, port: int) -> None:
        if rig.plant is None:
            raise ValueError("the rig config has no 'plant' section")
        self.group = group
        self.port = port
        # the nodes of the rig's bus file, which the child emulates and we wait for
        self.node_ids = rig_bus_layout(rig).node_ids
        self._dir = Path(tempfile.mkdtemp(prefix="ppcdm-plant-"))
        self.record_path = self._dir / "truth.npy"
        config = self._dir / "rig.yaml"
        data = rig.model_dump(mode="json")
        if rig.hal.bus_file is not None:  # the copy lives elsewhere: name the bus file absolute
            data["hal"]["bus_file"] = str(Path(rig.hal.bus_file).resolve())
        config.write_text(yaml.safe_dump(data, sort_keys=False))
        cmd = [
            sys.executable,
            "-m",
            "ppcdm_ctrl.cli",
            "plant",
            "--config",
            str(config),
            "--scenario",
            rig.plant.scenario,
            "--bus",
            f"udp_multicast:[{group}]:{port}",
            "--clocking",
            "sync-wall",
            "--rate",
            repr(rig.controller.rate_hz),
            "--record",
            str(self.record_path),
            "--until-stdin-closes",
        ]
        rt = realtime_priority()
        if rt is not None:
            cmd += ["--realtime-priority", str(rt)]
        # its own session: a Ctrl-C at the terminal stops the daemon (which ramps down safely),
        # not the plant under it; our stdin pipe is its lifeline (closed when we exit or die)
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, start_new_session=True)
        if rt is not None:
            # it inherits our SCHED_FIFO: its start-up (imports, loading the physics' compiled
            # code, seconds of CPU) is no real-time work and would starve the machine's other
            # real-time tasks, so it starts at the normal policy and takes ours once up
            with contextlib.suppress(ProcessLookupError):
                os.sched_setscheduler(self.proc.pid, os.SCHED_OTHER, os.sched_param(0))

    def wait_up(self, bus: can.BusABC, timeout_s: float = PLANT_START_TIMEOUT_S) -> float:
        """Wait until every node has sent a heartbeat on *bus*; the seconds it took.

        :raises HalConfigurationError: the child exited first, or the time ran out.
        """
        t0 = time.monotonic()
        missing = set(self.node_ids)
        while missing:
            if self.proc.poll() is not None:
                raise HalConfigurationError(
                    f"the emulated rig (ppcdm plant, pid {self.proc.pid}) exited with status "
                    f"{self.proc.returncode} before its nodes were up (its message is above)"
                )
            if time.monotonic() - t0 > timeout_s:
                raise HalConfigurationError(
                    f"the emulated rig (ppcdm plant, pid {self.proc.pid}) did not bring up nodes "
                    f"{sorted(missing)} within {timeout_s:g} s"
                )
            msg = bus.recv(0.1)
            if msg is not None:
                missing.discard(msg.arbitration_id - HEARTBEAT_BASE)
        return time.monotonic() - t0

    def stop(self, timeout_s: float = PLANT_STOP_TIMEOUT_S) -> np.ndarray | None:
        """Stop the child (stdin closed; SIGTERM, then SIGKILL, if it does not exit), reap it,
        and return its truth (None when it left none); the temporary directory is removed."""
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("the emulated rig (pid %d) did not stop: terminating", self.proc.pid)
                self.proc.terminate()
                try:
                    self.proc.wait(5.0)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
            if self.proc.returncode != 0:
                log.warning("the emulated rig exited with status %d", self.proc.returncode)
            if not self.record_path.exists():
                return None
            return np.load(self.record_path)
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)


class DemoPlant:
    """The rig's plant for one daemon run: the emulated devices, in a child process on a
    udp_multicast bus or in this process on the virtual bus."""

    def __init__(self, rig: Rig) -> None:
        if rig.plant is None:
            raise ValueError("the rig config has no 'plant' section")
        self.rig = rig
        self.scenario = load_scenario(rig.plant.scenario)
        self.base_z_m = self.scenario.base_height_m
        self.emulated: EmulatedRig | None = None
        self.child: PlantProcess | None = None
        self._plant_bus: can.BusABC | None = None
        self._bus: can.BusABC | None = None

    def create_backend(self, rig: Rig) -> RigInterface:
        """The configured backend, wired to this plant."""
        b = rig.hal.bus
        if rig.hal.backend != "can":
            return create_backend(rig.hal.backend, rig, scenario=self.scenario)
        if b.interface == "udp_multicast":
            return self._child_backend(rig)
        if b.interface != "virtual":  # the plant runs in another process (``ppcdm plant``)
            return create_backend(rig.hal.backend, rig)
        self._plant_bus = can.Bus(interface="virtual", channel=b.channel)
        period = 1.0 / rig.controller.rate_hz
        # the physics advances by the wall time between the SYNCs the controller sends: in step
        # with the real-time loop, and immune to this process's scheduling of a physics thread
        self.emulated = EmulatedRig(
            self._plant_bus, rig, self.scenario, period, clocking="sync-wall"
        )
        log.info("emulated rig on virtual:%s, scenario %s", b.channel, self.scenario.name)
        # the controller's side sees its own frames too, so the CAN log has both directions
        bus = can.Bus(interface="virtual", channel=b.channel, receive_own_messages=True)
        return create_backend(rig.hal.backend, rig, bus=bus)

    def _child_backend(self, rig: Rig) -> RigInterface:
        b = rig.hal.bus
        port = b.port or free_udp_port()
        # our end first, so that no frame of the child's is sent before we listen
        self._bus = open_bus(b.interface, b.channel, b.bitrate, port, b.options)
        self.child = PlantProcess(rig, b.channel, port)
        took = self.child.wait_up(self._bus)
        log.info(
            "emulated rig in process %d on udp_multicast:[%s]:%d, scenario %s (up in %.1f s)",
            self.child.proc.pid,
            b.channel,
            port,
            self.scenario.name,
            took,
        )
        return create_backend(rig.hal.backend, rig, bus=self._bus)

    def close(self, supervisor: Supervisor, t0: float) -> None:
        """Summarise the emulated rig's truth over the ACTIVE span, then stop it (the child:
        stopped and reaped first, its truth read from its file)."""
        if self.child is not None:
            try:
                rec = self.child.stop()
            finally:
                if self._bus is not None:
                    self._bus.shutdown()
            if rec is not None:
                self._summarise(rec, supervisor, t0)
            return
        if self.emulated is None:
            return
        try:
            self._summarise(self.emulated.record(), supervisor, t0)
        finally:
            self.emulated.close()
            if self._plant_bus is not None:
                self._plant_bus.shutdown()

    def _summarise(self, rec: np.ndarray, sup: Supervisor, t0: float) -> None:
        active = [t.t_s - t0 for t in sup.transitions if t.target == State.ACTIVE]
        left = [t.t_s - t0 for t in sup.transitions if t.source == State.ACTIVE]
        if active:  # plant time runs with the SYNCs, so it matches the loop's time from t0
            t_from, t_to = active[0], left[0] if left else rec[-1, 0]
            rec = rec[(rec[:, 0] >= t_from) & (rec[:, 0] <= t_to)]
        if len(rec) < 2:
            return
        m = compute_metrics(rec, self.rig.weight_n, True)
        log.info(
            "emulated rig while ACTIVE, %.1f s: theta_x [%.2f, %.2f] deg, "
            "theta_y [%.2f, %.2f] deg, "
            "swing space %.2f cm^2, cable tensions [%.1f, %.1f] N, lifting cable [%.1f, %.1f] N",
            m["duration_s"],
            *m["theta_x_range_deg"],
            *m["theta_y_range_deg"],
            m["swing_space_cm2"],
            m["cable_tension_min_n"],
            m["cable_tension_max_n"],
            *m["lift_tension_range_n"],
        )
