"""A bus file compiled against its EDS files: the frozen layout the master and the emulated
devices use.

:func:`compile_bus` reads each node's EDS or DCF with canopen's EDS import and checks every
mapped object there (present, PDO-mappable, readable for a TPDO / writable for an RPDO, a type
``struct`` can pack), each PDO's length (at most 8 bytes), that a PDO whose mapping the master
is to write has writable mapping objects, the SDO writes, the drive fail-safe objects, and the
device profile against the EDS's 0x1000. What it builds is prepared for the frame handlers and
the tick: per PDO a ``struct.Struct`` over the whole payload, its 32-bit mapping entries and
the SI scale and offset of every value; per node which signal sits where.

A drive whose torque is per mille of a rated torque read from 0x6076 has NaN as that scale
until :meth:`BusLayout.with_rated_torques` is given the value read at configure.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import canopen
from canopen.objectdictionary import ObjectDictionary, ODVariable, datatypes

from ppcdm_ctrl.model.bus_schema import (
    SIGNALS,
    BusFile,
    Failsafe,
    Identity,
    MappedObject,
    NodeSpec,
    PdoSpec,
    Role,
    Scaling,
    bus_file_of,
    eds_path_of,
    load_bus_file,
    pdo_cob_id,
)
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.model.safe_yaml import clip

MAX_PDO_BITS = 64  # a classic CAN frame: 8 bytes
RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP = 0x1400, 0x1600, 0x1800, 0x1A00
HEARTBEAT_CONSUMER = 0x1016
PRODUCER_HEARTBEAT = 0x1017
ABORT_CONNECTION_OPTION = 0x6007
QUICK_STOP_OPTION = 0x605A
QUICK_STOP_DECELERATION = 0x6085
RATED_TORQUE = 0x6076
RPDO_EVENT_TIMER_SUB = 5

# CANopen data type -> struct code (little-endian); other types cannot sit in a prepared PDO
STRUCT_CODES = {
    datatypes.INTEGER8: "b",
    datatypes.UNSIGNED8: "B",
    datatypes.INTEGER16: "h",
    datatypes.UNSIGNED16: "H",
    datatypes.INTEGER32: "i",
    datatypes.UNSIGNED32: "I",
    datatypes.INTEGER64: "q",
    datatypes.UNSIGNED64: "Q",
    datatypes.REAL32: "f",
    datatypes.REAL64: "d",
}


@dataclass(frozen=True)
class MappedEntry:
    """One object in a compiled PDO."""

    signal: str
    index: int
    sub: int
    data_type: int
    code: str  # struct code of the value
    scale: float  # SI per count; 1 for raw values; NaN until a rated torque is known
    offset: float  # SI
    scaling: Scaling | None  # as the bus file gives it (None: a raw value)

    @property
    def bits(self) -> int:
        return 8 * struct.calcsize("<" + self.code)

    @property
    def mapping_entry(self) -> int:
        """The 32-bit mapping entry (index << 16 | sub << 8 | bits) of 0x16xx / 0x1Axx."""
        return (self.index << 16) | (self.sub << 8) | self.bits


@dataclass(frozen=True)
class CompiledPdo:
    """One PDO of one node, ready for the frame handlers: decode with ``codec.unpack`` and
    scale value k as ``raw[k] * scales[k] + offsets[k]``."""

    node_id: int
    tx: bool  # True: a TPDO (the node sends it); False: an RPDO (the master sends it)
    number: int
    cob_id: int
    transmission: int
    write_mapping: bool  # the master writes the mapping at configure (else only checks it)
    entries: tuple[MappedEntry, ...]
    codec: struct.Struct
    scales: tuple[float, ...]
    offsets: tuple[float, ...]

    @property
    def name(self) -> str:
        return f"{'tpdo' if self.tx else 'rpdo'}{self.number}"

    @property
    def comm_index(self) -> int:
        return (TPDO_COMM if self.tx else RPDO_COMM) + self.number - 1

    @property
    def mapping_index(self) -> int:
        return (TPDO_MAP if self.tx else RPDO_MAP) + self.number - 1

    @property
    def length(self) -> int:
        return self.codec.size

    @property
    def signals(self) -> tuple[str, ...]:
        return tuple(e.signal for e in self.entries)

    def mapping_entries(self) -> tuple[int, ...]:
        return tuple(e.mapping_entry for e in self.entries)


@dataclass(frozen=True)
class SignalRef:
    """Where one signal of a node sits: its PDO and its position in the payload."""

    pdo: CompiledPdo
    position: int

    @property
    def entry(self) -> MappedEntry:
        return self.pdo.entries[self.position]

    @property
    def scale(self) -> float:
        return self.pdo.scales[self.position]

    @property
    def offset(self) -> float:
        return self.pdo.offsets[self.position]


@dataclass(frozen=True)
class SdoValue:
    """One SDO write at configure (the bus file's ``sdo`` and ``heartbeat_ms``)."""

    index: int
    sub: int
    value: int
    name: str


@dataclass(frozen=True)
class NodeLayout:
    """One node of the compiled bus."""

    name: str
    node_id: int
    role: Role
    cable: int | None
    eds_path: Path
    identity: Identity
    profile: int
    tpdos: tuple[CompiledPdo, ...]
    rpdos: tuple[CompiledPdo, ...]
    sdo_writes: tuple[SdoValue, ...]
    failsafe: Failsafe | None  # drives only
    signals: Mapping[str, SignalRef]
    od: ObjectDictionary = field(compare=False, repr=False)

    @property
    def pdos(self) -> tuple[CompiledPdo, ...]:
        return self.tpdos + self.rpdos

    @property
    def label(self) -> str:
        """How messages name the node: ``node 1 (winch-1, winch_drive cable 1)``."""
        role = f"{self.role} cable {self.cable}" if self.cable else self.role
        return f"node {self.node_id} ({self.name}, {role})"

    @property
    def rated_torque_from_device(self) -> bool:
        """Whether a mapped torque is per mille of the rated torque read from 0x6076."""
        return any(
            e.scaling is not None and e.scaling.rated_torque_from_device
            for pdo in self.pdos
            for e in pdo.entries
        )

    @property
    def deadline_rpdo(self) -> CompiledPdo | None:
        """The RPDO whose deadline (event timer) watches the master: the controlword's."""
        ref = self.signals.get("controlword")
        return ref.pdo if ref is not None else None


@dataclass(frozen=True)
class BusLayout:
    """The whole bus, compiled. ``drives`` are the winch drives of cables 1, 2, 3 in order;
    ``sensors`` the sensor nodes by role."""

    name: str
    path: Path
    master_node_id: int
    sync_cob_id: int
    nodes: tuple[NodeLayout, ...]

    @property
    def drives(self) -> tuple[NodeLayout, ...]:
        return tuple(
            sorted((n for n in self.nodes if n.role == "winch_drive"), key=lambda n: n.cable or 0)
        )

    @property
    def sensors(self) -> dict[Role, NodeLayout]:
        return {n.role: n for n in self.nodes if n.role != "winch_drive"}

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(n.node_id for n in self.nodes)

    def node(self, node_id: int) -> NodeLayout:
        for n in self.nodes:
            if n.node_id == node_id:
                return n
        raise KeyError(f"no node {node_id} on bus {self.name} ({self.path})")

    def role(self, role: Role) -> NodeLayout:
        for n in self.nodes:
            if n.role == role:
                return n
        raise KeyError(f"no {role} on bus {self.name} ({self.path})")

    def with_rated_torques(self, rated_n_m: Mapping[int, float]) -> BusLayout:
        """This layout with the per-mille torque scales of the given nodes (node id -> the
        rated torque in N m read from 0x6076) filled in.

        :raises ValueError: a rated torque that is not a positive finite number.
        """
        nodes = []
        for n in self.nodes:
            if n.node_id not in rated_n_m:
                nodes.append(n)
                continue
            rated = rated_n_m[n.node_id]
            if not (math.isfinite(rated) and rated > 0):
                raise ValueError(f"{n.label}: rated torque {rated} N m (0x6076): must be > 0")
            nodes.append(_node_with_rated(n, rated))
        return dataclasses.replace(self, nodes=tuple(nodes))


def _node_with_rated(node: NodeLayout, rated: float) -> NodeLayout:
    def fix(pdo: CompiledPdo) -> CompiledPdo:
        entries = tuple(
            dataclasses.replace(e, scale=e.scaling.factor(rated))
            if e.scaling is not None and e.scaling.rated_torque_from_device
            else e
            for e in pdo.entries
        )
        return dataclasses.replace(pdo, entries=entries, scales=tuple(e.scale for e in entries))

    tpdos = tuple(fix(p) for p in node.tpdos)
    rpdos = tuple(fix(p) for p in node.rpdos)
    return dataclasses.replace(node, tpdos=tpdos, rpdos=rpdos, signals=_signal_refs(tpdos, rpdos))


def _signal_refs(
    tpdos: tuple[CompiledPdo, ...], rpdos: tuple[CompiledPdo, ...]
) -> Mapping[str, SignalRef]:
    refs = {
        e.signal: SignalRef(pdo, k) for pdo in (*tpdos, *rpdos) for k, e in enumerate(pdo.entries)
    }
    return MappingProxyType(refs)


# --- compiling --------------------------------------------------------------------------------
def load_od(path: Path, node_id: int) -> ObjectDictionary:
    """An EDS or DCF file through canopen's EDS import, ``$NODEID`` resolved for *node_id*.

    :raises ValueError: the file is missing or canopen cannot read it (the message says why).
    """
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        od = canopen.import_od(str(path), node_id)
    except Exception as exc:  # canopen raises what its parsers raise (configparser, ValueError)
        why = clip(" ".join(str(exc).split()), 200)  # configparser's text spans lines
        raise ValueError(f"{path}: canopen cannot read it as EDS/DCF: {why}") from None
    od.node_id = node_id
    return od


def compile_bus(bus: BusFile, path: str | Path) -> BusLayout:
    """Compile *bus* (read from *path*, against which EDS paths are resolved).

    :raises ConfigError: every problem found, each naming the file, key path, value and what
        is allowed.
    """
    path = Path(path)
    problems: list[str] = []
    nodes = []
    for name, spec in bus.nodes.items():
        node = _compile_node(path, name, spec, problems)
        if node is not None:
            nodes.append(node)
    if problems:
        raise ConfigError(path, problems)
    return BusLayout(bus.name, path, bus.master_node_id, bus.sync_cob_id, tuple(nodes))


def load_bus_layout(path: str | Path) -> BusLayout:
    """:func:`~ppcdm_ctrl.model.bus_schema.load_bus_file`, then :func:`compile_bus`."""
    return compile_bus(load_bus_file(path), path)


def _compile_node(bus_path: Path, name: str, spec: NodeSpec, out: list[str]) -> NodeLayout | None:
    key = f"nodes.{name}"
    eds = eds_path_of(bus_path, spec.eds)
    try:
        od = load_od(eds, spec.node_id)
    except ValueError as exc:
        out.append(f"{key}.eds: value {spec.eds!r} is not allowed: {exc}")
        return None
    before = len(out)
    device_type = _default(od, 0x1000, 0)
    if isinstance(device_type, int) and device_type & 0xFFFF != spec.profile:
        out.append(
            f"{key}.profile: value {spec.profile} (0x{spec.profile:04X}) is not what {eds.name} "
            f"says: its device type 0x1000 is 0x{device_type:08X}, profile "
            f"{device_type & 0xFFFF} (the low 16 bits): is this the node's EDS?"
        )
    tpdos = tuple(
        p
        for i, pdo in enumerate(spec.tpdos)
        if (p := _compile_pdo(f"{key}.tpdos[{i}]", eds, od, spec, pdo, True, out)) is not None
    )
    rpdos = tuple(
        p
        for i, pdo in enumerate(spec.rpdos)
        if (p := _compile_pdo(f"{key}.rpdos[{i}]", eds, od, spec, pdo, False, out)) is not None
    )
    writes = _sdo_writes(key, eds, od, spec, out)
    signals = _signal_refs(tpdos, rpdos)
    if spec.role == "winch_drive":
        _check_failsafe_objects(key, eds, od, spec, signals, out)
        _check_sdo_leaves_failsafe_alone(key, spec, signals, out)
    if (
        any(
            o.scale is not None and o.scale.rated_torque_from_device
            for pdo in (*spec.tpdos, *spec.rpdos)
            for o in pdo.objects
        )
        and _variable(od, RATED_TORQUE, 0) is None
    ):
        out.append(
            f"{key}: rated_torque_n_m: from_device needs 0x6076 (motor rated torque), which "
            f"{eds.name} lacks: give the rated torque in N m instead"
        )
    if len(out) > before:
        return None
    return NodeLayout(
        name=name,
        node_id=spec.node_id,
        role=spec.role,
        cable=spec.cable,
        eds_path=eds,
        identity=spec.identity,
        profile=spec.profile,
        tpdos=tpdos,
        rpdos=rpdos,
        sdo_writes=writes,
        failsafe=spec.drive_failsafe if spec.role == "winch_drive" else None,
        signals=signals,
        od=od,
    )


def _variable(od: ObjectDictionary, index: int, sub: int) -> ODVariable | None:
    try:
        return od.get_variable(index, sub)
    except (KeyError, TypeError):
        return None


def _default(od: ObjectDictionary, index: int, sub: int) -> int | None:
    var = _variable(od, index, sub)
    value = getattr(var, "default", None) if var is not None else None
    return value if isinstance(value, int) else None


def _where(index: int, sub: int) -> str:
    return f"0x{index:04X}:{sub}"


def _compile_pdo(
    key: str,
    eds: Path,
    od: ObjectDictionary,
    spec: NodeSpec,
    pdo: PdoSpec,
    tx: bool,
    out: list[str],
) -> CompiledPdo | None:
    before = len(out)
    what = "TPDO" if tx else "RPDO"
    comm = (TPDO_COMM if tx else RPDO_COMM) + pdo.number - 1
    mapping = (TPDO_MAP if tx else RPDO_MAP) + pdo.number - 1
    if comm not in od or mapping not in od:
        out.append(
            f"{key}.number: value {pdo.number} is not allowed: {eds.name} has no {what}"
            f"{pdo.number} (0x{comm:04X} / 0x{mapping:04X})"
        )
        return None
    if pdo.mapping == "write":
        slots = [_variable(od, mapping, k) for k in range(0, len(pdo.objects) + 1)]
        fixed = [k for k, v in enumerate(slots) if v is None or "w" not in v.access_type]
        if fixed:
            out.append(
                f"{key}.mapping: value 'write' is not allowed: {eds.name} gives "
                f"{', '.join(_where(mapping, k) for k in fixed)} as missing or read-only (a fixed "
                f"mapping): use 'check' with the device's own mapping"
            )
    entries = []
    for j, obj in enumerate(pdo.objects):
        entry = _compile_object(f"{key}.objects[{j}]", eds, od, obj, tx, out)
        if entry is not None:
            entries.append(entry)
    if len(out) > before:
        return None
    bits = sum(e.bits for e in entries)
    if bits > MAX_PDO_BITS:
        sizes = ", ".join(f"{e.signal} {e.bits}" for e in entries)
        out.append(
            f"{key}.objects: {bits} bits ({sizes}) do not fit a PDO: at most {MAX_PDO_BITS} bits "
            "(8 bytes); split them over two PDOs"
        )
        return None
    cob = pdo_cob_id(pdo, spec.node_id, tx)
    assert cob is not None  # bus_problems refused auto beyond PDO 4
    return CompiledPdo(
        node_id=spec.node_id,
        tx=tx,
        number=pdo.number,
        cob_id=cob,
        transmission=pdo.transmission,
        write_mapping=pdo.mapping == "write",
        entries=tuple(entries),
        codec=struct.Struct("<" + "".join(e.code for e in entries)),
        scales=tuple(e.scale for e in entries),
        offsets=tuple(e.offset for e in entries),
    )


def _compile_object(
    key: str, eds: Path, od: ObjectDictionary, obj: MappedObject, tx: bool, out: list[str]
) -> MappedEntry | None:
    where = _where(obj.index, obj.sub)
    var = _variable(od, obj.index, obj.sub)
    if var is None:
        out.append(
            f"{key}.index: object {where} ({obj.signal}) is not in {eds.name}: map an object "
            "the device has (see its EDS)"
        )
        return None
    if not var.pdo_mappable:
        out.append(
            f"{key}.index: object {where} ({var.name}) is not PDO-mappable in {eds.name} "
            "(PDOMapping=0)"
        )
        return None
    need = "r" if tx else "w"
    if need not in var.access_type:
        out.append(
            f"{key}.index: object {where} ({var.name}) is {var.access_type} in {eds.name}; a "
            f"{'TPDO' if tx else 'RPDO'} needs it {'readable' if tx else 'writable'}"
        )
        return None
    dtype = var.data_type if var.data_type is not None else 0
    code = STRUCT_CODES.get(dtype)
    if code is None:
        out.append(
            f"{key}.index: object {where} ({var.name}) has data type 0x{dtype:04X}, "
            "which is not mapped here: use an 8/16/32/64-bit integer or REAL32/REAL64 object"
        )
        return None
    sig = SIGNALS[obj.signal]
    if sig.dimension == "raw":
        scale, offset = 1.0, 0.0
    else:
        assert obj.scale is not None  # bus_problems required it
        scale, offset = obj.scale.factor(), obj.scale.offset
        # 0 (an underflow of tiny factors) or inf; NaN only while 0x6076 is still to be read
        if scale == 0.0 or not (math.isfinite(scale) or obj.scale.rated_torque_from_device):
            out.append(
                f"{key}.scale: gives {scale} SI units per count: a scale must be finite and not 0"
            )
            return None
    return MappedEntry(obj.signal, obj.index, obj.sub, dtype, code, scale, offset, obj.scale)


def _sdo_writes(
    key: str, eds: Path, od: ObjectDictionary, spec: NodeSpec, out: list[str]
) -> tuple[SdoValue, ...]:
    writes = []
    if spec.heartbeat_ms is not None:
        writes.append(
            (f"{key}.heartbeat_ms", PRODUCER_HEARTBEAT, 0, spec.heartbeat_ms, "producer heartbeat")
        )
    for i, w in enumerate(spec.sdo):
        writes.append(
            (f"{key}.sdo[{i}]", w.index, w.sub, w.value, w.name or _where(w.index, w.sub))
        )
    done = []
    for where_key, index, sub, value, name in writes:
        var = _variable(od, index, sub)
        if var is None:
            out.append(f"{where_key}: object {_where(index, sub)} is not in {eds.name}")
            continue
        if "w" not in var.access_type:
            out.append(
                f"{where_key}: object {_where(index, sub)} ({var.name}) is {var.access_type} in "
                f"{eds.name}: it cannot be written"
            )
            continue
        low, high = _range(var.data_type or 0)
        if not low <= value <= high:
            out.append(
                f"{where_key}.value: value {value} is not allowed: {_where(index, sub)} "
                f"({var.name}) holds {low}..{high}"
            )
            continue
        done.append(SdoValue(index, sub, value, name))
    return tuple(done)


def _range(data_type: int) -> tuple[int | float, int | float]:
    code = STRUCT_CODES.get(data_type)
    if code is None or code in "fd":
        return -math.inf, math.inf
    bits = 8 * struct.calcsize(code)
    if code.islower():
        return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1
    return 0, 2**bits - 1


def _check_failsafe_objects(
    key: str,
    eds: Path,
    od: ObjectDictionary,
    spec: NodeSpec,
    signals: Mapping[str, SignalRef],
    out: list[str],
) -> None:
    fs = spec.drive_failsafe
    needed = [
        (HEARTBEAT_CONSUMER, fs.consumer_sub, "failsafe.consumer_sub", "heartbeat consumer", "")
    ]
    if fs.abort_connection_option is not None:
        needed.append(
            (
                ABORT_CONNECTION_OPTION,
                0,
                "failsafe.abort_connection_option",
                "abort connection option",
                "null",
            )
        )
    if fs.quick_stop_option is not None:
        needed.append(
            (QUICK_STOP_OPTION, 0, "failsafe.quick_stop_option", "quick stop option", "null")
        )
        needed.append(
            (
                QUICK_STOP_DECELERATION,
                0,
                "failsafe.quick_stop_option",
                "quick stop deceleration",
                "null",
            )
        )
    ref = signals.get("controlword")
    if ref is not None and fs.rpdo_deadline:
        comm = ref.pdo.comm_index
        what = f"the RPDO{ref.pdo.number} deadline (event timer)"
        needed.append((comm, RPDO_EVENT_TIMER_SUB, "failsafe.rpdo_deadline", what, "false"))
    for index, sub, where_key, what, off in needed:
        var = _variable(od, index, sub)
        if var is None or "w" not in var.access_type:
            how = f" (if the drive really lacks it, say {where_key}: {off})" if off else ""
            out.append(
                f"{key}.{where_key}: the drive-side fail-safe writes {what} {_where(index, sub)}, "
                f"which {eds.name} {'lacks' if var is None else 'gives as read-only'}: a drive "
                f"must stop by itself when the master is lost{how}"
            )


def _check_sdo_leaves_failsafe_alone(
    key: str, spec: NodeSpec, signals: Mapping[str, SignalRef], out: list[str]
) -> None:
    """An SDO write to an object the fail-safe set-up writes after it would be overwritten
    without a word: refused, pointing at ``failsafe``."""
    fs = spec.drive_failsafe
    managed = {(HEARTBEAT_CONSUMER, fs.consumer_sub): "failsafe.consumer_sub"}
    if fs.abort_connection_option is not None:
        managed[(ABORT_CONNECTION_OPTION, 0)] = "failsafe.abort_connection_option"
    if fs.quick_stop_option is not None:
        managed[(QUICK_STOP_OPTION, 0)] = "failsafe.quick_stop_option"
        managed[(QUICK_STOP_DECELERATION, 0)] = "the rig file (controller.limits)"
    ref = signals.get("controlword")
    if ref is not None and fs.rpdo_deadline:
        managed[(ref.pdo.comm_index, RPDO_EVENT_TIMER_SUB)] = "the rig file (the RPDO deadline)"
    for i, w in enumerate(spec.sdo):
        owner = managed.get((w.index, w.sub))
        if owner is not None:
            out.append(
                f"{key}.sdo[{i}]: object {_where(w.index, w.sub)} is written by the drive "
                f"fail-safe set-up ({owner} sets it): not allowed here"
            )


# --- a rig file's bus -------------------------------------------------------------------------
def rig_bus_layout(rig: Rig, rig_path: str | Path) -> BusLayout:
    """The compiled bus of a rig file (``hal.bus_file`` or the shipped scale rig), checked
    against what the rig file asks of it (:func:`rig_bus_problems`).

    :raises ConfigError: naming the bus file (its own problems) or the rig file.
    """
    layout = load_bus_layout(bus_file_of(rig_path, rig.hal.bus_file))
    problems = rig_bus_problems(rig, layout)
    if problems:
        raise ConfigError(rig_path, problems)
    return layout


def rig_bus_problems(rig: Rig, layout: BusLayout) -> list[str]:
    """What the rig file needs that the bus does not give: target velocity on every drive for
    the velocity tension loop, heartbeats frequent enough for ``hal.heartbeat_timeout_s``."""
    out = []
    if rig.controller.tension_loop.mode == "velocity":
        for d in layout.drives:
            if "target_velocity" not in d.signals:
                out.append(
                    f"controller.tension_loop.mode: value 'velocity' needs target_velocity in an "
                    f"RPDO of every drive; {d.label} in {layout.path} has none"
                )
    timeout_ms = 1000 * rig.hal.heartbeat_timeout_s
    for d in layout.drives:
        period = next((w.value for w in d.sdo_writes if w.index == PRODUCER_HEARTBEAT), None)
        if period is None:
            period = _default(d.od, PRODUCER_HEARTBEAT, 0)
        if period is not None and not 0 < 2.5 * period <= timeout_ms:
            out.append(
                f"hal.heartbeat_timeout_s: value {rig.hal.heartbeat_timeout_s} is not allowed "
                f"with {d.label} beating every {period} ms (0x1017): the timeout must cover 2.5 "
                "heartbeats (and a period of 0 sends none)"
            )
    if rig.hal.backend == "can" and layout.master_node_id in layout.node_ids:
        out.append(f"{layout.path}: master_node_id {layout.master_node_id} is a node of the bus")
    return out
