"""The demo's emulated rig, composed beside the daemon (``ppcdm run`` with a ``plant``).

The daemon knows only a :class:`~ppcdm_ctrl.runtime.daemon.BackendProvider`; this module is the
composition root that puts the software rig's CANopen devices on the same python-can
``virtual`` bus (or hands the scenario to the direct backend) and, at the end, says what the
emulated rig's truth measured. The rig daemon without a ``plant`` never imports it.
"""

from __future__ import annotations

import logging

import can

from hal.base import RigInterface
from hal.registry import create_backend
from ppcdm_ctrl.control.supervisor import State, Supervisor
from ppcdm_ctrl.model.params import Rig
from sim_plant.devices.emulated_rig import EmulatedRig
from sim_plant.metrics import compute_metrics
from sim_plant.scenario import load_scenario

log = logging.getLogger("ppcdm")


class DemoPlant:
    """The rig's plant for one daemon run: the emulated devices on the virtual bus."""

    def __init__(self, rig: Rig) -> None:
        if rig.plant is None:
            raise ValueError("the rig config has no 'plant' section")
        self.rig = rig
        self.scenario = load_scenario(rig.plant.scenario)
        self.base_z_m = self.scenario.base_height_m
        self.emulated: EmulatedRig | None = None
        self._plant_bus: can.BusABC | None = None

    def create_backend(self, rig: Rig) -> RigInterface:
        """The configured backend, wired to this plant."""
        b = rig.hal.bus
        if rig.hal.backend != "can":
            return create_backend(rig.hal.backend, rig, scenario=self.scenario)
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

    def close(self, supervisor: Supervisor, t0: float) -> None:
        """Summarise the emulated rig's truth over the ACTIVE span, then stop it."""
        if self.emulated is None:
            return
        try:
            self._summarise(supervisor, t0)
        finally:
            self.emulated.close()
            if self._plant_bus is not None:
                self._plant_bus.shutdown()

    def _summarise(self, sup: Supervisor, t0: float) -> None:
        assert self.emulated is not None  # close() summarises only a plant it started
        rec = self.emulated.record()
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
