"""CANopen constants (CiA 301 / CiA 402) and the scale rig's own profile: node ids, objects,
PDO layouts and scaling.

The controller's CAN backend (``hal.canopen.backend``) takes everything node- and PDO-specific
from the compiled bus file (``hal.canopen.bus_layout``) and only the standard's constants
(COB-ID bases, NMT, controlword and statusword, object indices, modes) from here. The scale
rig's layout below is what ``config/bus/scale_rig.yaml`` describes (a test checks that they
agree); the emulated devices of the software rig (``sim_plant.devices``) use it, and the EDS
files in ``config/bus/eds/`` are generated from it (``python -m hal.canopen.make_eds``; a test
checks that they agree). Values on the bus are integers in the units given here; every scale is
"physical unit per count".

Frames per control cycle (SYNC-driven, CiA 301 synchronous PDOs): SYNC, one RPDO per drive,
one TPDO1 per drive (statusword, torque, velocity), drive position (TPDO2) every
``POSITION_EVERY_N_SYNC``-th SYNC, and one TPDO per sensor node: 11.3 frames per cycle.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

# --- node ids -------------------------------------------------------------------------------
DRIVE_IDS = (1, 2, 3)  # winch drives of cables I, II, III (CiA 402)
INCLINOMETER_ID = 10  # 2-axis swing-angle sensor at the boom tip (CiA 410-style)
LOAD_CELL_ID = 11  # 4-channel load-cell amplifier: cables I..III and the lifting cable
SHIP_MOTION_ID = 12  # roll / pitch and their rates
CRANE_ENCODER_ID = 13  # hoist length, slew, luff
SENSOR_IDS = (INCLINOMETER_ID, LOAD_CELL_ID, SHIP_MOTION_ID, CRANE_ENCODER_ID)
ALL_IDS = (*DRIVE_IDS, *SENSOR_IDS)

# --- COB-IDs (CiA 301 predefined connection set) ---------------------------------------------
SYNC_COB_ID = 0x080
EMCY_BASE = 0x080
TPDO1_BASE = 0x180
RPDO1_BASE = 0x200
TPDO2_BASE = 0x280
RPDO2_BASE = 0x300
SDO_TX_BASE = 0x580
SDO_RX_BASE = 0x600
HEARTBEAT_BASE = 0x700

HEARTBEAT_PERIOD_MS = 100  # producer heartbeat time (0x1017) of every node
HEARTBEAT_TIMEOUT_S = 0.35  # consumer: 3 missed heartbeats -> node lost
POSITION_EVERY_N_SYNC = 10  # transmission type of the drives' TPDO2

# --- the master's heartbeat and the drives' fail-safe (CiA 301 / CiA 402) ----------------------
# The controller produces a heartbeat as node MASTER_NODE_ID; each drive consumes it (0x1016)
# and watches RPDO1 (0x1400 sub 5, event timer = deadline); on a loss it takes the abort
# connection option (0x6007): quick stop, with the quick stop option (0x605A) below.
MASTER_NODE_ID = 0x7F  # not a rig node; the heartbeat goes out on 0x77F
MASTER_HEARTBEAT_PERIOD_MS = 100
# consumer time: 3 periods. One lost or late frame (a busy host delays a thread-based producer
# by tens of ms) must not stop the rig; a dead master is noticed within 0.3 s, when the
# payload has moved a fraction of a swing period (about 2 s on the scale rig)
MASTER_HEARTBEAT_CONSUMER_MS = 3 * MASTER_HEARTBEAT_PERIOD_MS
RPDO_TIMEOUT_PERIODS = 20  # a drive's RPDO1 deadline, in control periods (100 ms at 200 Hz)
HEARTBEAT_CONSUMER = 0x1016  # sub n: node id << 16 | consumer time in ms (UNSIGNED32)
RPDO_EVENT_TIMER_SUB = 5  # 0x1400 sub 5: RPDO deadline monitoring, ms (0: off)
ABORT_CONNECTION_OPTION = 0x6007  # INTEGER16
QUICK_STOP_OPTION = 0x605A  # INTEGER16
QUICK_STOP_DECELERATION = 0x6085  # UNSIGNED32, drum mrad/s per s
# 0x6007 values (CiA 402): 0 no action, 1 fault signal, 2 disable voltage, 3 quick stop
ABORT_NO_ACTION, ABORT_FAULT, ABORT_DISABLE_VOLTAGE, ABORT_QUICK_STOP = 0, 1, 2, 3
# 0x605A values (CiA 402): 0 disable drive function; 1..4 slow down on the slow-down ramp /
# quick-stop ramp / current limit / voltage limit, then SWITCH ON DISABLED; 5..8 the same, then
# stay in QUICK STOP ACTIVE. The rig uses 2: the quick-stop ramp (a known deceleration, 0x6085)
# brings the drum to rest, then SWITCH ON DISABLED applies the holding brake, which keeps the
# cable length without the drive's power stage, and the drive needs the full CiA 402 walk
# (shutdown, switch on, enable) to move again: a restarted controller cannot resume it with
# one stale "enable operation" (QUICK STOP ACTIVE -> OPERATION ENABLED is one transition).
QUICK_STOP_RAMP_THEN_DISABLED = 2
# the EDS default of 0x6085: 1200 rad/s^2 at the drum, 30 m/s^2 of cable at r = 25 mm (the
# controller's own max_cable_accel_m_s2); the master writes the rig's value at configure()
QUICK_STOP_DECEL_MRAD_S2 = 1_200_000
EMCY_HEARTBEAT_ERROR = 0x8130  # life guard / heartbeat error
EMCY_RPDO_TIMEOUT = 0x8250
NMT_STATE_NAMES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational", 0x7F: "pre-operational"}
NMT_OPERATIONAL = 0x05

# --- CiA 402 ----------------------------------------------------------------------------------
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
MODES_OF_OPERATION = 0x6060
MODES_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064  # encoder counts
VELOCITY_ACTUAL = 0x606C  # drum, mrad/s
TARGET_TORQUE = 0x6071  # per mille of rated torque
TORQUE_ACTUAL = 0x6077  # per mille of rated torque
RATED_TORQUE = 0x6076  # mN m
TARGET_VELOCITY = 0x60FF  # drum, mrad/s
ERROR_CODE = 0x603F
MODE_CSV = 9  # cyclic synchronous velocity
MODE_CST = 10  # cyclic synchronous torque

CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_DISABLE_VOLTAGE = 0x0000
CW_FAULT_RESET = 0x0080

# statusword masks (CiA 402 state decoding)
SW_MASK = 0x006F
SW_NOT_READY = 0x0000
SW_SWITCH_ON_DISABLED = 0x0040
SW_READY_TO_SWITCH_ON = 0x0021
SW_SWITCHED_ON = 0x0023
SW_OPERATION_ENABLED = 0x0027
SW_QUICK_STOP_ACTIVE = 0x0007
SW_FAULT_MASK = 0x004F
SW_FAULT = 0x0008

RATED_TORQUE_MNM = 9000  # the rig's drive: 9 N m at the drum
TORQUE_SCALE_N_M = RATED_TORQUE_MNM / 1000.0 / 1000.0  # N m per count (per mille)
VELOCITY_SCALE_RAD_S = 1e-3  # rad/s per count
ENCODER_COUNTS_PER_REV = 4096

# --- sensor objects (manufacturer-specific area, CiA 410-style for the inclinometer) ---------
SLOPE_LONG = 0x6010  # inclinometer: theta_x, millidegrees (INTEGER32)
SLOPE_LAT = 0x6020  # inclinometer: theta_y, millidegrees (INTEGER32)
LOAD_VALUES = 0x6100  # load cells: sub 1..4, 0.05 N (INTEGER16)
SHIP_VALUES = 0x6200  # ship motion: sub 1..4 roll, pitch (0.01 deg), rates (0.01 deg/s)
CRANE_VALUES = 0x6300  # crane: sub 1 hoist (0.1 mm, INTEGER32), 2 slew, 3 luff (0.01 deg)

ANGLE_SCALE_DEG = 1e-3
LOAD_SCALE_N = 0.05
SHIP_SCALE_DEG = 0.01
HOIST_SCALE_M = 1e-4
CRANE_ANGLE_SCALE_DEG = 0.01


@dataclass(frozen=True)
class PdoLayout:
    """One PDO: its COB-ID, the mapped objects (index, subindex, bits) and the struct format."""

    name: str
    cob_id: int
    objects: tuple[tuple[int, int, int], ...]
    fmt: str  # little-endian struct format of the whole payload

    @property
    def codec(self) -> struct.Struct:
        return struct.Struct(self.fmt)

    @property
    def length(self) -> int:
        return struct.calcsize(self.fmt)

    def mapping_entries(self) -> list[int]:
        """The 32-bit mapping entries (index << 16 | sub << 8 | bits) of 0x16xx / 0x1Axx."""
        return [(i << 16) | (s << 8) | b for i, s, b in self.objects]


def drive_rpdo1(node_id: int) -> PdoLayout:
    """Controlword, target torque (per mille), target velocity (mrad/s)."""
    return PdoLayout(
        "rpdo1",
        RPDO1_BASE + node_id,
        ((CONTROLWORD, 0, 16), (TARGET_TORQUE, 0, 16), (TARGET_VELOCITY, 0, 32)),
        "<Hhi",
    )


def drive_rpdo2(node_id: int) -> PdoLayout:
    """Modes of operation (sent on change, event-driven)."""
    return PdoLayout("rpdo2", RPDO2_BASE + node_id, ((MODES_OF_OPERATION, 0, 8),), "<b")


def drive_tpdo1(node_id: int) -> PdoLayout:
    """Statusword, torque actual (per mille), velocity actual (mrad/s); synchronous."""
    return PdoLayout(
        "tpdo1",
        TPDO1_BASE + node_id,
        ((STATUSWORD, 0, 16), (TORQUE_ACTUAL, 0, 16), (VELOCITY_ACTUAL, 0, 32)),
        "<Hhi",
    )


def drive_tpdo2(node_id: int) -> PdoLayout:
    """Position actual (counts); every POSITION_EVERY_N_SYNC-th SYNC."""
    return PdoLayout("tpdo2", TPDO2_BASE + node_id, ((POSITION_ACTUAL, 0, 32),), "<i")


INCLINOMETER_TPDO = PdoLayout(
    "tpdo1",
    TPDO1_BASE + INCLINOMETER_ID,
    ((SLOPE_LONG, 0, 32), (SLOPE_LAT, 0, 32)),
    "<ii",
)
LOAD_CELL_TPDO = PdoLayout(
    "tpdo1",
    TPDO1_BASE + LOAD_CELL_ID,
    tuple((LOAD_VALUES, s, 16) for s in (1, 2, 3, 4)),
    "<hhhh",
)
SHIP_MOTION_TPDO = PdoLayout(
    "tpdo1",
    TPDO1_BASE + SHIP_MOTION_ID,
    tuple((SHIP_VALUES, s, 16) for s in (1, 2, 3, 4)),
    "<hhhh",
)
CRANE_ENCODER_TPDO = PdoLayout(
    "tpdo1",
    TPDO1_BASE + CRANE_ENCODER_ID,
    ((CRANE_VALUES, 1, 32), (CRANE_VALUES, 2, 16), (CRANE_VALUES, 3, 16)),
    "<ihh",
)
SENSOR_TPDOS = {
    INCLINOMETER_ID: INCLINOMETER_TPDO,
    LOAD_CELL_ID: LOAD_CELL_TPDO,
    SHIP_MOTION_ID: SHIP_MOTION_TPDO,
    CRANE_ENCODER_ID: CRANE_ENCODER_TPDO,
}

DEVICE_TYPE = {  # 0x1000: profile number in the low word
    "drive": 0x00020192,  # CiA 402, servo
    "inclinometer": 0x0002019A,  # CiA 410
    "load_cell": 0x00000194,  # CiA 404 (measuring devices)
    "ship_motion": 0x00000194,
    "crane_encoder": 0x00000196,  # CiA 406 (encoders)
}


def heartbeat_consumer_entry(node_id: int, time_ms: int) -> int:
    """A 0x1016 entry: consume node *node_id*'s heartbeat with a timeout of *time_ms*."""
    if not (1 <= node_id <= 127 and 0 <= time_ms <= 0xFFFF):
        raise ValueError(f"heartbeat consumer: node {node_id} (1..127), {time_ms} ms (0..65535)")
    return (node_id << 16) | time_ms


def saturate_i16(x: float) -> int:
    """Round to the nearest INTEGER16, saturating instead of wrapping (non-finite: 0)."""
    if x != x or x in (float("inf"), float("-inf")):
        return 0
    v = round(x)
    return -32768 if v < -32768 else (32767 if v > 32767 else v)


def saturate_i32(x: float) -> int:
    """Round to the nearest INTEGER32, saturating instead of wrapping (non-finite: 0)."""
    if x != x or x in (float("inf"), float("-inf")):
        return 0
    v = round(x)
    return -(2**31) if v < -(2**31) else (2**31 - 1 if v > 2**31 - 1 else v)


def saturator(code: str) -> Callable[[float], int | float]:
    """Rounding to the ``struct`` type *code* of a mapped object, saturating instead of
    wrapping (a non-finite value: 0); REAL32/64 (``f``, ``d``) pass through."""
    if code == "h":
        return saturate_i16
    if code == "i":
        return saturate_i32
    if code in "fd":
        return lambda x: x if math.isfinite(x) else 0.0
    bits = 8 * struct.calcsize("<" + code)
    lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if code.islower() else (0, 2**bits - 1)

    def saturate(x: float) -> int:
        if not math.isfinite(x):
            return 0
        v = round(x)
        return lo if v < lo else (hi if v > hi else v)

    return saturate


def cia402_state(statusword: int) -> str:
    """The CiA 402 state name a statusword encodes."""
    if statusword & SW_FAULT_MASK == SW_FAULT:
        return "FAULT"
    if statusword & SW_FAULT_MASK == 0x000F:
        return "FAULT REACTION ACTIVE"
    s = statusword & SW_MASK
    return {
        SW_OPERATION_ENABLED: "OPERATION ENABLED",
        SW_SWITCHED_ON: "SWITCHED ON",
        SW_READY_TO_SWITCH_ON: "READY TO SWITCH ON",
        SW_QUICK_STOP_ACTIVE: "QUICK STOP ACTIVE",
    }.get(s, "SWITCH ON DISABLED" if statusword & 0x4F == SW_SWITCH_ON_DISABLED else "NOT READY")
