"""``ppcdm bus scan``: every node on the bus and what it says it is.

First it listens (``listen_s``) for heartbeats and boot-ups: every node that beats is found
with its NMT state and its measured heartbeat period. With ``probe_all`` it then asks node ids
1..127 for their device type (0x1000) in one paced round of expedited SDO uploads, so nodes
whose heartbeat is off (0x1017 = 0) are found too. Every node found is read over SDO: device
type (0x1000: the CiA profile in the low 16 bits, CiA 301), identity (0x1018: vendor id,
product code, revision, serial), device name (0x1008), heartbeat period (0x1017). Only reads:
no NMT command, no SDO download, no SYNC.
"""

from __future__ import annotations

import struct
import time
from dataclasses import asdict, dataclass

import can

from hal.canopen import profile as p
from ppcdm_ctrl.tools.commissioning.bus_access import (
    Heard,
    Observer,
    listen,
    nmt_name,
    stop_listening,
)
from ppcdm_ctrl.tools.commissioning.sdo_read import SDO_TIMEOUT_S, SdoReader
from ppcdm_ctrl.tools.commissioning.tables import format_table, hex32

#: CiA device profiles by number (low 16 bits of 0x1000)
PROFILES = {
    0: "none",
    401: "CiA 401 generic I/O",
    402: "CiA 402 drive",
    404: "CiA 404 measuring device",
    406: "CiA 406 encoder",
    408: "CiA 408 hydraulic drive",
    410: "CiA 410 inclinometer",
    418: "CiA 418 battery",
    419: "CiA 419 charger",
    443: "CiA 443 SIIS",
}
SDO_UPLOAD_REQUEST = 0x40  # CiA 301 initiate upload (client -> server)
PROBE_SEND_RETRIES = 20
PROBE_RETRY_S = 0.002
PROBE_PACE_S = 0.0005  # between probe frames: a socketcan tx queue holds about ten


def profile_name(device_type: int | None) -> str:
    """The CiA profile a device type names, e.g. ``CiA 402 drive``."""
    if device_type is None:
        return "-"
    number = device_type & 0xFFFF
    return PROFILES.get(number, f"CiA {number}")


@dataclass
class FoundNode:
    """One node found on the bus (None: not known, the node did not say)."""

    node_id: int
    nmt: str
    heartbeats: int
    heartbeat_seen_ms: float | None
    device_type: int | None = None
    profile: int | None = None
    vendor_id: int | None = None
    product_code: int | None = None
    revision: int | None = None
    serial: int | None = None
    name: str | None = None
    heartbeat_ms: int | None = None
    note: str = ""


@dataclass
class ScanResult:
    """What the scan found."""

    bus: str
    listen_s: float
    probed: bool
    nodes: list[FoundNode]
    foreign_syncs: int
    frames: int
    sdo_requests: int


def probe_ids(bus: can.BusABC, observer: Observer, ids: list[int], wait_s: float) -> set[int]:
    """Ask every id in *ids* for 0x1000 at once (expedited upload requests, paced); the ids
    that answered (an upload or an abort: either way a node) within *wait_s* of the last."""
    for nid in ids:
        frame = can.Message(
            arbitration_id=p.SDO_RX_BASE + nid,
            data=struct.pack("<BHBI", SDO_UPLOAD_REQUEST, 0x1000, 0, 0),
            is_extended_id=False,
        )
        for attempt in range(PROBE_SEND_RETRIES):
            try:
                bus.send(frame)
                break
            except can.CanOperationError:  # the adapter's transmit queue is full: wait
                if attempt == PROBE_SEND_RETRIES - 1:
                    raise
                time.sleep(PROBE_RETRY_S)
        time.sleep(PROBE_PACE_S)
    time.sleep(wait_s)
    return {nid for nid in observer.sdo_answers if nid in ids}


def read_node(reader: SdoReader, nid: int, heard: Heard | None) -> FoundNode:
    """The node's NMT state (from its heartbeat) and its identity objects (over SDO)."""
    node = FoundNode(
        node_id=nid,
        nmt=nmt_name(heard.state if heard else None),
        heartbeats=heard.count if heard else 0,
        heartbeat_seen_ms=heard.period_ms() if heard else None,
    )
    dt = reader.read(nid, 0x1000)
    if not dt.ok:
        node.note = f"0x1000: {dt.detail}"
        return node
    node.device_type = dt.unsigned()
    node.profile = node.device_type & 0xFFFF if node.device_type is not None else None
    ident = [reader.read(nid, 0x1018, sub) for sub in (1, 2, 3, 4)]
    node.vendor_id, node.product_code, node.revision, node.serial = (r.unsigned() for r in ident)
    node.name = reader.read(nid, 0x1008).text()
    node.heartbeat_ms = reader.read(nid, 0x1017).unsigned()
    if any(r.status == "no-answer" for r in ident):
        node.note = "stopped answering SDO"
    return node


def scan(
    bus: can.BusABC,
    label: str,
    listen_s: float,
    probe_all: bool = False,
    sdo_timeout_s: float = SDO_TIMEOUT_S,
) -> ScanResult:
    """Listen, probe (if asked), read every node found; the bus stays open (the caller's)."""
    observer = Observer()
    network = listen(bus, observer)
    try:
        time.sleep(listen_s)
        heard = observer.snapshot()
        ids = set(heard)
        if probe_all:
            ids |= probe_ids(bus, observer, list(range(1, 128)), sdo_timeout_s)
        reader = SdoReader(network, sdo_timeout_s)
        heard = observer.snapshot()  # the heartbeats heard while probing too
        nodes = [read_node(reader, nid, heard.get(nid)) for nid in sorted(ids)]
    finally:
        stop_listening(network)
    return ScanResult(
        bus=label,
        listen_s=listen_s,
        probed=probe_all,
        nodes=nodes,
        foreign_syncs=observer.foreign_syncs,
        frames=observer.frames,
        sdo_requests=reader.requests,
    )


def scan_json(result: ScanResult) -> dict:
    """The result as a JSON document (numbers as numbers; the table's hex is for people)."""
    doc = asdict(result)
    for node in doc["nodes"]:
        node["profile_name"] = profile_name(node["device_type"])
    return doc


def format_scan(result: ScanResult) -> str:
    """The table: id, NMT state, device type and profile, identity, name, heartbeat period."""
    rows = []
    for n in result.nodes:
        seen = "" if n.heartbeat_seen_ms is None else f" (seen {n.heartbeat_seen_ms:.0f})"
        hb = "-" if n.heartbeat_ms is None else f"{n.heartbeat_ms} ms"
        rows.append(
            [
                str(n.node_id),
                n.nmt,
                hex32(n.device_type),
                profile_name(n.device_type),
                hex32(n.vendor_id),
                hex32(n.product_code),
                hex32(n.revision),
                hex32(n.serial),
                n.name or "-",
                hb + seen,
                n.note,
            ]
        )
    if not any(row[-1] for row in rows):  # no notes: no column
        rows = [row[:-1] for row in rows]
    header = [
        "id",
        "NMT",
        "device type",
        "profile",
        "vendor",
        "product",
        "revision",
        "serial",
        "name",
        "heartbeat",
        "note",
    ][: len(rows[0]) if rows else 11]
    how = "heartbeats" + (" + SDO probe of ids 1-127" if result.probed else "")
    lines = [
        f"bus {result.bus}: {len(result.nodes)} node(s) ({how}, listened {result.listen_s:g} s)",
        format_table(header, rows),
    ]
    if result.foreign_syncs:
        lines.append(
            f"note: {result.foreign_syncs} SYNC frame(s) seen: a master is running on this bus"
        )
    return "\n".join(lines)
