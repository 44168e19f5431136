"""What should answer on the bus: the rig's nodes, identities, PDOs and scaling, as the
commissioning commands compare and decode them.

:class:`ExpectedRig` is the one shape :mod:`.check` and :mod:`.monitor` read. :func:`expected_rig`
builds it from the rig file's bus file compiled against its EDS files
(:func:`hal.canopen.bus_layout.rig_bus_layout`, as the master and ``ppcdm check-config`` read
it); this module is the commands' only tie to that layout.

Names are the bus file's: a node's name and ``role``, each mapped object's ``signal``.
``factor`` is SI per count (rad, rad/s, N m, N, m); for a torque in per mille of the rated
torque read from the device (``rated_torque_n_m: from_device``) it is NaN, and
``per_rated_n_m`` (SI per count per N m of rated torque) gives it once 0x6076 is read.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from hal.canopen.bus_layout import BusLayout, CompiledPdo, NodeLayout, rig_bus_layout
from ppcdm_ctrl.model.bus_schema import SIGNALS
from ppcdm_ctrl.model.params import Rig

Dimension = Literal["raw", "angle", "angular_velocity", "torque", "force", "length"]
RATED_TORQUE = 0x6076  # CiA 402 motor rated torque, mN m
HEARTBEAT_PRODUCER = 0x1017


@dataclass(frozen=True)
class MappedField:
    """One object in a PDO: the signal it carries, where it lives, how it decodes."""

    signal: str
    index: int
    sub: int
    code: str  # struct code of the value (little-endian)
    dimension: Dimension
    factor: float = 1.0  # SI per count; NaN: needs the rated torque read from the device
    offset: float = 0.0
    per_rated_n_m: float = math.nan  # from_device torque: SI per count per N m rated

    @property
    def bits(self) -> int:
        return 8 * struct.calcsize("<" + self.code)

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

    def codec(self) -> struct.Struct:
        """The payload's struct."""
        return struct.Struct("<" + "".join(f.code for f in self.fields))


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
    rated_torque_mnm: int | None = None  # 0x6076 expected (None: not compared)
    reads_rated_torque: bool = False  # the drive's torque scale needs 0x6076
    heartbeat_written: bool = False  # the master writes 0x1017 at configure


@dataclass(frozen=True)
class ExpectedRig:
    """The rig's nodes and its SYNC COB-ID; where the description came from."""

    source: str
    nodes: tuple[ExpectedNode, ...]
    sync_cob_id: int = 0x080

    def node(self, node_id: int) -> ExpectedNode:
        return next(n for n in self.nodes if n.node_id == node_id)


def expected_rig(rig: Rig, rig_path: str | Path) -> ExpectedRig:
    """The rig file's bus, compiled, as the commissioning commands compare and decode it.

    :raises ConfigError: the bus file or its EDS files have a problem (exit 2).
    """
    return from_layout(rig_bus_layout(rig, rig_path))


def from_layout(layout: BusLayout) -> ExpectedRig:
    """A compiled bus layout in the commissioning commands' shape."""
    return ExpectedRig(str(layout.path), tuple(_node(n) for n in layout.nodes), layout.sync_cob_id)


def _node(n: NodeLayout) -> ExpectedNode:
    written = next((w.value for w in n.sdo_writes if w.index == HEARTBEAT_PRODUCER), None)
    heartbeat = written if written is not None else _default(n, HEARTBEAT_PRODUCER)
    return ExpectedNode(
        name=n.name,
        node_id=n.node_id,
        role=n.role,
        vendor_id=n.identity.vendor_id,
        product_code=n.identity.product_code,
        revision=n.identity.revision,
        profile=n.profile,
        heartbeat_ms=heartbeat,
        pdos=tuple(_pdo(pdo) for pdo in n.pdos),
        rated_torque_mnm=_fixed_rated_torque_mnm(n),
        reads_rated_torque=n.rated_torque_from_device,
        heartbeat_written=written is not None,
    )


def _pdo(pdo: CompiledPdo) -> ExpectedPdo:
    fields = []
    for e in pdo.entries:
        from_device = e.scaling is not None and e.scaling.rated_torque_from_device
        fields.append(
            MappedField(
                signal=e.signal,
                index=e.index,
                sub=e.sub,
                code=e.code,
                dimension=SIGNALS[e.signal].dimension,
                factor=e.scale,
                offset=e.offset,
                per_rated_n_m=e.scaling.factor(1.0) if from_device and e.scaling else math.nan,
            )
        )
    return ExpectedPdo(
        direction="tx" if pdo.tx else "rx",
        number=pdo.number,
        cob_id=pdo.cob_id,
        transmission=pdo.transmission,
        fields=tuple(fields),
        mapping="write" if pdo.write_mapping else "check",
    )


def _default(n: NodeLayout, index: int, sub: int = 0) -> int | None:
    try:
        var = n.od.get_variable(index, sub)
    except KeyError:
        return None
    value = var.default if var is not None else None
    return value if isinstance(value, int) else None


def _fixed_rated_torque_mnm(n: NodeLayout) -> int | None:
    """0x6076 as the bus file fixes it (a per-mille torque with a rated torque in N m), where
    the node's EDS has 0x6076 to read; else None (not compared)."""
    if _default(n, RATED_TORQUE) is None and RATED_TORQUE not in n.od:
        return None
    for pdo in n.pdos:
        for e in pdo.entries:
            rated = e.scaling.rated_torque_n_m if e.scaling is not None else None
            if isinstance(rated, float | int) and not isinstance(rated, bool):
                return round(1000 * rated)
    return None
