"""What the master does to one node over SDO at configure, from the compiled bus layout.

In order (:func:`setup_node`): check the identity (0x1018 sub 1, 2 and, when the bus file
gives one, 3) and the device profile (the low 16 bits of 0x1000, CiA 301); set up every PDO
(:func:`setup_pdo`: write the mapping by the CiA 301 procedure where the bus file asks for it,
else only read it, and in both cases read back and compare mapping, COB-ID, valid bit and
transmission type); apply the bus file's SDO writes; read the rated torque (0x6076) of a drive
whose torque is per mille of it. Every mismatch raises :class:`HalConfigurationError` naming
the node, the object, and the values found and wanted: the master refuses to start.

Values are moved with explicit sizes (``upload`` / ``download``), so these checks do not depend
on how the node's EDS declares the communication objects.
"""

from __future__ import annotations

import can
import canopen
from canopen.sdo.exceptions import SdoError

from hal.canopen.bus_layout import RATED_TORQUE, CompiledPdo, NodeLayout
from hal.errors import HalConfigurationError

PDO_NOT_VALID = 1 << 31  # COB-ID bit 31: the PDO does not exist / is not valid
PDO_EXTENDED = 1 << 29  # COB-ID bit 29: a 29-bit identifier (the rig uses 11-bit frames)
COB_ID_MASK = 0x7FF
SDO_ERRORS = (SdoError, can.CanError, KeyError)


def read_u(node: canopen.RemoteNode, label: str, index: int, sub: int, size: int) -> int:
    """An unsigned value of *size* bytes read over SDO.

    :raises HalConfigurationError: the node does not answer or refuses.
    """
    try:
        data = node.sdo.upload(index, sub)
    except SDO_ERRORS as exc:
        raise HalConfigurationError(
            f"{label}: cannot read 0x{index:04X}:{sub}: {exc}: refusing to start"
        ) from exc
    return int.from_bytes(bytes(data[:size]).ljust(size, b"\0"), "little")


def write_u(
    node: canopen.RemoteNode, label: str, index: int, sub: int, value: int, size: int
) -> None:
    """An unsigned value of *size* bytes written over SDO (expedited).

    :raises HalConfigurationError: the node refuses it.
    """
    try:
        node.sdo.download(index, sub, value.to_bytes(size, "little"))
    except SDO_ERRORS as exc:
        raise HalConfigurationError(
            f"{label}: cannot write 0x{index:04X}:{sub} = 0x{value:X}: {exc}: refusing to start"
        ) from exc


def check_identity(node: canopen.RemoteNode, layout: NodeLayout) -> None:
    """The node is the device the bus file names: identity (0x1018) and profile (0x1000).

    :raises HalConfigurationError: naming the object and the values found and wanted.
    """
    label = layout.label
    device_type = read_u(node, label, 0x1000, 0, 4)
    if device_type & 0xFFFF != layout.profile:
        raise HalConfigurationError(
            f"{label}: device type 0x1000 is 0x{device_type:08X}, profile {device_type & 0xFFFF} "
            f"(its low 16 bits); the bus file wants profile {layout.profile}: refusing to start"
        )
    ident = layout.identity
    wanted = [(1, "vendor id", ident.vendor_id), (2, "product code", ident.product_code)]
    if ident.revision is not None:
        wanted.append((3, "revision", ident.revision))
    for sub, what, value in wanted:
        found = read_u(node, label, 0x1018, sub, 4)
        if found != value:
            raise HalConfigurationError(
                f"{label}: {what} 0x1018:{sub} is 0x{found:08X}; the bus file wants "
                f"0x{value:08X}: is this the right device? refusing to start"
            )


def setup_pdo(node: canopen.RemoteNode, label: str, pdo: CompiledPdo) -> None:
    """Write *pdo*'s mapping (CiA 301: COB-ID invalid, count 0, the entries, the count, the
    transmission type, COB-ID valid) where the bus file says ``mapping: write``; then, always,
    read it back and compare.

    :raises HalConfigurationError: a write is refused or a value read back differs.
    """
    comm, mapping = pdo.comm_index, pdo.mapping_index
    entries = pdo.mapping_entries()
    if pdo.write_mapping:
        write_u(node, label, comm, 1, pdo.cob_id | PDO_NOT_VALID, 4)
        write_u(node, label, mapping, 0, 0, 1)
        for k, entry in enumerate(entries, start=1):
            write_u(node, label, mapping, k, entry, 4)
        write_u(node, label, mapping, 0, len(entries), 1)
        write_u(node, label, comm, 2, pdo.transmission, 1)
        write_u(node, label, comm, 1, pdo.cob_id, 4)
    count = read_u(node, label, mapping, 0, 1)
    found = [read_u(node, label, mapping, k, 4) for k in range(1, count + 1)]
    cob = read_u(node, label, comm, 1, 4)
    transmission = read_u(node, label, comm, 2, 1)
    how = "wrote" if pdo.write_mapping else "the bus file wants"
    if found != list(entries):
        raise HalConfigurationError(
            f"{label}: {pdo.name} mapping 0x{mapping:04X} reads "
            f"[{', '.join(f'0x{e:08X}' for e in found)}]; {how} "
            f"[{', '.join(f'0x{e:08X}' for e in entries)}]: refusing to start"
        )
    if cob & (PDO_NOT_VALID | PDO_EXTENDED) or cob & COB_ID_MASK != pdo.cob_id:
        valid = "not valid (bit 31 set)" if cob & PDO_NOT_VALID else "valid"
        valid += ", 29-bit (bit 29 set)" if cob & PDO_EXTENDED else ""
        raise HalConfigurationError(
            f"{label}: {pdo.name} COB-ID 0x{comm:04X}:1 reads 0x{cob:08X} ({valid}); {how} "
            f"0x{pdo.cob_id:03X}, valid: refusing to start"
        )
    if transmission != pdo.transmission:
        raise HalConfigurationError(
            f"{label}: {pdo.name} transmission type 0x{comm:04X}:2 reads {transmission}; {how} "
            f"{pdo.transmission}: refusing to start"
        )


def apply_sdo_writes(node: canopen.RemoteNode, layout: NodeLayout) -> None:
    """The bus file's SDO writes (and ``heartbeat_ms``), each read back.

    :raises HalConfigurationError: a write is refused or reads back another value.
    """
    for w in layout.sdo_writes:
        where = f"0x{w.index:04X}:{w.sub}"
        try:
            var = node.sdo.get_variable(w.index, w.sub)
            if var is None:
                raise KeyError(f"no {where} in {layout.eds_path.name}")
            var.raw = w.value
            back = var.raw
        except SDO_ERRORS as exc:
            raise HalConfigurationError(
                f"{layout.label}: cannot set {w.name} {where} to {w.value}: {exc}: refusing "
                "to start"
            ) from exc
        if back != w.value:
            raise HalConfigurationError(
                f"{layout.label}: {w.name} {where} reads back {back}, wrote {w.value}: refusing "
                "to start"
            )


def read_rated_torque(node: canopen.RemoteNode, layout: NodeLayout) -> float:
    """The drive's rated torque in N m, from 0x6076 (UNSIGNED32, mN m).

    :raises HalConfigurationError: unreadable, or 0 (a per-mille torque would mean nothing).
    """
    mnm = read_u(node, layout.label, RATED_TORQUE, 0, 4)
    if mnm == 0:
        raise HalConfigurationError(
            f"{layout.label}: rated torque 0x6076 reads 0 mN m: the drive's per-mille torques "
            "would mean nothing; refusing to start"
        )
    return mnm / 1000.0


def setup_node(node: canopen.RemoteNode, layout: NodeLayout) -> float | None:
    """Identity, PDOs, SDO writes of one node; its rated torque in N m when the bus file
    reads it from the device (else None).

    :raises HalConfigurationError: on any refusal or mismatch (see the module docstring).
    """
    check_identity(node, layout)
    for pdo in layout.pdos:
        setup_pdo(node, layout.label, pdo)
    apply_sdo_writes(node, layout)
    return read_rated_torque(node, layout) if layout.rated_torque_from_device else None
