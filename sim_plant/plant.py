"""The software rig assembled: world kinematics, payload + cables + winches, sensors, one step.

``Plant.step(command)`` advances the physics by one fixed step with the drive commands held
(motor torques in ``drive_mode="torque"``, cable pay-out speeds for the drives' own speed loops in
``drive_mode="velocity"``, as CiA 402 cyclic synchronous torque / velocity modes do);
``Plant.truth()`` gives the true observables (for recording and metrics), and ``Plant.sensors``
what the rig's sensors report. Deterministic for a given scenario seed.
"""

from __future__ import annotations

import math

import numpy as np

from ppcdm_ctrl.model.geometry import ArmGeometry
from ppcdm_ctrl.model.params import Rig
from sim_plant.cables import CableWinchModel
from sim_plant.crane import JointTrajectory
from sim_plant.kinematics import KinematicChunk, Kinematics
from sim_plant.observe import TRUTH_COLUMNS, TRUTH_INDEX, observe, step_and_observe
from sim_plant.payload import (
    DRIVE_TORQUE,
    DRIVE_VELOCITY,
    PP_DRIVE_MODE,
    payload_vector,
)
from sim_plant.scenario import Scenario
from sim_plant.sensors import SampledSensor
from sim_plant.ship_factory import build_ship, build_translation

CHUNK_STEPS = 1000  # kinematics evaluated ahead per chunk (~12 ms each)
REALTIME_CHUNK_STEPS = 250  # smaller chunks for a plant paced by the wall clock (~3 ms each)


class PlantError(Exception):
    """The plant cannot run this scenario (e.g. a crane move takes H out of range)."""


class Plant:
    """The scale-model rig in software."""

    def __init__(
        self,
        rig: Rig,
        scenario: Scenario,
        cables_attached: bool = True,
        drive_mode: str = "torque",
        chunk_steps: int = CHUNK_STEPS,
    ) -> None:
        if drive_mode not in ("torque", "velocity"):
            raise ValueError(f"drive_mode must be 'torque' or 'velocity', not {drive_mode!r}")
        self.drive_mode = drive_mode
        self.chunk_steps = chunk_steps
        self.rig = rig
        self.scenario = scenario
        self.dt = scenario.physics_dt_s
        self.attached = cables_attached
        c = rig.crane
        self.geometry = ArmGeometry.from_params(c)
        cm = scenario.crane_motion
        hoist = JointTrajectory.from_moves(rig.payload.hoist_length_m, cm.hoist)
        slew = JointTrajectory.from_moves(c.slew_rad, cm.slew, math.pi / 180)
        luff = JointTrajectory.from_moves(c.luff_rad, cm.luff, math.pi / 180)
        h_min, _ = hoist.extremes()
        if h_min < 0.1:
            raise PlantError(f"crane_motion.hoist takes H down to {h_min:.3f} m (minimum 0.1 m)")
        self.base = (0.0, 0.0, scenario.base_height_m)
        ship = build_ship(scenario.ship, scenario.seed)
        self.kinematics = Kinematics(
            ship,
            self.geometry,
            scenario.base_height_m,
            hoist,
            slew,
            luff,
            scenario.push,
            build_translation(scenario.ship, ship),
        )
        self.cable = CableWinchModel.from_params(rig.cable, rig.winch)
        self.cable_params = self.cable.vector()
        lift = rig.payload.lift_cable
        self.payload_params = payload_vector(
            rig.payload.mass_kg,
            rig.gravity_m_s2,
            rig.payload.air_damping_n_s_m,
            cables_attached,
            drive_mode=DRIVE_VELOCITY if drive_mode == "velocity" else DRIVE_TORQUE,
            lift_elastic=lift.model == "elastic",
            lift_ea_n=lift.axial_stiffness_n,
            lift_damping_n_s_m=lift.damping_n_s_m,
        )
        self.step_index = 0
        self._chunk: KinematicChunk = self.kinematics.chunk(0.0, chunk_steps, self.dt)
        self._chunk_start = 0
        self.command = np.zeros(3)
        self.state = self._initial_state()
        seeds = np.random.SeedSequence([scenario.seed, 0x5EED]).spawn(5)

        def clock() -> float:
            return self.step_index * self.dt

        s = rig.sensors
        faults = scenario.faults
        errs = scenario.sensor_errors
        self.sensors = {
            "swing_angle": SampledSensor(
                "swing_angle", 2, s.swing_angle, _rng(seeds[0]), faults, clock, errs
            ),
            "load_cell": SampledSensor(
                "load_cell", 4, s.load_cell, _rng(seeds[1]), faults, clock, errs
            ),
            "ship_motion": SampledSensor(
                "ship_motion", 4, s.ship_motion, _rng(seeds[2]), faults, clock, errs
            ),
            "crane_encoder": SampledSensor(
                "crane_encoder", 3, s.crane_encoder, _rng(seeds[3]), faults, clock, errs
            ),
            "winch_encoder": SampledSensor(
                "winch_encoder",
                3,
                s.crane_encoder.model_copy(
                    update={
                        "rate_hz": s.winch_encoder_rate_hz,
                        "resolution": 2 * math.pi / rig.winch.encoder_counts_per_rev,
                        "noise_std": 0.0,
                        "delay_s": 0.0,
                    }
                ),
                _rng(seeds[4]),
                faults,
                clock,
                errs,
            ),
        }
        self._sensor_list = list(self.sensors.values())
        self._next_sensor_s = 0.0
        # compile (or load) the physics kernels now, not on the first step: a first SYNC that
        # waits seconds for numba would stall a device emulator
        step_and_observe(
            self._chunk.rows,
            self._chunk.out_rows,
            0,
            self.state.copy(),
            self.command,
            self.payload_params,
            self.cable_params,
            self.dt,
            self.dt,
            self.base[2],
        )
        self._truth = self._observe()
        self._offer_sensors()

    def set_drive(self, i: int, mode: str, command: float) -> None:
        """Mode ('torque', 'velocity' or 'brake') and command of drive *i* (0..2).

        A brake is the drive's speed loop holding the drum still.
        """
        if mode == "torque":
            self.payload_params[PP_DRIVE_MODE + i] = DRIVE_TORQUE
            self.command[i] = command
        elif mode in ("velocity", "brake"):
            self.payload_params[PP_DRIVE_MODE + i] = DRIVE_VELOCITY
            self.command[i] = command if mode == "velocity" else 0.0
        else:
            raise ValueError(f"unknown drive mode {mode!r}")

    @property
    def t(self) -> float:
        return self.step_index * self.dt

    def _initial_state(self) -> np.ndarray:
        out = self._chunk.out_rows[0]
        Q = out[0:9].reshape(3, 3)
        Qd = out[9:18].reshape(3, 3)
        H = out[22]
        ini = self.scenario.initial
        tx, ty = math.radians(ini.theta_x_deg), math.radians(ini.theta_y_deg)
        u = np.array([math.sin(tx), math.cos(tx) * math.sin(ty), -math.cos(tx) * math.cos(ty)])
        lift = self.rig.payload.lift_cable
        if lift.model == "elastic":  # start on the static stretch, not slack and dropping
            H = H * (1.0 + self.rig.weight_n / lift.axial_stiffness_n)
        s_ship = out[25:28] + H * u
        x = Q @ s_ship + out[40:43]
        v = Qd @ s_ship + Q @ out[37:40] + out[43:46]
        row = self._chunk.rows[0]
        lengths = [float(np.linalg.norm(row[12 + 3 * i : 15 + 3 * i] - x)) for i in range(3)]
        t0 = self.rig.cable.initial_tension_n
        free = [self.cable.free_length_for(L, t0) for L in lengths]
        c = self.cable
        gain = c.mass_eq_kg * c.velocity_bandwidth_rad_s * c.velocity_integral_rad_s
        integral = -t0 / gain if gain > 0 else 0.0  # the speed loop starts holding t0
        return np.array([*x, *v, *free, 0.0, 0.0, 0.0, integral, integral, integral])

    def _advance_chunk(self) -> None:
        self._chunk_start = self.step_index
        self._chunk = self.kinematics.chunk(self.t, self.chunk_steps, self.dt)

    def step(self, command: tuple[float, float, float] | np.ndarray | None = None) -> None:
        """Advance by one physics step; *command* is held until changed.

        Torque mode: motor torques, N m, positive hauls in. Velocity mode: cable pay-out speeds,
        m/s, positive pays out.
        """
        if command is not None:
            self.command[:] = command
        k = self.step_index - self._chunk_start
        if k >= self.chunk_steps:
            self._advance_chunk()
            k = 0
        self.state, self._truth = step_and_observe(
            self._chunk.rows,
            self._chunk.out_rows,
            k,
            self.state,
            self.command,
            self.payload_params,
            self.cable_params,
            self.dt,
            (self.step_index + 1) * self.dt,
            self.base[2],
        )
        self.step_index += 1
        self._offer_sensors()

    def truth(self) -> np.ndarray:
        """True observables now, in TRUTH_COLUMNS order (SI units, radians). Do not modify."""
        return self._truth

    def _observe(self) -> np.ndarray:
        k = self.step_index - self._chunk_start
        return observe(
            self.t,
            self._chunk.rows[2 * k],
            self._chunk.out_rows[k],
            self.state,
            self.command,
            self.payload_params,
            self.cable_params,
            self.base[2],
        )

    def _offer_sensors(self) -> None:
        t = self.t
        if t + 1e-9 < self._next_sensor_s:  # most steps: no sensor has anything to do
            return
        sn = self._sensor_list
        tr = self._truth.tolist()
        deg = 180.0 / math.pi
        r = self.cable.drum_radius_m
        values = (
            (tr[5] * deg, tr[6] * deg),
            (tr[18], tr[19], tr[20], tr[21]),
            (tr[1] * deg, tr[2] * deg, tr[3] * deg, tr[4] * deg),
            (tr[22], tr[23] * deg, tr[24] * deg),
            (tr[25] / r, tr[26] / r, tr[27] / r),
        )
        nxt = math.inf
        for sensor, v in zip(sn, values, strict=True):
            if sensor.due(t):
                sensor.offer(t, v)
            e = sensor.next_event_s
            if e < nxt:
                nxt = e
        self._next_sensor_s = nxt


__all__ = ["TRUTH_COLUMNS", "TRUTH_INDEX", "Plant", "PlantError"]


def _rng(seed: np.random.SeedSequence) -> np.random.Generator:
    return np.random.default_rng(seed)
