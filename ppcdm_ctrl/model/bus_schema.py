"""Typed, validated bus files (``kind: bus``): the rig's CANopen nodes, their PDOs and scaling.

A bus file says, per node, what a rig engineer reads off the device's datasheet and EDS: its
node id and role on the rig, the EDS or DCF file, the identity (0x1018) and device profile
(low 16 bits of 0x1000) it must report, which objects its TPDOs and RPDOs carry (and whether
the master writes that mapping at configure or only checks it), how each mapped value converts
to SI units, and the SDO writes to apply at configure. Numbers may be written in hex, quoted or
not (``0x6041``, ``"0x6041"``).

This module checks the file on its own; :mod:`hal.canopen.bus_layout` then reads the EDS files
and compiles the layout the master and the emulated devices use. Every signal the controller
consumes or sends is declared here once (:data:`SIGNALS`), with the role that carries it, its
direction and its physical dimension.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from pydantic import BeforeValidator, Field, model_validator

from ppcdm_ctrl.model.config_loader import ConfigError, load_model, read_yaml
from ppcdm_ctrl.model.params import NO_NUL, Section
from ppcdm_ctrl.model.safe_yaml import short
from ppcdm_ctrl.model.shipped import config_dir

_HEX = re.compile(r"^\s*0[xX][0-9a-fA-F][0-9a-fA-F_]*\s*$")
_DEC = re.compile(r"^\s*[+-]?[0-9][0-9_]*\s*$")


def _number(value: Any) -> Any:
    """An integer written as text (``"0x6041"``, ``"4096"``) becomes that integer; anything
    else is left for the strict int check to judge."""
    if isinstance(value, str):
        if _HEX.match(value):
            return int(value.strip().replace("_", ""), 16)
        if _DEC.match(value):
            return int(value.strip().replace("_", ""))
        raise ValueError(f"{short(value)} is not a number: write it decimal (4096) or hex (0x1000)")
    return value


Int = Annotated[int, BeforeValidator(_number)]

# --- roles and signals ------------------------------------------------------------------------
Role = Literal["winch_drive", "inclinometer", "load_cell", "ship_motion", "crane_encoder"]
ROLES: tuple[Role, ...] = get_args(Role)
CABLES = (1, 2, 3)

Dimension = Literal["raw", "angle", "angular_velocity", "torque", "force", "length"]
SI_UNIT = {
    "raw": "",
    "angle": "rad",
    "angular_velocity": "rad/s",
    "torque": "N m",
    "force": "N",
    "length": "m",
}


@dataclass(frozen=True)
class Signal:
    """One value the controller exchanges with a node: who carries it, which way, in what
    dimension, what it feeds in ``hal.types`` (or is fed by), and whether a node of its role
    must map it."""

    role: Role
    direction: Literal["tx", "rx"]  # tx: the node sends it (a TPDO); rx: the master sends it
    dimension: Dimension
    feeds: str
    required: bool = True


SIGNALS: dict[str, Signal] = {
    # winch drives (CiA 402), per cable k
    "statusword": Signal("winch_drive", "tx", "raw", "SensorSnapshot.drives_ok (CiA 402 state)"),
    "position": Signal("winch_drive", "tx", "angle", "SensorSnapshot.drum_angle_rad[k]"),
    "velocity": Signal(
        "winch_drive", "tx", "angular_velocity", "drive status (drum rad/s)", required=False
    ),
    "torque": Signal("winch_drive", "tx", "torque", "drive status (drum N m)", required=False),
    "controlword": Signal("winch_drive", "rx", "raw", "DriveCommand.enable (CiA 402 word)"),
    "mode": Signal("winch_drive", "rx", "raw", "DriveCommand.mode (CiA 402 mode number)"),
    "target_torque": Signal("winch_drive", "rx", "torque", "DriveCommand.torque_n_m[k]"),
    "target_velocity": Signal(
        "winch_drive",
        "rx",
        "angular_velocity",
        "DriveCommand.cable_speed_m_s[k] / drum radius",
        required=False,
    ),
    # swing inclinometer (CiA 410)
    "theta_x": Signal("inclinometer", "tx", "angle", "SensorSnapshot.theta_x_rad"),
    "theta_y": Signal("inclinometer", "tx", "angle", "SensorSnapshot.theta_y_rad"),
    # load-cell amplifier (CiA 404): which channel measures which cable
    "tension_1": Signal("load_cell", "tx", "force", "SensorSnapshot.tension_n[0] (cable I)"),
    "tension_2": Signal("load_cell", "tx", "force", "SensorSnapshot.tension_n[1] (cable II)"),
    "tension_3": Signal("load_cell", "tx", "force", "SensorSnapshot.tension_n[2] (cable III)"),
    "lift_tension": Signal("load_cell", "tx", "force", "SensorSnapshot.lift_tension_n"),
    # ship motion sensor
    "roll": Signal("ship_motion", "tx", "angle", "SensorSnapshot.roll_rad"),
    "pitch": Signal("ship_motion", "tx", "angle", "SensorSnapshot.pitch_rad"),
    "roll_rate": Signal("ship_motion", "tx", "angular_velocity", "SensorSnapshot.roll_rate_rad_s"),
    "pitch_rate": Signal(
        "ship_motion", "tx", "angular_velocity", "SensorSnapshot.pitch_rate_rad_s"
    ),
    # crane joint encoder (CiA 406)
    "hoist": Signal("crane_encoder", "tx", "length", "SensorSnapshot.hoist_m"),
    "slew": Signal("crane_encoder", "tx", "angle", "SensorSnapshot.slew_rad"),
    "luff": Signal("crane_encoder", "tx", "angle", "SensorSnapshot.luff_rad"),
}
SignalName = Literal[
    "statusword",
    "position",
    "velocity",
    "torque",
    "controlword",
    "mode",
    "target_torque",
    "target_velocity",
    "theta_x",
    "theta_y",
    "tension_1",
    "tension_2",
    "tension_3",
    "lift_tension",
    "roll",
    "pitch",
    "roll_rate",
    "pitch_rate",
    "hoist",
    "slew",
    "luff",
]
assert set(get_args(SignalName)) == set(SIGNALS)

# --- units a device may count in: unit -> (dimension, SI value of one unit) -------------------
PER_MILLE_RATED = "per_mille_rated_torque"
UNITS: dict[str, tuple[Dimension, float]] = {
    "rad": ("angle", 1.0),
    "mrad": ("angle", 1e-3),
    "deg": ("angle", math.pi / 180.0),
    "rev": ("angle", 2.0 * math.pi),
    "rad/s": ("angular_velocity", 1.0),
    "mrad/s": ("angular_velocity", 1e-3),
    "deg/s": ("angular_velocity", math.pi / 180.0),
    "rpm": ("angular_velocity", 2.0 * math.pi / 60.0),
    "rev/s": ("angular_velocity", 2.0 * math.pi),
    "N m": ("torque", 1.0),
    "mN m": ("torque", 1e-3),
    PER_MILLE_RATED: ("torque", math.nan),  # x rated torque / 1000: see Scaling
    "N": ("force", 1.0),
    "kN": ("force", 1e3),
    "m": ("length", 1.0),
    "mm": ("length", 1e-3),
}
Unit = Literal[
    "rad",
    "mrad",
    "deg",
    "rev",
    "rad/s",
    "mrad/s",
    "deg/s",
    "rpm",
    "rev/s",
    "N m",
    "mN m",
    "per_mille_rated_torque",
    "N",
    "kN",
    "m",
    "mm",
]
assert set(get_args(Unit)) == set(UNITS)
_GEARED = ("angle", "angular_velocity", "torque")  # what a gearbox between motor and drum changes


class Scaling(Section):
    """How a mapped value converts to SI: ``SI = sign * count / counts_per_unit * unit
    [/ gear_ratio for angles and speeds, * gear_ratio for torque] [* drum_radius_m] + offset``.

    A drive that counts at its motor behind a gearbox gives ``gear_ratio`` (motor turns per
    drum turn); a rotary encoder that measures a length on a drum gives ``drum_radius_m``.
    """

    unit: Unit = Field(description="what the device counts in (datasheet unit)")
    counts_per_unit: float = Field(
        1.0, gt=0, le=1e12, description="counts per one unit (e.g. 4096 per rev, 1000 per deg)"
    )
    gear_ratio: float = Field(
        1.0, gt=0, le=1e6, description="motor turns per drum turn (the value is at the motor)"
    )
    drum_radius_m: float | None = Field(
        None, gt=0, le=100, description="converts an angle to a length (encoder on a drum)"
    )
    sign: Literal[1, -1] = Field(1, description="-1: the device counts the other way")
    offset: float = Field(0.0, ge=-1e9, le=1e9, description="added after scaling, in SI units")
    rated_torque_n_m: float | Literal["from_device"] | None = Field(
        None,
        description="per_mille_rated_torque: the motor's rated torque in N m, or from_device "
        "(read from 0x6076 at configure)",
    )

    @model_validator(mode="after")
    def _consistent(self) -> Scaling:
        dim = UNITS[self.unit][0]
        if self.unit == PER_MILLE_RATED:
            if self.rated_torque_n_m is None:
                raise ValueError(
                    "rated_torque_n_m is required with unit per_mille_rated_torque: a number "
                    "(N m, the motor's rated torque) or from_device (read 0x6076 at configure)"
                )
            if not isinstance(self.rated_torque_n_m, str) and not (
                0 < self.rated_torque_n_m <= 1e6
            ):
                raise ValueError(
                    f"rated_torque_n_m: value {self.rated_torque_n_m} is not allowed: "
                    "0 < N m <= 1e6, or from_device"
                )
        elif self.rated_torque_n_m is not None:
            raise ValueError(
                f"rated_torque_n_m applies only to unit per_mille_rated_torque, not {self.unit!r}"
            )
        if self.gear_ratio != 1.0 and dim not in _GEARED:
            raise ValueError(
                f"gear_ratio {self.gear_ratio}: a gearbox changes angles, speeds and torques "
                f"only, not a {dim} in {self.unit!r}"
            )
        if self.drum_radius_m is not None and dim != "angle":
            raise ValueError(
                f"drum_radius_m converts an angle to a length; unit {self.unit!r} is a {dim}"
            )
        return self

    def dimension(self) -> Dimension:
        """The dimension of the SI value (an angle on a drum of known radius is a length)."""
        dim = UNITS[self.unit][0]
        return "length" if self.drum_radius_m is not None else dim

    def factor(self, rated_torque_n_m: float | None = None) -> float:
        """SI per count. For per-mille torque *rated_torque_n_m* overrides the file's number
        (it is needed when the file says ``from_device``)."""
        dim, unit_si = UNITS[self.unit]
        if self.unit == PER_MILLE_RATED:
            rated = rated_torque_n_m
            if rated is None:
                if isinstance(self.rated_torque_n_m, str) or self.rated_torque_n_m is None:
                    return math.nan  # known once 0x6076 was read
                rated = self.rated_torque_n_m
            unit_si = rated / 1000.0
        f = self.sign * unit_si / self.counts_per_unit
        if dim in ("angle", "angular_velocity"):
            f /= self.gear_ratio
        elif dim == "torque":
            f *= self.gear_ratio
        if self.drum_radius_m is not None:
            f *= self.drum_radius_m
        return f

    @property
    def rated_torque_from_device(self) -> bool:
        return self.rated_torque_n_m == "from_device"


class MappedObject(Section):
    """One object in a PDO: the signal it carries, where it lives, how it scales."""

    signal: SignalName = Field(description="what the value is to the controller")
    index: Int = Field(ge=0x1000, le=0xFFFF, description="object index in the EDS")
    sub: Int = Field(0, ge=0, le=0xFF, description="subindex")
    scale: Scaling | None = Field(
        None, description="to SI (required for every signal with a unit, absent for raw ones)"
    )


Mapping = Literal["write", "check"]


class PdoSpec(Section):
    """One TPDO or RPDO as the rig uses it."""

    number: Int = Field(ge=1, le=512, description="TPDO/RPDO number (1: 0x1800/0x1A00, ...)")
    cob_id: Int | Literal["auto"] = Field(
        "auto", description="11-bit COB-ID; auto: the predefined connection set (PDO 1..4)"
    )
    transmission: Int = Field(
        1,
        ge=0,
        le=255,
        description="transmission type: 1..240 every n-th SYNC (the SYNC divider), 0 acyclic "
        "synchronous, 254/255 event-driven",
    )
    mapping: Mapping = Field(
        "check",
        description="write: the master writes this mapping at configure; check: the device's "
        "mapping is fixed (or set by its tool) and the master only checks it",
    )
    objects: list[MappedObject] = Field(min_length=1, max_length=8)

    @model_validator(mode="after")
    def _transmission(self) -> PdoSpec:
        t = self.transmission
        if 241 <= t <= 253:
            raise ValueError(
                f"transmission: value {t} is not allowed: 241..251 are reserved and 252/253 "
                "(remote request only) are not used here; use 0..240, 254 or 255"
            )
        if isinstance(self.cob_id, int) and not 0x001 <= self.cob_id <= 0x7FF:
            raise ValueError(
                f"cob_id: value 0x{self.cob_id:X} is not allowed: an 11-bit identifier "
                "0x001..0x7FF, or auto"
            )
        return self


class Identity(Section):
    """What the node must report in its identity object 0x1018."""

    vendor_id: Int = Field(ge=0, le=0xFFFFFFFF, description="0x1018 sub 1 (CiA vendor id)")
    product_code: Int = Field(ge=0, le=0xFFFFFFFF, description="0x1018 sub 2")
    revision: Int | None = Field(
        None, ge=0, le=0xFFFFFFFF, description="0x1018 sub 3 (none: not checked)"
    )


class SdoWrite(Section):
    """One value written over SDO at configure (and read back)."""

    index: Int = Field(ge=0x1000, le=0xFFFF)
    sub: Int = Field(0, ge=0, le=0xFF)
    value: Int = Field(ge=-(2**63), le=2**64 - 1)
    name: str | None = Field(None, min_length=1, max_length=80, description="what it is, for logs")


class Failsafe(Section):
    """A drive's reaction to a lost master, written at configure: it consumes the master's
    heartbeat (0x1016, the consumer time from the rig file), watches the deadline of the RPDO
    that carries the controlword (its event timer), and on a loss takes the abort connection
    option (0x6007) with the quick stop option (0x605A) and deceleration (0x6085).

    ``null`` for an option (or ``rpdo_deadline: false``) says the drive lacks that object: it is
    not written, and the drive's own reaction (its datasheet) is what remains.
    """

    abort_connection_option: Int | None = Field(
        3,
        ge=1,
        le=3,
        description="0x6007: 1 fault, 2 disable voltage, 3 quick stop (0, no action, is unsafe)",
    )
    quick_stop_option: Int | None = Field(
        2,
        ge=0,
        le=8,
        description="0x605A (CiA 402): 2 = quick-stop ramp (0x6085), then switch-on disabled",
    )
    consumer_sub: Int = Field(
        1, ge=1, le=127, description="the 0x1016 entry that consumes the master's heartbeat"
    )
    rpdo_deadline: bool = Field(
        True, description="write the controlword RPDO's event timer (sub 5) as its deadline"
    )


NODE_NAME = r"^[A-Za-z][A-Za-z0-9_.-]{0,39}$"


class NodeSpec(Section):
    """One CANopen node of the rig."""

    node_id: Int = Field(ge=1, le=127, description="CANopen node id")
    role: Role = Field(description="what the node is on the rig")
    cable: Int | None = Field(None, ge=1, le=3, description="winch_drive: the cable it winds")
    eds: str = Field(
        min_length=1, pattern=NO_NUL, description="EDS or DCF file, relative to the bus file"
    )
    identity: Identity
    profile: Int = Field(ge=0, le=0xFFFF, description="device profile: low 16 bits of 0x1000")
    heartbeat_ms: Int | None = Field(
        None, ge=1, le=0xFFFF, description="producer heartbeat time 0x1017, written at configure"
    )
    tpdos: list[PdoSpec] = Field(default_factory=list, max_length=512)
    rpdos: list[PdoSpec] = Field(default_factory=list, max_length=512)
    sdo: list[SdoWrite] = Field(default_factory=list, max_length=256)
    failsafe: Failsafe | None = Field(None, description="winch_drive only (default: Failsafe())")

    @model_validator(mode="after")
    def _role_fields(self) -> NodeSpec:
        if self.role == "winch_drive" and self.cable is None:
            raise ValueError("cable: required for a winch_drive (1, 2 or 3)")
        if self.role != "winch_drive":
            if self.cable is not None:
                raise ValueError(f"cable: only a winch_drive has one, not a {self.role}")
            if self.failsafe is not None:
                raise ValueError(f"failsafe: only a winch_drive has one, not a {self.role}")
        return self

    @property
    def drive_failsafe(self) -> Failsafe:
        return self.failsafe if self.failsafe is not None else Failsafe()


class BusFile(Section):
    """The rig's CANopen bus (``kind: bus``)."""

    kind: Literal["bus"]
    name: str = Field("bus", min_length=1, max_length=80, description="label for reports")
    master_node_id: Int = Field(
        0x7F, ge=1, le=127, description="the controller's node id (its heartbeat: 0x700 + id)"
    )
    sync_cob_id: Int = Field(0x080, ge=0x001, le=0x7FF, description="COB-ID of SYNC")
    nodes: dict[str, NodeSpec] = Field(min_length=1, max_length=127)


# --- COB-IDs ----------------------------------------------------------------------------------
TPDO_BASES = (0x180, 0x280, 0x380, 0x480)  # predefined connection set, PDO 1..4
RPDO_BASES = (0x200, 0x300, 0x400, 0x500)


def pdo_cob_id(pdo: PdoSpec, node_id: int, tx: bool) -> int | None:
    """The PDO's COB-ID (the predefined one for ``auto``), None when auto has none (PDO > 4)."""
    if pdo.cob_id != "auto":
        return int(pdo.cob_id)
    bases = TPDO_BASES if tx else RPDO_BASES
    return bases[pdo.number - 1] + node_id if pdo.number <= len(bases) else None


def node_cob_ids(node_id: int) -> dict[int, str]:
    """The COB-IDs a node uses besides its PDOs (CiA 301 defaults)."""
    return {
        0x080 + node_id: "EMCY",
        0x580 + node_id: "SDO tx",
        0x600 + node_id: "SDO rx",
        0x700 + node_id: "heartbeat",
    }


# --- checks across keys -----------------------------------------------------------------------
def bus_problems(bus: BusFile) -> list[str]:
    """What in *bus* cannot describe the rig, one line per problem naming the key path and
    value: a node id or COB-ID used twice, a role assigned twice or missing, a signal in the
    wrong role, direction or PDO, a signal without its scale (or a raw one with one), a
    required signal not mapped."""
    out: list[str] = []
    ids: dict[int, str] = {}
    for name, node in bus.nodes.items():
        if not re.match(NODE_NAME, name):
            out.append(
                f"nodes: name {short(name)} is not allowed: a letter, then up to 39 letters, "
                "digits, '_', '.' or '-'"
            )
        if node.node_id in ids:
            out.append(
                f"nodes.{name}.node_id: value {node.node_id} is not allowed: node "
                f"{ids[node.node_id]} has it already (each node needs its own id)"
            )
        else:
            ids[node.node_id] = name
        if node.node_id == bus.master_node_id:
            out.append(
                f"nodes.{name}.node_id: value {node.node_id} is the master_node_id: the "
                "controller's own heartbeat uses it"
            )
    out += _role_problems(bus)
    for name, node in bus.nodes.items():
        out += _signal_problems(name, node)
    # a node whose id another has: its COB-IDs clash with that node's, already said above
    twins = {name for name, node in bus.nodes.items() if ids[node.node_id] != name}
    out += _cob_id_problems(bus, twins)
    return out


def _role_key(node: NodeSpec) -> str:
    return f"winch_drive (cable {node.cable})" if node.role == "winch_drive" else node.role


def _role_problems(bus: BusFile) -> list[str]:
    out: list[str] = []
    seen: dict[str, str] = {}
    for name, node in bus.nodes.items():
        key = _role_key(node)
        if key in seen:
            out.append(
                f"nodes.{name}.role: {key} is assigned twice (also to node {seen[key]}): each "
                "role belongs to one node"
            )
        else:
            seen[key] = name
    wanted = [f"winch_drive (cable {c})" for c in CABLES] + [r for r in ROLES if r != "winch_drive"]
    missing = [k for k in wanted if k not in seen]
    if missing:
        out.append(
            f"nodes: no node has the role {', '.join(missing)}: the rig needs one node for each "
            f"of {', '.join(wanted)}"
        )
    return out


def _signal_problems(name: str, node: NodeSpec) -> list[str]:
    out: list[str] = []
    mapped: dict[str, str] = {}
    for direction, pdos in (("tx", node.tpdos), ("rx", node.rpdos)):
        group = "tpdos" if direction == "tx" else "rpdos"
        numbers: set[int] = set()
        for i, pdo in enumerate(pdos):
            where = f"nodes.{name}.{group}[{i}]"
            if pdo.number in numbers:
                out.append(f"{where}.number: value {pdo.number} is given twice in {group}")
            numbers.add(pdo.number)
            if pdo.cob_id == "auto" and pdo.number > 4:
                out.append(
                    f"{where}.cob_id: auto has no COB-ID for PDO {pdo.number} (the predefined "
                    "connection set covers PDO 1..4): give the number"
                )
            for j, obj in enumerate(pdo.objects):
                key = f"{where}.objects[{j}]"
                sig = SIGNALS[obj.signal]
                if sig.role != node.role:
                    allowed = sorted(s for s, v in SIGNALS.items() if v.role == node.role)
                    out.append(
                        f"{key}.signal: value {obj.signal!r} belongs to a {sig.role}, not a "
                        f"{node.role}; a {node.role} carries {', '.join(allowed)}"
                    )
                    continue
                if sig.direction != direction:
                    other = "tpdos" if sig.direction == "tx" else "rpdos"
                    out.append(
                        f"{key}.signal: {obj.signal!r} is "
                        f"{'sent by the node' if sig.direction == 'tx' else 'sent by the master'}"
                        f": it belongs in {other}, not {group}"
                    )
                    continue
                if obj.signal in mapped:
                    out.append(
                        f"{key}.signal: {obj.signal!r} is mapped twice "
                        f"(also at {mapped[obj.signal]})"
                    )
                mapped[obj.signal] = key
                out += _scale_problems(key, obj, sig)
    for sig_name, sig in SIGNALS.items():
        if sig.role == node.role and sig.required and sig_name not in mapped:
            group = "tpdos" if sig.direction == "tx" else "rpdos"
            out.append(
                f"nodes.{name}.{group}: signal {sig_name!r} is not mapped: a {node.role} must "
                f"carry it in a {'TPDO' if sig.direction == 'tx' else 'RPDO'} "
                f"(it feeds {sig.feeds})"
            )
    return out


def _scale_problems(key: str, obj: MappedObject, sig: Signal) -> list[str]:
    if sig.dimension == "raw":
        if obj.scale is not None:
            return [f"{key}.scale: {obj.signal!r} is a raw CiA 402 value: it takes no scale"]
        return []
    if obj.scale is None:
        return [
            f"{key}.scale: required for {obj.signal!r} ({SI_UNIT[sig.dimension]}): give at "
            "least the unit the device counts in"
        ]
    dim = obj.scale.dimension()
    if dim != sig.dimension:
        return [
            f"{key}.scale.unit: value {obj.scale.unit!r} "
            f"{'with drum_radius_m ' if obj.scale.drum_radius_m else ''}gives a {dim}; "
            f"{obj.signal!r} is a {sig.dimension} ({SI_UNIT[sig.dimension]}): use one of "
            f"{', '.join(u for u, (d, _) in UNITS.items() if d == sig.dimension)}"
        ]
    return []


def _cob_id_problems(bus: BusFile, skip: set[str]) -> list[str]:
    out: list[str] = []
    used: dict[int, str] = {0x000: "NMT", bus.sync_cob_id: "SYNC"}
    used.setdefault(0x700 + bus.master_node_id, "the master's heartbeat")

    def claim(cob: int, what: str, key: str) -> None:
        if cob in used:
            out.append(
                f"{key}: COB-ID 0x{cob:03X} is used twice ({what} and {used[cob]}): every "
                "frame on the bus needs its own identifier"
            )
        else:
            used[cob] = what

    nodes = {name: node for name, node in bus.nodes.items() if name not in skip}
    for name, node in nodes.items():
        for cob, what in node_cob_ids(node.node_id).items():
            claim(cob, f"node {name} {what}", f"nodes.{name}.node_id")
    for name, node in nodes.items():
        for group, tx in (("tpdos", True), ("rpdos", False)):
            for i, pdo in enumerate(node.tpdos if tx else node.rpdos):
                pdo_cob = pdo_cob_id(pdo, node.node_id, tx)
                if pdo_cob is not None:
                    what = f"node {name} {'TPDO' if tx else 'RPDO'}{pdo.number}"
                    claim(pdo_cob, what, f"nodes.{name}.{group}[{i}].cob_id")
    return out


# --- loading ----------------------------------------------------------------------------------
def load_bus_file(path: str | Path) -> BusFile:
    """Load and check a bus file (the schema, then :func:`bus_problems`); its EDS files are
    read by :func:`hal.canopen.bus_layout.compile_bus`.

    :raises ConfigError: on any problem, naming file, key path and value.
    """
    data = read_yaml(path)
    if data.get("kind") != "bus":
        raise ConfigError(
            path,
            [
                "kind: required key is missing: a bus file has kind: bus"
                if "kind" not in data
                else f"kind: value {short(data.get('kind'))} is not allowed: a bus file needs 'bus'"
            ],
        )
    bus = load_model(BusFile, path, data)
    problems = bus_problems(bus)
    if problems:
        raise ConfigError(path, problems)
    return bus


def default_bus_file() -> Path:
    """The shipped bus file of today's scale rig (a rig file without ``hal.bus_file``)."""
    return config_dir() / "bus" / "scale_rig.yaml"


def bus_file_of(rig_path: str | Path, bus_file: str | None) -> Path:
    """The bus file a rig file names (``hal.bus_file``, relative to the rig file; absolute
    allowed), or the shipped default."""
    if bus_file is None:
        return default_bus_file()
    p = Path(bus_file)
    return p if p.is_absolute() else Path(rig_path).resolve().parent / p


def eds_path_of(bus_path: str | Path, eds: str) -> Path:
    """A node's EDS/DCF path: relative to the bus file, or absolute."""
    p = Path(eds)
    return p if p.is_absolute() else Path(bus_path).resolve().parent / p
