"""The direct HAL backend: the controller talks to the software rig in-process, no bus.

On each ``read(now)`` the plant is stepped up to the controller's time with the last command
held (zero-order hold), so a simulated clock drives plant and controller together, as fast as
the machine allows. Every physics step's truth is recorded for the metrics.
"""

from __future__ import annotations

import math

import numpy as np

from hal.base import RigInterface
from hal.types import DriveCommand, DriveMode, SensorSnapshot, Status
from ppcdm_ctrl.model.params import Rig
from sim_plant.observe import TruthRecord
from sim_plant.payload import DRIVE_TORQUE, DRIVE_VELOCITY, PP_DRIVE_MODE
from sim_plant.plant import Plant
from sim_plant.scenario import Scenario

DEG = math.pi / 180.0


class DirectPlantBackend(RigInterface):
    """Plant in the same process; sensors read from the plant's sensor models."""

    def __init__(self, rig: Rig, scenario: Scenario, record: bool = True) -> None:
        super().__init__()
        self.plant = Plant(rig, scenario, cables_attached=True, drive_mode="velocity")
        self.dt = scenario.physics_dt_s
        self._record = TruthRecord(scenario.duration_s, self.dt) if record else None
        self._append()
        self._enabled = False
        self._velocity = np.zeros(3)
        self._torque = np.zeros(3)
        self._mode = DriveMode.VELOCITY
        self.drives_ok = True
        self.drive_fault = ""
        self.lost_drive = -1  # a drive made to fault (lose_drive): its brake holds the drum

    @classmethod
    def from_rig(cls, rig: Rig, scenario: Scenario, record: bool = True) -> DirectPlantBackend:
        """The registry's factory."""
        return cls(rig, scenario, record=record)

    def lose_drive(self, i: int, why: str) -> None:
        """Drive *i* (0..2) faults for the rest of the run, as a CiA 402 drive in FAULT does:
        its brake holds the drum whatever is commanded, and the snapshot reports it."""
        if not 0 <= i < 3:
            raise ValueError(f"lose_drive: drive index {i!r} is not allowed: use 0, 1 or 2")
        self.lost_drive = i
        self.drives_ok = False
        self.drive_fault = why

    # --- physics ----------------------------------------------------------------------------
    def _append(self) -> None:
        if self._record is not None:
            self._record.append(self.plant.truth())

    def record(self) -> np.ndarray:
        """The truth of every physics step so far (rows in TRUTH_COLUMNS order)."""
        if self._record is None:
            raise RuntimeError("this backend was built with record=False")
        return self._record.view()

    def advance_to(self, t_s: float) -> None:
        """Step the physics until plant time reaches *t_s* (within half a step)."""
        plant = self.plant
        half = 0.5 * self.dt
        while plant.t < t_s - half:
            plant.step()
            self._append()

    # --- HAL --------------------------------------------------------------------------------
    def _read_internal(self, now_s: float, snap: SensorSnapshot) -> Status:
        self.advance_to(now_s)
        s = self.plant.sensors
        r = s["swing_angle"].latest()
        if r is not None:
            snap.swing_t_s = r.t_sample_s
            snap.theta_x_rad = r.values[0] * DEG
            snap.theta_y_rad = r.values[1] * DEG
        r = s["load_cell"].latest()
        if r is not None:
            snap.load_t_s = r.t_sample_s
            v = r.values
            snap.tension_n[0], snap.tension_n[1], snap.tension_n[2] = v[0], v[1], v[2]
            snap.lift_tension_n = v[3]
        r = s["ship_motion"].latest()
        if r is not None:
            snap.ship_t_s = r.t_sample_s
            v = r.values
            snap.roll_rad, snap.pitch_rad = v[0] * DEG, v[1] * DEG
            snap.roll_rate_rad_s, snap.pitch_rate_rad_s = v[2] * DEG, v[3] * DEG
        r = s["crane_encoder"].latest()
        if r is not None:
            snap.crane_t_s = r.t_sample_s
            v = r.values
            snap.hoist_m, snap.slew_rad, snap.luff_rad = v[0], v[1] * DEG, v[2] * DEG
        r = s["winch_encoder"].latest()
        if r is not None:
            snap.winch_t_s = r.t_sample_s
            d = snap.drum_angle_rad
            d[0], d[1], d[2] = r.values
        snap.drives_ok = self.drives_ok
        snap.drive_fault = self.drive_fault
        snap.lost_drive = self.lost_drive
        return Status.OK

    def _write_internal(self, now_s: float, command: DriveCommand) -> Status:
        plant = self.plant
        if not command.enable:
            # disabled drive: the brake holds the drum (speed loop at zero)
            plant.payload_params[PP_DRIVE_MODE : PP_DRIVE_MODE + 3] = DRIVE_VELOCITY
            plant.command[:] = 0.0
        elif command.mode == DriveMode.TORQUE:
            plant.payload_params[PP_DRIVE_MODE : PP_DRIVE_MODE + 3] = DRIVE_TORQUE
            plant.command[:] = command.torque_n_m
        else:
            plant.payload_params[PP_DRIVE_MODE : PP_DRIVE_MODE + 3] = DRIVE_VELOCITY
            plant.command[:] = command.cable_speed_m_s
        if self.lost_drive >= 0:  # the faulted drive ignores its command: brake
            plant.set_drive(self.lost_drive, "brake", 0.0)
        return Status.OK
