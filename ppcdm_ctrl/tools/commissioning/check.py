"""``ppcdm bus check``: the configured rig against what answers on the bus.

Per node, over SDO (reads only): the device profile (low 16 bits of 0x1000, CiA 301), the
identity (0x1018 vendor id, product code and, where the layout gives one, revision), the
producer heartbeat time (0x1017), every PDO's communication parameters (COB-ID and valid bit,
transmission type) and mapping, and the scaling objects (a drive's rated torque 0x6076). Each
row is OK, MISMATCH (the device says something else), ABSENT (the node does not answer, or has
no such object), CONFIGURE (differs, but the master writes it at configure: a PDO with
``mapping: write``, a heartbeat time the bus file sets) or EXTRA (a node heard on the bus that
the rig does not have). Any MISMATCH or ABSENT fails the check.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import can

from ppcdm_ctrl.tools.commissioning.bus_access import Observer, listen, nmt_name, stop_listening
from ppcdm_ctrl.tools.commissioning.expected import (
    HEARTBEAT_PRODUCER,
    RATED_TORQUE,
    ExpectedNode,
    ExpectedPdo,
    ExpectedRig,
)
from ppcdm_ctrl.tools.commissioning.sdo_read import SDO_TIMEOUT_S, Read, SdoReader
from ppcdm_ctrl.tools.commissioning.tables import format_table

OK, MISMATCH, ABSENT, CONFIGURE, EXTRA = "OK", "MISMATCH", "ABSENT", "CONFIGURE", "EXTRA"
FAILING = (MISMATCH, ABSENT)
PDO_VALID_BIT = 1 << 31


@dataclass(frozen=True)
class Row:
    """One compared object of one node."""

    node_id: int
    node: str
    item: str
    expected: str
    found: str
    status: str


@dataclass
class CheckResult:
    """Every row, and whether the rig passed."""

    bus: str
    source: str
    rows: list[Row]
    foreign_syncs: int = 0  # SYNCs heard: another master is running on this bus

    @property
    def passed(self) -> bool:
        return not any(r.status in FAILING for r in self.rows)

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.rows)


def _found(read: Read, text: str) -> str:
    return text if read.ok else ("-" if read.status == "no-answer" else read.detail)


class _NodeCheck:
    """The rows of one node (a helper of :func:`check_rig`)."""

    def __init__(self, reader: SdoReader, node: ExpectedNode) -> None:
        self.reader = reader
        self.node = node
        self.rows: list[Row] = []

    def add(self, item: str, expected: str, found: str, status: str) -> None:
        self.rows.append(Row(self.node.node_id, self.node.name, item, expected, found, status))

    def value(self, item: str, index: int, sub: int, want: int, shown: str = "0x{:08X}") -> None:
        """Read an unsigned value and compare it with *want*."""
        r = self.reader.read(self.node.node_id, index, sub)
        got = r.unsigned()
        status = OK if got == want else (MISMATCH if r.ok or r.status == "error" else ABSENT)
        self.add(item, shown.format(want), _found(r, shown.format(got)), status)

    def run(self, heard_state: int | None, heard_ms: float | None) -> list[Row]:
        n = self.node
        nid = n.node_id
        dt = self.reader.read(nid, 0x1000)
        if not dt.ok:
            why = "no heartbeat" if heard_state is None else f"heard {nmt_name(heard_state)}"
            self.add("node (0x1000)", f"profile {n.profile}", f"{dt.detail}; {why}", ABSENT)
            return self.rows
        value = dt.unsigned() or 0
        self.add(
            "profile (0x1000 low 16 bits)",
            f"{n.profile}",
            f"{value & 0xFFFF} (0x{value:08X})",
            OK if value & 0xFFFF == n.profile else MISMATCH,
        )
        self.value("vendor id (0x1018:1)", 0x1018, 1, n.vendor_id)
        self.value("product code (0x1018:2)", 0x1018, 2, n.product_code)
        if n.revision is not None:
            self.value("revision (0x1018:3)", 0x1018, 3, n.revision)
        if n.heartbeat_ms is not None:
            r = self.reader.read(nid, HEARTBEAT_PRODUCER)
            got = r.unsigned()
            heard = "not heard" if heard_state is None else nmt_name(heard_state)
            if heard_ms is not None:
                heard += f", every {heard_ms:.0f} ms"
            differs = CONFIGURE if n.heartbeat_written else MISMATCH
            status = OK if got == n.heartbeat_ms else (differs if r.ok else ABSENT)
            self.add(
                "heartbeat (0x1017)",
                f"{n.heartbeat_ms} ms",
                _found(r, f"{got} ms ({heard})"),
                status,
            )
        for pdo in n.pdos:
            self.pdo(pdo)
        if n.rated_torque_mnm is not None:
            self.value("rated torque (0x6076)", RATED_TORQUE, 0, n.rated_torque_mnm, "{} mN m")
        elif n.reads_rated_torque:
            r = self.reader.read(nid, RATED_TORQUE)
            got = r.unsigned()
            ok = got is not None and got > 0
            self.add(
                "rated torque (0x6076)",
                "> 0 mN m (read at configure)",
                _found(r, f"{got} mN m"),
                OK if ok else (MISMATCH if r.ok else ABSENT),
            )
        return self.rows

    def pdo(self, pdo: ExpectedPdo) -> None:
        nid = self.node.node_id
        differs = CONFIGURE if pdo.mapping == "write" else MISMATCH
        cob = self.reader.read(nid, pdo.comm_index, 1)
        raw = cob.unsigned()
        if raw is None:
            self.add(
                f"{pdo.name} COB-ID (0x{pdo.comm_index:04X}:1)",
                f"0x{pdo.cob_id:03X}",
                _found(cob, ""),
                ABSENT,
            )
            return
        valid = not raw & PDO_VALID_BIT
        found = f"0x{raw & 0x7FF:03X}" + ("" if valid else " (not valid)")
        self.add(
            f"{pdo.name} COB-ID (0x{pdo.comm_index:04X}:1)",
            f"0x{pdo.cob_id:03X}",
            found,
            OK if valid and raw & 0x7FF == pdo.cob_id else differs,
        )
        tt = self.reader.read(nid, pdo.comm_index, 2)
        got_tt = tt.unsigned()
        self.add(
            f"{pdo.name} transmission (0x{pdo.comm_index:04X}:2)",
            str(pdo.transmission),
            _found(tt, str(got_tt)),
            OK if got_tt == pdo.transmission else (differs if tt.ok else ABSENT),
        )
        count = self.reader.read(nid, pdo.map_index, 0)
        n = count.unsigned()
        want = pdo.entries()
        shown_want = _entries(want)
        if n is None:
            self.add(
                f"{pdo.name} mapping (0x{pdo.map_index:04X})", shown_want, _found(count, ""), ABSENT
            )
            return
        reads = [self.reader.read(nid, pdo.map_index, s) for s in range(1, min(n, 64) + 1)]
        got = [r.unsigned() for r in reads]
        if any(v is None for v in got):
            bad = next(r for r in reads if not r.ok)
            self.add(
                f"{pdo.name} mapping (0x{pdo.map_index:04X})",
                shown_want,
                bad.detail or bad.status,
                ABSENT,
            )
            return
        entries = [v for v in got if v is not None]
        self.add(
            f"{pdo.name} mapping (0x{pdo.map_index:04X})",
            shown_want,
            _entries(entries),
            OK if entries == want else differs,
        )


def _entries(entries: list[int]) -> str:
    """Mapping entries as ``6041:00/16 6077:00/16`` (index:sub/bits)."""
    if not entries:
        return "(empty)"
    return " ".join(f"{e >> 16:04X}:{(e >> 8) & 0xFF:02X}/{e & 0xFF}" for e in entries)


def check_rig(
    bus: can.BusABC,
    label: str,
    rig: ExpectedRig,
    listen_s: float,
    sdo_timeout_s: float = SDO_TIMEOUT_S,
) -> CheckResult:
    """Listen for heartbeats for *listen_s*, then read and compare every node of *rig*; the bus
    stays open (the caller's)."""
    observer = Observer()
    network = listen(bus, observer)
    rows: list[Row] = []
    try:
        time.sleep(listen_s)
        heard = observer.snapshot()
        reader = SdoReader(network, sdo_timeout_s)
        for node in rig.nodes:
            h = heard.get(node.node_id)
            rows += _NodeCheck(reader, node).run(
                None if h is None else h.state, None if h is None else h.period_ms()
            )
        known = {n.node_id for n in rig.nodes}
        for nid in sorted(set(heard) - known):
            rows.append(
                Row(
                    nid, "?", "node", "not on the rig", f"heard {nmt_name(heard[nid].state)}", EXTRA
                )
            )
    finally:
        stop_listening(network)
    return CheckResult(label, rig.source, rows, observer.foreign_syncs)


def check_json(result: CheckResult) -> dict:
    return {
        "bus": result.bus,
        "source": result.source,
        "passed": result.passed,
        "foreign_syncs": result.foreign_syncs,
        "counts": {s: result.count(s) for s in (OK, MISMATCH, ABSENT, CONFIGURE, EXTRA)},
        "rows": [asdict(r) for r in result.rows],
    }


def format_check(result: CheckResult) -> str:
    rows = [[str(r.node_id), r.node, r.item, r.expected, r.found, r.status] for r in result.rows]
    table = format_table(["id", "node", "object", "expected", "found", "status"], rows)
    counts = ", ".join(
        f"{result.count(s)} {s}"
        for s in (OK, MISMATCH, ABSENT, CONFIGURE, EXTRA)
        if result.count(s)
    )
    verdict = "passed" if result.passed else "FAILED"
    note = ""
    if result.foreign_syncs:
        note = (
            f"\nnote: {result.foreign_syncs} SYNC frame(s) heard: a master is running on this bus"
        )
    return f"{table}{note}\nbus {result.bus} against {result.source}: {verdict} ({counts})"
