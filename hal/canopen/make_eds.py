"""The rig's EDS files, generated from the bus profile (``python -m hal.canopen.make_eds``).

One EDS per device kind (``config/bus/eds/<kind>.eds``, which ``config/bus/scale_rig.yaml``
references): the CiA 301 communication objects (device type, error register, COB-ID SYNC,
heartbeat producer, identity, the PDO communication and mapping parameters with the defaults
of :mod:`hal.canopen.profile`'s ``PdoLayout``\\ s) and the application objects (the CiA 402
drive objects; the sensors' value objects), their data types taken from the layouts' struct
formats. COB-IDs are written ``$NODEID+0x...`` so one
file serves the three drives; :func:`load_od` resolves them for a node id.

The files are written by canopen's own EDS writer; ``canopen.export_od`` is that writer without
its ``file_info`` argument, which stamps the current date into ``[FileInfo]``; this module passes
fixed file info instead, so the output is reproducible and a test can check that the files on
disk are what the generator produces.
"""

from __future__ import annotations

import io
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import canopen
from canopen.objectdictionary import ObjectDictionary, ODArray, ODRecord, ODVariable, datatypes
from canopen.objectdictionary.eds import export_eds

from hal.canopen import profile as p
from hal.canopen.profile import PdoLayout
from ppcdm_ctrl.model.shipped import config_dir

EDS_DIR = config_dir() / "bus" / "eds"  # beside the bus files that reference them

DRIVE_KIND = "winch_drive"
SENSOR_KIND = {
    p.INCLINOMETER_ID: "inclinometer",
    p.LOAD_CELL_ID: "load_cell",
    p.SHIP_MOTION_ID: "ship_motion",
    p.CRANE_ENCODER_ID: "crane_encoder",
}
KINDS = (DRIVE_KIND, *SENSOR_KIND.values())
_DEVICE_TYPE_KEY = {DRIVE_KIND: "drive"}  # profile.DEVICE_TYPE's key where it differs
_PRODUCT_NAME = {
    DRIVE_KIND: "ppcdm winch drive (CiA 402)",
    "inclinometer": "ppcdm swing inclinometer (CiA 410-style)",
    "load_cell": "ppcdm load-cell amplifier, 4 channels",
    "ship_motion": "ppcdm ship-motion sensor",
    "crane_encoder": "ppcdm crane joint encoder",
}
VENDOR_ID = 0x00000000  # no CiA vendor id: a software rig
REVISION = 0x00010000
FILE_INFO = {  # fixed, so the files are reproducible; bump FileRevision when the profile changes
    "FileVersion": "1",
    "FileRevision": "2",
    "EdsVersion": "4.0",
    "CreationDate": "01-01-2025",
    "CreationTime": "12:00AM",
    "ModificationDate": "01-01-2025",
    "ModificationTime": "12:00AM",
    "CreatedBy": "hal.canopen.make_eds",
    "ModifiedBy": "hal.canopen.make_eds",
}

PDO_NOT_VALID = 1 << 31  # COB-ID bit 31: PDO does not exist / not valid
TRANSMISSION_SYNC = 1  # synchronous, every SYNC
TRANSMISSION_EVENT = 0xFF  # event-driven (device profile specific)

_STRUCT_TYPE = {
    "b": datatypes.INTEGER8,
    "B": datatypes.UNSIGNED8,
    "h": datatypes.INTEGER16,
    "H": datatypes.UNSIGNED16,
    "i": datatypes.INTEGER32,
    "I": datatypes.UNSIGNED32,
}

# application objects: name, unit, physical unit per count (the profile's scales)
_POSITION_SCALE_RAD = 2 * math.pi / p.ENCODER_COUNTS_PER_REV
_APP_OBJECTS: dict[int, tuple[str, str, float]] = {
    p.CONTROLWORD: ("Controlword", "", 1.0),
    p.STATUSWORD: ("Statusword", "", 1.0),
    p.MODES_OF_OPERATION: ("Modes of operation", "", 1.0),
    p.MODES_DISPLAY: ("Modes of operation display", "", 1.0),
    p.POSITION_ACTUAL: ("Position actual value", "rad", _POSITION_SCALE_RAD),
    p.VELOCITY_ACTUAL: ("Velocity actual value", "rad/s", p.VELOCITY_SCALE_RAD_S),
    p.TARGET_TORQUE: ("Target torque", "N m", p.TORQUE_SCALE_N_M),
    p.TORQUE_ACTUAL: ("Torque actual value", "N m", p.TORQUE_SCALE_N_M),
    p.RATED_TORQUE: ("Motor rated torque", "N m", 1e-3),
    p.TARGET_VELOCITY: ("Target velocity", "rad/s", p.VELOCITY_SCALE_RAD_S),
    p.ERROR_CODE: ("Error code", "", 1.0),
    p.SLOPE_LONG: ("Slope long", "deg", p.ANGLE_SCALE_DEG),
    p.SLOPE_LAT: ("Slope lateral", "deg", p.ANGLE_SCALE_DEG),
}
_APP_ARRAYS: dict[int, tuple[str, tuple[tuple[str, str, float], ...]]] = {
    p.LOAD_VALUES: (
        "Load values",
        tuple((n, "N", p.LOAD_SCALE_N) for n in ("Cable I", "Cable II", "Cable III", "Lift")),
    ),
    p.SHIP_VALUES: (
        "Ship motion",
        (
            ("Roll", "deg", p.SHIP_SCALE_DEG),
            ("Pitch", "deg", p.SHIP_SCALE_DEG),
            ("Roll rate", "deg/s", p.SHIP_SCALE_DEG),
            ("Pitch rate", "deg/s", p.SHIP_SCALE_DEG),
        ),
    ),
    p.CRANE_VALUES: (
        "Crane joints",
        (
            ("Hoist length", "m", p.HOIST_SCALE_M),
            ("Slew", "deg", p.CRANE_ANGLE_SCALE_DEG),
            ("Luff", "deg", p.CRANE_ANGLE_SCALE_DEG),
        ),
    ),
}
SUPPORTED_DRIVE_MODES = 0x6502  # CiA 402: bit (mode - 1) set per supported cyclic mode


# --- which layouts a node has -----------------------------------------------------------------
def kind_of(node_id: int) -> str:
    """The device kind (EDS name) of a node id of the rig."""
    if node_id in p.DRIVE_IDS:
        return DRIVE_KIND
    try:
        return SENSOR_KIND[node_id]
    except KeyError:
        raise ValueError(f"node {node_id} is not on the rig's bus (ids {p.ALL_IDS})") from None


def rpdo_layouts(node_id: int) -> tuple[PdoLayout, ...]:
    """The node's RPDOs, RPDO1 first (drives: controlword + targets, modes of operation)."""
    if node_id in p.DRIVE_IDS:
        return (p.drive_rpdo1(node_id), p.drive_rpdo2(node_id))
    kind_of(node_id)
    return ()


def tpdo_layouts(node_id: int) -> tuple[PdoLayout, ...]:
    """The node's TPDOs, TPDO1 first."""
    if node_id in p.DRIVE_IDS:
        return (p.drive_tpdo1(node_id), p.drive_tpdo2(node_id))
    kind_of(node_id)
    return (p.SENSOR_TPDOS[node_id],)


def transmission_type(node_id: int, layout: PdoLayout) -> int:
    """Default transmission type (0x1400/0x1800 sub 2) of one of the node's PDOs."""
    if node_id in p.DRIVE_IDS:
        if layout.name == "tpdo2":
            return p.POSITION_EVERY_N_SYNC
        if layout.name == "rpdo2":
            return TRANSMISSION_EVENT
    return TRANSMISSION_SYNC


def layout_data_types(layout: PdoLayout) -> list[int]:
    """CANopen data type of each mapped object, from the layout's struct format.

    :raises ValueError: when the format and the mapped bit lengths disagree.
    """
    codes = layout.fmt.lstrip("<")
    if len(codes) != len(layout.objects):
        raise ValueError(f"{layout.name}: format {layout.fmt!r} has not one code per object")
    types = []
    for code, (index, sub, bits) in zip(codes, layout.objects, strict=True):
        dtype = _STRUCT_TYPE[code]
        if 8 * ODVariable.STRUCT_TYPES[dtype].size != bits:
            raise ValueError(
                f"{layout.name}: 0x{index:04X}:{sub} is {bits} bits but format code {code!r}"
            )
        types.append(dtype)
    return types


# --- building the object dictionaries ---------------------------------------------------------
def _var(
    name: str,
    index: int,
    sub: int,
    dtype: int,
    access: str,
    default: int | str | None = None,
    pdo: bool = False,
    unit: str = "",
    factor: float = 1.0,
) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type = dtype
    v.access_type = access
    v.pdo_mappable = pdo
    if isinstance(default, str) and "$NODEID" in default:  # a COB-ID relative to the node id
        # canopen's EDS reader and writer keep the text in this attribute, undeclared on the class
        v.default_raw = default  # type: ignore[attr-defined]
        v.relative = True
    elif default is not None:
        # canopen annotates default as Optional[int]; a VISIBLE_STRING's default is its text
        v.default = default  # type: ignore[assignment]
    v.unit = unit
    v.factor = factor
    return v


def _record(
    cls: type[ODRecord] | type[ODArray], name: str, index: int, subs: list[ODVariable]
) -> ODRecord | ODArray:
    r = cls(name, index)
    highest = max(v.subindex for v in subs)
    r.add_member(
        _var("Highest sub-index supported", index, 0, datatypes.UNSIGNED8, "const", highest)
    )
    for v in subs:
        r.add_member(v)
    return r


def _pdo_objects(od: ObjectDictionary, node_id: int, layouts, com: int, mapping: int, tx: bool):
    for k, layout in enumerate(layouts):
        base = layout.cob_id - node_id
        what = "TPDO" if tx else "RPDO"
        name = f"{what}{k + 1}"
        com_subs = [
            _var(
                f"COB-ID used by {what}",
                com + k,
                1,
                datatypes.UNSIGNED32,
                "rw",
                f"$NODEID+0x{base:X}",
            ),
            _var(
                "Transmission type",
                com + k,
                2,
                datatypes.UNSIGNED8,
                "rw",
                transmission_type(node_id, layout),
            ),
        ]
        if not tx:  # CiA 301: an RPDO's event timer is its deadline (timeout) monitor
            com_subs.append(
                _var("Event timer", com + k, p.RPDO_EVENT_TIMER_SUB, datatypes.UNSIGNED16, "rw", 0)
            )
        od.add_object(_record(ODRecord, f"{name} communication parameter", com + k, com_subs))
        entries = layout.mapping_entries()
        m = ODRecord(f"{name} mapping parameter", mapping + k)
        m.add_member(
            _var(
                "Number of mapped objects", mapping + k, 0, datatypes.UNSIGNED8, "rw", len(entries)
            )
        )
        for j, e in enumerate(entries):
            m.add_member(
                _var(f"Mapped object {j + 1}", mapping + k, j + 1, datatypes.UNSIGNED32, "rw", e)
            )
        od.add_object(m)


def _app_objects(od: ObjectDictionary, node_id: int) -> None:
    """The application objects the node's PDOs map, with types from the layouts."""
    found: dict[tuple[int, int], tuple[int, str]] = {}
    for layout in rpdo_layouts(node_id):
        for (index, sub, _), dtype in zip(layout.objects, layout_data_types(layout), strict=True):
            found[(index, sub)] = (dtype, "rww")
    for layout in tpdo_layouts(node_id):
        for (index, sub, _), dtype in zip(layout.objects, layout_data_types(layout), strict=True):
            found[(index, sub)] = (dtype, "ro")
    if node_id in p.DRIVE_IDS:
        found[(p.MODES_DISPLAY, 0)] = (datatypes.INTEGER8, "ro")
        found[(p.ERROR_CODE, 0)] = (datatypes.UNSIGNED16, "ro")
    defaults = {p.MODES_OF_OPERATION: p.MODE_CSV, p.MODES_DISPLAY: p.MODE_CSV}
    for index in sorted({i for i, _ in found}):
        if index in _APP_ARRAYS:
            name, subs = _APP_ARRAYS[index]
            members = []
            types = set()
            for s, (sub_name, unit, factor) in enumerate(subs, start=1):
                dtype, access = found[(index, s)]
                types.add(dtype)
                members.append(_var(sub_name, index, s, dtype, access, 0, True, unit, factor))
            cls = ODArray if len(types) == 1 else ODRecord
            od.add_object(_record(cls, name, index, members))
        else:
            name, unit, factor = _APP_OBJECTS[index]
            dtype, access = found[(index, 0)]
            default = defaults.get(index, 0)
            od.add_object(_var(name, index, 0, dtype, access, default, True, unit, factor))
    if node_id in p.DRIVE_IDS:
        name, unit, factor = _APP_OBJECTS[p.RATED_TORQUE]
        od.add_object(
            _var(
                name,
                p.RATED_TORQUE,
                0,
                datatypes.UNSIGNED32,
                "rw",
                p.RATED_TORQUE_MNM,
                False,
                unit,
                factor,
            )
        )
        _drive_failsafe_objects(od)
        modes = (1 << (p.MODE_CSV - 1)) | (1 << (p.MODE_CST - 1))
        od.add_object(
            _var(
                "Supported drive modes", SUPPORTED_DRIVE_MODES, 0, datatypes.UNSIGNED32, "ro", modes
            )
        )


def _drive_failsafe_objects(od: ObjectDictionary) -> None:
    """Heartbeat consumer (off until the master writes its entry), abort connection option,
    quick stop option and deceleration, with the rig's safe defaults (profile.py)."""
    consumer = [
        _var("Consumer heartbeat time 1", p.HEARTBEAT_CONSUMER, 1, datatypes.UNSIGNED32, "rw", 0)
    ]
    od.add_object(_record(ODArray, "Consumer heartbeat time", p.HEARTBEAT_CONSUMER, consumer))
    i16 = datatypes.INTEGER16
    for index, name, default in (
        (p.ABORT_CONNECTION_OPTION, "Abort connection option code", p.ABORT_QUICK_STOP),
        (p.QUICK_STOP_OPTION, "Quick stop option code", p.QUICK_STOP_RAMP_THEN_DISABLED),
    ):
        od.add_object(_var(name, index, 0, i16, "rw", default))
    od.add_object(
        _var(
            "Quick stop deceleration",
            p.QUICK_STOP_DECELERATION,
            0,
            datatypes.UNSIGNED32,
            "rw",
            p.QUICK_STOP_DECEL_MRAD_S2,
            unit="rad/s^2",
            factor=1e-3,
        )
    )


def _representative_id(kind: str) -> int:
    if kind == DRIVE_KIND:
        return p.DRIVE_IDS[0]
    for node_id, k in SENSOR_KIND.items():
        if k == kind:
            return node_id
    raise ValueError(f"unknown device kind {kind!r}; kinds: {', '.join(KINDS)}")


def build_od(kind: str) -> ObjectDictionary:
    """The object dictionary of one device kind, as the generator builds it."""
    node_id = _representative_id(kind)
    od = ObjectDictionary()
    info = od.device_information
    info.vendor_name = "ppcdm"
    info.vendor_number = VENDOR_ID
    info.product_name = _PRODUCT_NAME[kind]
    info.product_number = KINDS.index(kind) + 1
    info.revision_number = REVISION
    info.simple_boot_up_slave = True
    info.simple_boot_up_master = False
    info.granularity = 8
    info.dynamic_channels_supported = False
    info.group_messaging = False
    # canopen 2.4 annotates these two Optional[bool]; its EDS reader parses them as int (counts)
    info.nr_of_RXPDO = len(rpdo_layouts(node_id))  # type: ignore[assignment]
    info.nr_of_TXPDO = len(tpdo_layouts(node_id))  # type: ignore[assignment]
    info.LSS_supported = False
    info.allowed_baudrates = {500_000, 1_000_000}
    od.comments = (
        f"{_PRODUCT_NAME[kind]}: the rig's {kind} node.\n"
        "Generated from hal/canopen/profile.py by python -m hal.canopen.make_eds; do not edit."
    )
    u8, u16, u32 = datatypes.UNSIGNED8, datatypes.UNSIGNED16, datatypes.UNSIGNED32
    od.add_object(
        _var("Device type", 0x1000, 0, u32, "ro", p.DEVICE_TYPE[_DEVICE_TYPE_KEY.get(kind, kind)])
    )
    od.add_object(_var("Error register", 0x1001, 0, u8, "ro", 0, True))
    od.add_object(_var("COB-ID SYNC", 0x1005, 0, u32, "ro", p.SYNC_COB_ID))
    od.add_object(
        _var(
            "Manufacturer device name",
            0x1008,
            0,
            datatypes.VISIBLE_STRING,
            "const",
            _PRODUCT_NAME[kind],
        )
    )
    od.add_object(_var("Producer heartbeat time", 0x1017, 0, u16, "rw", p.HEARTBEAT_PERIOD_MS))
    identity = [
        _var("Vendor-ID", 0x1018, 1, u32, "ro", VENDOR_ID),
        _var("Product code", 0x1018, 2, u32, "ro", KINDS.index(kind) + 1),
        _var("Revision number", 0x1018, 3, u32, "ro", REVISION),
        _var("Serial number", 0x1018, 4, u32, "ro", 0),
    ]
    od.add_object(_record(ODRecord, "Identity object", 0x1018, identity))
    _pdo_objects(od, node_id, rpdo_layouts(node_id), 0x1400, 0x1600, tx=False)
    _pdo_objects(od, node_id, tpdo_layouts(node_id), 0x1800, 0x1A00, tx=True)
    _app_objects(od, node_id)
    return od


def eds_text(kind: str) -> str:
    """The EDS file of one device kind, as text."""
    buf = io.StringIO()
    export_eds(build_od(kind), buf, file_info={"FileName": f"{kind}.eds", **FILE_INFO})
    return buf.getvalue()


def eds_path(kind: str) -> Path:
    if kind not in KINDS:
        raise ValueError(f"unknown device kind {kind!r}; kinds: {', '.join(KINDS)}")
    return EDS_DIR / f"{kind}.eds"


def load_od(kind: str, node_id: int | None = None) -> ObjectDictionary:
    """Import a kind's EDS from disk (``canopen.import_od``) for one node.

    *node_id* resolves the ``$NODEID`` COB-IDs; a sensor kind defaults to its profile id, a
    drive needs it (the EDS serves drives 1..3).

    :raises ValueError: unknown kind, or a drive without a node id.
    """
    path = eds_path(kind)
    if node_id is None:
        if kind == DRIVE_KIND:
            raise ValueError(f"a {kind} EDS serves nodes {p.DRIVE_IDS}: give node_id")
        node_id = _representative_id(kind)
    od = canopen.import_od(str(path), node_id)
    od.node_id = node_id
    return od


def load_node_od(node_id: int) -> ObjectDictionary:
    """The object dictionary of one node of the rig, from the EDS on disk."""
    return load_od(kind_of(node_id), node_id)


def write_all(directory: Path = EDS_DIR) -> list[Path]:
    """(Re)generate every EDS file into *directory*."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for kind in KINDS:
        path = directory / f"{kind}.eds"
        path.write_text(eds_text(kind))
        written.append(path)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    directory = Path(args[0]) if args else EDS_DIR
    for path in write_all(directory):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
