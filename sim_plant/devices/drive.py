"""An emulated CiA 402 winch drive on the rig's bus, driving one of the plant's winches.

Which objects carry the drive's signals, and in what units, is the bus file's (its
``NodeLayout``): the drive counts as the bus file's scaling says, e.g. velocity in rpm at the
motor behind a gearbox, torque in per mille of the motor's rated torque (the drive's own 0x6076
where the file reads it ``from_device``, else the file's number), position in encoder counts of
the motor. Below, "per mille", "mrad/s" and "counts" stand for whatever the bus file says.

The controlword walks the CiA 402 state machine (shutdown, switch on, enable operation, disable
voltage, quick stop, fault reset on the rising edge of bit 7); the statusword reports the state
with the profile's bits (plus voltage enabled, bit 4, and remote, bit 9). Modes of operation 9
(CSV) and 10 (CST) come from RPDO2 or SDO; others are refused (SDO abort 0x06090030, RPDO
counted as rejected). In OPERATION ENABLED the drive applies, per SYNC (RPDO1 is synchronous):

* CST: target torque, per mille of the rated torque (0x6076, mN m) -> ``plant.set_drive(i,
  'torque', N m)``, positive hauls in;
* CSV: target velocity, drum mrad/s -> cable m/s = omega * r -> ``plant.set_drive(i,
  'velocity', m/s)``, positive pays out;

in QUICK STOP ACTIVE the quick-stop ramp (0x6085, drum mrad/s per s) takes the cable speed the
drive had on entering it down to zero (``set_drive(i, 'velocity', v)``, updated by
:meth:`DriveNode.update_quick_stop` as the physics advances), then, as the quick stop option
(0x605A) says, SWITCH ON DISABLED (2; 0: at once) or QUICK STOP ACTIVE at rest (6); and in any
other state the brake holds (``set_drive(i, 'brake', 0)``). A lost master heartbeat or a
missed RPDO deadline (:class:`~sim_plant.devices.node.DeviceNode`) takes the abort connection
option (0x6007: 0 nothing, 1 FAULT, 2 disable voltage, 3 quick stop). TPDO1 reports the
statusword, the torque the drive gives (the torque command, or its speed loop's torque, clipped
to the torque limit; per mille) and the drum velocity (mrad/s); TPDO2 the drum encoder
(``plant.sensors['winch_encoder']``, counts of ``ENCODER_COUNTS_PER_REV``). Leaving NMT
OPERATIONAL disables the drive (SWITCH ON DISABLED, brake). An emergency puts it in FAULT (brake,
0x603F = the code) until the cause is gone and a fault reset arrives; then EMCY "no error".
"""

from __future__ import annotations

import math
import threading
import time

from canopen.objectdictionary import ObjectDictionary, ODVariable
from canopen.sdo import SdoAbortedError

from hal.canopen import profile as p
from hal.canopen.bus_layout import NodeLayout, load_od
from sim_plant.cables import velocity_loop_torque
from sim_plant.devices.node import (
    ABORT_VALUE_RANGE,
    ABORT_VALUE_TOO_LOW,
    STALE_PERIODS,
    DeviceNode,
    Key,
)
from sim_plant.payload import DRIVE_TORQUE, PP_DRIVE_MODE
from sim_plant.plant import Plant

# the plant's state vector per winch i (sim_plant.payload): l_i at 6 + i, l_dot at 9 + i,
# the speed loop's integral at 12 + i
STATE_L_DOT = 9
STATE_INTEGRAL = 12

NOT_READY = "NOT READY"
SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
READY_TO_SWITCH_ON = "READY TO SWITCH ON"
SWITCHED_ON = "SWITCHED ON"
OPERATION_ENABLED = "OPERATION ENABLED"
QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
FAULT = "FAULT"

SW_VOLTAGE_ENABLED = 0x0010
SW_REMOTE = 0x0200
STATUSWORD = {
    NOT_READY: p.SW_NOT_READY,
    SWITCH_ON_DISABLED: p.SW_SWITCH_ON_DISABLED,
    READY_TO_SWITCH_ON: p.SW_READY_TO_SWITCH_ON | SW_VOLTAGE_ENABLED,
    SWITCHED_ON: p.SW_SWITCHED_ON | SW_VOLTAGE_ENABLED,
    OPERATION_ENABLED: p.SW_OPERATION_ENABLED | SW_VOLTAGE_ENABLED,
    QUICK_STOP_ACTIVE: p.SW_QUICK_STOP_ACTIVE | SW_VOLTAGE_ENABLED,
    FAULT: p.SW_FAULT,
}
EMULATED_MODES = (p.MODE_CSV, p.MODE_CST)  # what the emulation implements
SUPPORTED_DRIVE_MODES = 0x6502  # CiA 402: bit (mode - 1) set per supported mode
SUPPORTED_ABORT_OPTIONS = (
    p.ABORT_NO_ACTION,
    p.ABORT_FAULT,
    p.ABORT_DISABLE_VOLTAGE,
    p.ABORT_QUICK_STOP,
)
# 0x605A: 0 disable drive function, 2 quick-stop ramp then SWITCH ON DISABLED, 6 quick-stop
# ramp then stay in QUICK STOP ACTIVE (the slow-down ramp and the current/voltage limits of
# 1, 3, 4, 5, 7, 8 are not emulated: refused with an SDO abort)
SUPPORTED_QUICK_STOP_OPTIONS = (0, p.QUICK_STOP_RAMP_THEN_DISABLED, 6)

CW_SWITCH_ON_BIT = 0x01
CW_ENABLE_VOLTAGE_BIT = 0x02
CW_QUICK_STOP_BIT = 0x04  # 0: quick stop
CW_ENABLE_OPERATION_BIT = 0x08
CW_FAULT_RESET_BIT = 0x80


def statusword(state: str) -> int:
    """The statusword a drive in *state* reports."""
    return STATUSWORD[state] | SW_REMOTE


def cia402_next(state: str, controlword: int, previous: int, fault_active: bool) -> str:
    """The CiA 402 state after *controlword* (previous controlword: for the reset edge).

    :param fault_active: the fault's cause is still there (a fault reset does not clear it).
    """
    if state == FAULT:
        if controlword & CW_FAULT_RESET_BIT and not previous & CW_FAULT_RESET_BIT:
            return FAULT if fault_active else SWITCH_ON_DISABLED
        return FAULT
    if state == NOT_READY:
        return SWITCH_ON_DISABLED
    if not controlword & CW_ENABLE_VOLTAGE_BIT:  # disable voltage (x0x)
        return SWITCH_ON_DISABLED
    if not controlword & CW_QUICK_STOP_BIT:  # quick stop (01x)
        return (
            QUICK_STOP_ACTIVE
            if state in (OPERATION_ENABLED, QUICK_STOP_ACTIVE)
            else (SWITCH_ON_DISABLED)
        )
    if not controlword & CW_SWITCH_ON_BIT:  # shutdown (x110)
        if state in (SWITCH_ON_DISABLED, SWITCHED_ON, OPERATION_ENABLED):
            return READY_TO_SWITCH_ON
        return state
    if not controlword & CW_ENABLE_OPERATION_BIT:  # switch on (0111)
        if state in (READY_TO_SWITCH_ON, OPERATION_ENABLED):
            return SWITCHED_ON
        return state
    # enable operation (1111); from READY TO SWITCH ON through SWITCHED ON (transitions 3 + 4)
    if state in (READY_TO_SWITCH_ON, SWITCHED_ON, QUICK_STOP_ACTIVE):
        return OPERATION_ENABLED
    return state


# signals the drive measures (TPDO) and receives (RPDO); CiA 402 objects it reports besides
TX_SIGNALS = ("statusword", "position", "velocity", "torque")
RX_SIGNALS = ("controlword", "mode", "target_torque", "target_velocity")
STATUS_OBJECTS = (p.MODES_DISPLAY, p.ERROR_CODE)


class _Scaled:
    """One scaled signal of the drive: its object and the bus file's SI <-> count conversion."""

    __slots__ = ("factor", "inverse", "key", "offset", "saturate", "scaling")

    def __init__(self, layout: NodeLayout, signal: str) -> None:
        entry = layout.signals[signal].entry
        self.key: Key = (entry.index, entry.sub)
        self.scaling = entry.scaling
        self.offset = entry.scaling.offset if entry.scaling is not None else 0.0
        self.saturate = p.saturator(entry.code)
        self.factor = self.inverse = 1.0
        self.rescale(None)

    def rescale(self, rated_torque_n_m: float | None) -> None:
        """SI per count (a per-mille torque read ``from_device``: of *rated_torque_n_m*)."""
        sc = self.scaling
        if sc is None:
            return
        self.factor = sc.factor(rated_torque_n_m if sc.rated_torque_from_device else None)
        self.inverse = 1.0 / self.factor

    def count(self, si: float) -> int | float:
        """The device's count for an SI value (saturating)."""
        return self.saturate((si - self.offset) * self.inverse)

    def si(self, count: float) -> float:
        return count * self.factor + self.offset


class DriveNode(DeviceNode):
    """One winch drive (CiA 402) on the bus: the bus file's ``winch_drive`` node of a cable."""

    def __init__(
        self,
        layout: NodeLayout,
        plant: Plant,
        lock: threading.RLock,
        od: ObjectDictionary | None = None,
    ) -> None:
        if layout.role != "winch_drive" or layout.cable is None:
            raise ValueError(f"{layout.label} is not a winch drive")
        self.axis = layout.cable - 1
        self.scaled = {
            s: _Scaled(layout, s) for s in (*TX_SIGNALS, *RX_SIGNALS) if s in layout.signals
        }
        self._rx = {self.scaled[s].key: s for s in RX_SIGNALS if s in self.scaled}
        self.drum_radius_m = plant.cable.drum_radius_m
        self.torque_limit_n_m = plant.rig.winch.torque_limit_n_m
        self.encoder = plant.sensors["winch_encoder"]
        self.stale_after_s = self.encoder.delay_s + STALE_PERIODS * self.encoder.period_s + 1e-9
        self.state = SWITCH_ON_DISABLED
        self.controlword = 0
        self.target_torque = 0
        self.target_velocity = 0
        self.mode = p.MODE_CSV
        self.rated_torque_mnm = p.RATED_TORQUE_MNM
        self.error_code = 0
        self.applied: tuple[str, float] = ("brake", 0.0)
        self.abort_option = p.ABORT_QUICK_STOP
        self.quick_stop_option = p.QUICK_STOP_RAMP_THEN_DISABLED
        self.quick_stop_decel_m_s2 = p.QUICK_STOP_DECEL_MRAD_S2 * 1e-3 * self.drum_radius_m
        self._qs_t0 = 0.0  # plant time and cable speed on entering QUICK STOP ACTIVE
        self._qs_v0 = 0.0
        self.transitions: list[tuple[float, float, str, str]] = []  # (wall, plant t, state, why)
        if od is None:
            od = load_od(layout.eds_path, layout.node_id)
        status = [(i, 0) for i in STATUS_OBJECTS if i in od]
        self.image_keys = frozenset(
            [self.scaled[s].key for s in TX_SIGNALS if s in self.scaled] + status
        )
        self._status_keys = tuple(status)
        self.supported_modes = self._supported_modes(od)
        super().__init__(layout, plant, lock, od)
        self.reset_application()

    @staticmethod
    def _supported_modes(od: ObjectDictionary) -> tuple[int, ...]:
        """The emulated modes the dictionary's 0x6502 lists (all of them without 0x6502)."""
        var = od.get(SUPPORTED_DRIVE_MODES)
        bits = getattr(var, "value", None)
        if bits is None:
            bits = getattr(var, "default", None)
        if not isinstance(bits, int):
            return EMULATED_MODES
        return tuple(m for m in EMULATED_MODES if bits & (1 << (m - 1)))

    @property
    def rated_torque_n_m(self) -> float:
        return self.rated_torque_mnm / 1000.0

    def _rescale(self) -> None:
        for sc in self.scaled.values():
            sc.rescale(self.rated_torque_n_m)

    # --- state machine ---------------------------------------------------------------------
    @property
    def statusword(self) -> int:
        return statusword(self.state)

    def set_controlword(self, word: int) -> None:
        previous, self.controlword = self.controlword, word
        new = cia402_next(self.state, word, previous, bool(self.emergency_code))
        # transition 16 (QUICK STOP ACTIVE -> OPERATION ENABLED) only with options 5..8
        qs_held = self.state == QUICK_STOP_ACTIVE and self.quick_stop_option < 5
        if qs_held and new == OPERATION_ENABLED:
            new = QUICK_STOP_ACTIVE
        if self.state == FAULT and new != FAULT:
            self.error_code = 0
            self.error_reset()
        self._set_state(new, f"controlword 0x{word:04X}")

    def _set_state(self, new: str, why: str) -> None:
        """Change state; entering QUICK STOP ACTIVE starts the quick-stop ramp."""
        if new == self.state:
            return
        if new == QUICK_STOP_ACTIVE:
            self._qs_t0 = self.plant.t
            self._qs_v0 = float(self.plant.state[STATE_L_DOT + self.axis])
            if self.quick_stop_option == 0:  # disable drive function: no ramp
                new = SWITCH_ON_DISABLED
        self.state = new
        if len(self.transitions) < 1000:
            self.transitions.append((time.monotonic(), self.plant.t, new, why))

    def quick_stop_speed(self) -> float:
        """The quick-stop ramp's cable speed now (m/s, + pays out)."""
        dv = self.quick_stop_decel_m_s2 * (self.plant.t - self._qs_t0)
        v0 = self._qs_v0
        return 0.0 if dv >= abs(v0) else math.copysign(abs(v0) - dv, v0)

    def update_quick_stop(self) -> None:
        """Follow the quick-stop ramp as the physics advances (under the lock); at rest, SWITCH
        ON DISABLED unless 0x605A says stay (5..8)."""
        if self.state != QUICK_STOP_ACTIVE:
            return
        if self.quick_stop_speed() == 0.0 and self.quick_stop_option < 5:
            self._set_state(SWITCH_ON_DISABLED, "quick stop: drum at rest")
        self.actuate()

    def actuate(self) -> None:
        """Give the plant what the drive does now (under the lock)."""
        i = self.axis
        if self.state == OPERATION_ENABLED and self.mode in self.supported_modes:
            if self.mode == p.MODE_CST:
                sc = self.scaled.get("target_torque")
                value = sc.si(self.target_torque) if sc is not None else 0.0
                self.plant.set_drive(i, "torque", value)
                self.applied = ("torque", value)
            else:
                sc = self.scaled.get("target_velocity")
                drum = sc.si(self.target_velocity) if sc is not None else 0.0
                value = drum * self.drum_radius_m
                self.plant.set_drive(i, "velocity", value)
                self.applied = ("velocity", value)
        elif self.state == QUICK_STOP_ACTIVE:
            value = self.quick_stop_speed()
            self.plant.set_drive(i, "velocity", value)
            self.applied = ("quick stop", value)
        else:
            self.plant.set_drive(i, "brake", 0.0)
            self.applied = ("brake", 0.0)

    def _take(self, values: list[tuple[Key, int]]) -> None:
        word = None
        rx = self._rx
        for key, value in values:
            signal = rx.get(key)
            if signal == "controlword":
                word = value
            elif signal == "target_torque":
                self.target_torque = value
            elif signal == "target_velocity":
                self.target_velocity = value
            elif signal == "mode":
                self.mode = value
        if word is not None:  # after the targets: enabling uses the new ones
            self.set_controlword(word)

    # --- DeviceNode hooks ------------------------------------------------------------------
    def check_values(self, values: list[tuple[Key, int]]) -> bool:
        mode_key = self._mode_key
        return all(value in self.supported_modes for key, value in values if key == mode_key)

    @property
    def _mode_key(self) -> Key:
        sc = self.scaled.get("mode")
        return sc.key if sc is not None else (p.MODES_OF_OPERATION, 0)

    def apply_values(self, values: list[tuple[Key, int]]) -> None:
        self._take(values)
        self.actuate()

    def write_app(self, index: int, subindex: int, value) -> None:
        if (index, subindex) == self._mode_key and value not in self.supported_modes:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        if index == p.ABORT_CONNECTION_OPTION:
            if value not in SUPPORTED_ABORT_OPTIONS:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self.abort_option = value
        elif index == p.QUICK_STOP_OPTION:
            if value not in SUPPORTED_QUICK_STOP_OPTIONS:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self.quick_stop_option = value
        elif index == p.QUICK_STOP_DECELERATION:
            if value <= 0:
                raise SdoAbortedError(ABORT_VALUE_TOO_LOW)
            self.quick_stop_decel_m_s2 = value * 1e-3 * self.drum_radius_m
        elif index == p.RATED_TORQUE:
            if value <= 0:
                raise SdoAbortedError(ABORT_VALUE_TOO_LOW)
            self.rated_torque_mnm = value
            self._rescale()
        else:
            self._take([((index, subindex), value)])
        self.actuate()

    def left_operational(self) -> None:
        if self.state != FAULT:
            self._set_state(SWITCH_ON_DISABLED, "left NMT OPERATIONAL")
        self.actuate()

    def on_connection_lost(self, code: int) -> None:
        what = f"EMCY 0x{code:04X}: abort connection option {self.abort_option}"
        if self.abort_option == p.ABORT_FAULT:
            self._set_state(FAULT, what)
            self.error_code = code
        elif self.abort_option == p.ABORT_DISABLE_VOLTAGE and self.state != FAULT:
            self._set_state(SWITCH_ON_DISABLED, what)
        elif self.abort_option == p.ABORT_QUICK_STOP and self.state != FAULT:
            # the quick stop command: QUICK STOP ACTIVE from OPERATION ENABLED, else disabled
            quick_stop = self.controlword & ~CW_QUICK_STOP_BIT | CW_ENABLE_VOLTAGE_BIT
            self._set_state(cia402_next(self.state, quick_stop, self.controlword, False), what)
        self.actuate()

    def reset_application(self) -> None:
        self.controlword = 0
        self.target_torque = 0
        self.target_velocity = 0
        self.mode = self._default(self._mode_key[0], p.MODE_CSV)
        self.rated_torque_mnm = self._default(p.RATED_TORQUE, p.RATED_TORQUE_MNM)
        self._rescale()
        # a drive without 0x6007 / 0x605A / 0x6085: its built-in reaction (here: FAULT on a
        # lost master; the quick-stop ramp of CiA 402's default option 2)
        self.abort_option = self._default(p.ABORT_CONNECTION_OPTION, p.ABORT_FAULT)
        self.quick_stop_option = self._default(p.QUICK_STOP_OPTION, p.QUICK_STOP_RAMP_THEN_DISABLED)
        self.quick_stop_decel_m_s2 = (
            self._default(p.QUICK_STOP_DECELERATION, p.QUICK_STOP_DECEL_MRAD_S2)
            * 1e-3
            * self.drum_radius_m
        )
        if self.emergency_code:
            self.state = FAULT
            self.error_code = self.emergency_code
        else:
            self.state = SWITCH_ON_DISABLED
            self.error_code = 0
        self.actuate()

    def _default(self, index: int, absent: int) -> int:
        """The power-on value of the drive's variable *index*: its DCF ParameterValue or EDS
        default; *absent* when the dictionary has no such object.

        :raises ValueError: the object is there without a value (its file is incomplete).
        """
        if index not in self.object_dictionary:
            return absent
        var = self.object_dictionary[index]
        value = var.value if isinstance(var, ODVariable) and var.value is not None else None
        if value is None and isinstance(var, ODVariable):
            value = var.default
        if not isinstance(value, int):
            raise ValueError(
                f"{self.layout.label}: object 0x{index:04X} has no default value in "
                f"{self.layout.eds_path.name}"
            )
        return value

    def on_emergency(self, code: int) -> None:
        self._set_state(FAULT, f"emergency 0x{code:04X}")
        self.error_code = code
        self.actuate()

    def on_emergency_cleared(self) -> bool:
        return self.state == FAULT  # latched until a fault reset

    def refresh(self) -> None:
        pl = self.plant
        i = self.axis
        image = self.image
        l_dot = float(pl.state[STATE_L_DOT + i])
        command = float(pl.command[i])
        if pl.payload_params[PP_DRIVE_MODE + i] == DRIVE_TORQUE:
            tau = command
        else:
            tau = velocity_loop_torque(
                pl.cable_params, command, l_dot, float(pl.state[STATE_INTEGRAL + i])
            )
        lim = self.torque_limit_n_m
        tau = -lim if tau < -lim else (lim if tau > lim else tau)
        sc = self.scaled
        image[sc["statusword"].key] = self.statusword
        for key in self._status_keys:
            image[key] = self.mode if key[0] == p.MODES_DISPLAY else self.error_code
        if "torque" in sc:
            image[sc["torque"].key] = sc["torque"].count(tau)
        if "velocity" in sc:
            image[sc["velocity"].key] = sc["velocity"].count(l_dot / self.drum_radius_m)
        r = self.encoder.latest()
        pos = sc["position"]
        if r is None or pl.t - r.t_sample_s > self.stale_after_s or not math.isfinite(r.values[i]):
            self.stale = {pos.key}
        else:
            image[pos.key] = pos.count(r.values[i])
            self.stale = set()
