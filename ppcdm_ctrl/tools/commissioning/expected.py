"""What should answer on the bus: the rig's nodes, identities, PDOs and scaling, as the
commissioning commands compare and decode them.

:class:`ExpectedRig` is the one shape :mod:`.check` and :mod:`.monitor` read. It is built from
the rig's layout by :func:`expected_rig`; the source is this module's only tie to where the
layout lives (today :mod:`hal.canopen.profile` and the EDS files beside it; the bus file's
compiled layout when it exists), so swapping the source changes nothing else.

Names follow the bus file's vocabulary: a node's ``role`` (``winch_drive``, ``inclinometer``,
``load_cell``, ``ship_motion``, ``crane_encoder``) and each mapped object's ``signal``
(``statusword``, ``position``, ``theta_x``, ``tension_1``, ...). ``factor`` is SI per count
(rad, rad/s, N m, N, m); NaN where it depends on a value read from the device (a drive's rated
torque, 0x6076).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Literal

from ppcdm_ctrl.model.params import Rig

Dimension = Literal["raw", "angle", "angular_velocity", "torque", "force", "length"]
RATED_TORQUE = 0x6076  # CiA 402 motor rated torque, mN m
HEARTBEAT_PRODUCER = 0x1017
_STRUCT_CODE = {(8, True): "b", (8, False): "B", (16, True): "h", (16, False): "H",
                (32, True): "i", (32, False): "I"}  # fmt: skip


@dataclass(frozen=True)
class MappedField:
    """One object in a PDO: the signal it carries, where it lives, how it decodes."""

    signal: str
    index: int
    sub: int
    bits: int
    signed: bool
    dimension: Dimension
    factor: float = 1.0  # SI per count; NaN: needs the rated torque read from the device
    offset: float = 0.0
    per_mille_rated: bool = False  # torque in per mille of 0x6076

    @property
    def entry(self) -> int:
        """The 32-bit mapping entry (index << 16 | sub << 8 | bits)."""
        return (self.index << 16) | (self.sub << 8) | self.bits


@dataclass(frozen=True)
class ExpectedPdo:
    """One TPDO (``tx``: the node sends it) or RPDO (``rx``: the master sends it)."""

    direction: Literal["tx", "rx"]
    number: int  # 1-based: TPDO1 is 0x1800 / 0x1A00
    cob_id: int
    transmission: int
    fields: tuple[MappedField, ...]
    mapping: Literal["write", "check"] = "check"

    @property
    def name(self) -> str:
        return f"{'TPDO' if self.direction == 'tx' else 'RPDO'}{self.number}"

    @property
    def comm_index(self) -> int:
        return (0x1800 if self.direction == "tx" else 0x1400) + self.number - 1

    @property
    def map_index(self) -> int:
        return self.comm_index + 0x200

    def entries(self) -> list[int]:
        return [f.entry for f in self.fields]

    def codec(self) -> struct.Struct | None:
        """The payload's struct (None when a field is not a whole number of bytes we know)."""
        codes = [_STRUCT_CODE.get((f.bits, f.signed)) for f in self.fields]
        if None in codes:
            return None
        return struct.Struct("<" + "".join(c for c in codes if c is not None))


@dataclass(frozen=True)
class ExpectedNode:
    """One node as the rig's layout describes it."""

    name: str
    node_id: int
    role: str
    vendor_id: int
    product_code: int
    revision: int | None  # None: not checked
    profile: int  # low 16 bits of 0x1000
    heartbeat_ms: int | None  # 0x1017 the node should produce (None: not checked)
    pdos: tuple[ExpectedPdo, ...]
    rated_torque_mnm: int | None = None  # 0x6076 expected (None: read, not compared)
    reads_rated_torque: bool = False  # the drive's torque scale needs 0x6076


@dataclass(frozen=True)
class ExpectedRig:
    """The rig's nodes and its SYNC COB-ID; where the description came from."""

    source: str
    nodes: tuple[ExpectedNode, ...]
    sync_cob_id: int = 0x080

    def node(self, node_id: int) -> ExpectedNode:
        return next(n for n in self.nodes if n.node_id == node_id)


def expected_rig(rig: Rig) -> ExpectedRig:
    """The rig file's nodes as the commissioning commands compare and decode them."""
    return _from_profile(rig)


# --- today's source: hal.canopen.profile and its EDS files ---------------------------------------
def _from_profile(rig: Rig) -> ExpectedRig:
    from hal.canopen import profile as p
    from hal.canopen.make_eds import kind_of, load_node_od, rpdo_layouts, tpdo_layouts
    from hal.canopen.make_eds import transmission_type as tt

    deg = math.pi / 180.0
    # (index, sub) -> (signal, dimension, SI per count); per node role where it differs
    common = {
        (p.STATUSWORD, 0): ("statusword", "raw", 1.0),
        (p.CONTROLWORD, 0): ("controlword", "raw", 1.0),
        (p.MODES_OF_OPERATION, 0): ("mode", "raw", 1.0),
        (p.TORQUE_ACTUAL, 0): ("torque", "torque", p.TORQUE_SCALE_N_M),
        (p.TARGET_TORQUE, 0): ("target_torque", "torque", p.TORQUE_SCALE_N_M),
        (p.VELOCITY_ACTUAL, 0): ("velocity", "angular_velocity", p.VELOCITY_SCALE_RAD_S),
        (p.TARGET_VELOCITY, 0): ("target_velocity", "angular_velocity", p.VELOCITY_SCALE_RAD_S),
        (p.POSITION_ACTUAL, 0): ("position", "angle", 2 * math.pi / p.ENCODER_COUNTS_PER_REV),
        (p.SLOPE_LONG, 0): ("theta_x", "angle", p.ANGLE_SCALE_DEG * deg),
        (p.SLOPE_LAT, 0): ("theta_y", "angle", p.ANGLE_SCALE_DEG * deg),
        (p.LOAD_VALUES, 1): ("tension_1", "force", p.LOAD_SCALE_N),
        (p.LOAD_VALUES, 2): ("tension_2", "force", p.LOAD_SCALE_N),
        (p.LOAD_VALUES, 3): ("tension_3", "force", p.LOAD_SCALE_N),
        (p.LOAD_VALUES, 4): ("lift_tension", "force", p.LOAD_SCALE_N),
        (p.SHIP_VALUES, 1): ("roll", "angle", p.SHIP_SCALE_DEG * deg),
        (p.SHIP_VALUES, 2): ("pitch", "angle", p.SHIP_SCALE_DEG * deg),
        (p.SHIP_VALUES, 3): ("roll_rate", "angular_velocity", p.SHIP_SCALE_DEG * deg),
        (p.SHIP_VALUES, 4): ("pitch_rate", "angular_velocity", p.SHIP_SCALE_DEG * deg),
        (p.CRANE_VALUES, 1): ("hoist", "length", p.HOIST_SCALE_M),
        (p.CRANE_VALUES, 2): ("slew", "angle", p.CRANE_ANGLE_SCALE_DEG * deg),
        (p.CRANE_VALUES, 3): ("luff", "angle", p.CRANE_ANGLE_SCALE_DEG * deg),
    }

    def pdo(nid: int, direction: Literal["tx", "rx"], number: int, layout) -> ExpectedPdo:
        fields = []
        for (index, sub, bits), code in zip(layout.objects, layout.fmt.lstrip("<"), strict=True):
            signal, dim, factor = common[(index, sub)]
            fields.append(MappedField(signal, index, sub, bits, code.islower(), dim, factor))
        return ExpectedPdo(direction, number, layout.cob_id, tt(nid, layout), tuple(fields))

    nodes = []
    for nid in p.ALL_IDS:
        kind = kind_of(nid)
        info = load_node_od(nid).device_information
        device_type = p.DEVICE_TYPE["drive" if nid in p.DRIVE_IDS else kind]
        pdos = [pdo(nid, "tx", k, lay) for k, lay in enumerate(tpdo_layouts(nid), start=1)]
        pdos += [pdo(nid, "rx", k, lay) for k, lay in enumerate(rpdo_layouts(nid), start=1)]
        drive = nid in p.DRIVE_IDS
        nodes.append(
            ExpectedNode(
                name=f"{kind}_{p.DRIVE_IDS.index(nid) + 1}" if drive else kind,
                node_id=nid,
                role=kind,
                vendor_id=int(info.vendor_number or 0),
                product_code=int(info.product_number or 0),
                revision=None if info.revision_number is None else int(info.revision_number),
                profile=device_type & 0xFFFF,
                heartbeat_ms=p.HEARTBEAT_PERIOD_MS,
                pdos=tuple(pdos),
                rated_torque_mnm=p.RATED_TORQUE_MNM if drive else None,
            )
        )
    return ExpectedRig("hal/canopen/profile.py", tuple(nodes), p.SYNC_COB_ID)
