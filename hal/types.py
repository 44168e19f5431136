"""Measurement and command records exchanged between the controller and a HAL backend.

SI units and radians throughout; every channel group carries the time (controller clock, s) of
its newest sample, NaN before the first, so the supervisor can judge its age. The records are
preallocated and filled in place every tick: the hot path allocates nothing.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

NAN = math.nan


class Status(enum.IntEnum):
    """Result of a cyclic read or write: the supervisor decides what follows."""

    OK = 0
    ERROR = 1


@dataclass(slots=True)
class SensorSnapshot:
    """The latest value of every sensor channel the tick needs."""

    swing_t_s: float = NAN  # when the swing-angle sample was taken
    theta_x_rad: float = NAN  # eq. 14 angles relative to the deck
    theta_y_rad: float = NAN
    load_t_s: float = NAN
    tension_n: list[float] = field(default_factory=lambda: [NAN, NAN, NAN])  # cables I..III
    lift_tension_n: float = NAN
    ship_t_s: float = NAN
    roll_rad: float = NAN
    pitch_rad: float = NAN
    roll_rate_rad_s: float = NAN
    pitch_rate_rad_s: float = NAN
    crane_t_s: float = NAN
    hoist_m: float = NAN  # lifting-cable length H
    slew_rad: float = NAN
    luff_rad: float = NAN
    winch_t_s: float = NAN
    drum_angle_rad: list[float] = field(default_factory=lambda: [NAN, NAN, NAN])
    drives_ok: bool = False  # every drive reports operation enabled, no fault
    drive_fault: str = ""  # why not, when known
    # the cable index (0..2) of the drive at fault when it is the only one and the bus itself
    # is fine (its brake holds its drum: a degraded mode can go on with the other two); -1 else
    lost_drive: int = -1
    # a sensor node's own report (EMCY, NMT state) beyond what the data's age and values show:
    # "" when none; hard: tension control is unsafe (FAULT), else the law must wait (HOLD)
    sensor_fault: str = ""
    sensor_fault_hard: bool = False


class DriveMode(enum.IntEnum):
    """CiA 402 cyclic modes the controller uses."""

    VELOCITY = 9  # cyclic synchronous velocity: cable_speed_m_s
    TORQUE = 10  # cyclic synchronous torque: torque_n_m


@dataclass(slots=True)
class DriveCommand:
    """What the tick sends to the three winch drives."""

    enable: bool = False
    mode: DriveMode = DriveMode.VELOCITY
    cable_speed_m_s: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # + pays out
    torque_n_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # + hauls in
