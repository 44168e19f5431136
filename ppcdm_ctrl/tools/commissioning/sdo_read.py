"""SDO reads (uploads only, never a download) that tell "absent", "no answer" and a value apart.

Each node gets a canopen ``RemoteNode`` with an empty object dictionary (``sdo.upload`` needs
none) and the bounded response queue of the daemon's master. A node that does not answer once is
not asked again in the same run: on a silent node every further read would cost the timeout.
"""

from __future__ import annotations

from dataclasses import dataclass

import can
import canopen
from canopen.objectdictionary import ObjectDictionary
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError, SdoError

from hal.canopen.backend import RigRemoteNode

ABORT_NO_OBJECT = 0x06020000
ABORT_NO_SUBINDEX = 0x06090011
SDO_TIMEOUT_S = 0.3


@dataclass(frozen=True)
class Read:
    """One SDO read: ``status`` ok (``data`` holds the bytes), absent (the node says it has no
    such object), no-answer (the node did not answer) or error (another abort)."""

    status: str
    data: bytes = b""
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def unsigned(self) -> int | None:
        """The value as a little-endian unsigned integer (None unless ok)."""
        return int.from_bytes(self.data, "little") if self.ok else None

    def signed(self) -> int | None:
        """The value as a little-endian signed integer (None unless ok)."""
        return int.from_bytes(self.data, "little", signed=True) if self.ok else None

    def text(self) -> str | None:
        """The value as a VISIBLE_STRING (None unless ok; trailing NULs dropped)."""
        if not self.ok:
            return None
        return self.data.rstrip(b"\0").decode("latin-1")


class SdoReader:
    """SDO reads of any node on *network*, *timeout_s* per request."""

    def __init__(self, network: canopen.Network, timeout_s: float = SDO_TIMEOUT_S) -> None:
        self.network = network
        self.timeout_s = timeout_s
        self._nodes: dict[int, canopen.RemoteNode] = {}
        self.silent: set[int] = set()
        self.requests = 0

    def _node(self, nid: int) -> canopen.RemoteNode:
        node = self._nodes.get(nid)
        if node is None:
            node = self.network.add_node(RigRemoteNode(nid, ObjectDictionary()))
            node.sdo.RESPONSE_TIMEOUT = self.timeout_s
            node.sdo.MAX_RETRIES = 1  # one request: a retry doubles the wait on a silent node
            self._nodes[nid] = node
        return node

    def read(self, nid: int, index: int, sub: int = 0) -> Read:
        """Upload object *index*:*sub* of node *nid*."""
        if nid in self.silent:
            return Read("no-answer", detail="no SDO answer")
        self.requests += 1
        try:
            return Read("ok", bytes(self._node(nid).sdo.upload(index, sub)))
        except SdoAbortedError as exc:
            if exc.code in (ABORT_NO_OBJECT, ABORT_NO_SUBINDEX):
                return Read("absent", detail=f"abort 0x{exc.code:08X}: {exc}")
            return Read("error", detail=f"abort 0x{exc.code:08X}: {exc}")
        except SdoCommunicationError as exc:
            if "No SDO response" not in str(exc):  # an unexpected answer: the node is there
                return Read("error", detail=str(exc))
            self.silent.add(nid)
            return Read("no-answer", detail=f"no SDO answer within {self.timeout_s:g} s")
        except (SdoError, can.CanError) as exc:
            return Read("error", detail=str(exc) or type(exc).__name__)
