"""The sweep's journal: one JSON line per finished run, appended and flushed as it finishes.

An interrupted sweep (Ctrl-C, a lost cluster, a power cut) keeps every run it finished; the
next start reads the journal and skips those. A line torn by a crash is skipped with a warning:
that run is done again.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any


def _jsonable(value: Any) -> Any:
    """JSON has no NaN or infinity: they are written as null and read back as NaN."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class Journal:
    """Append-only JSON-lines file of finished runs, keyed by ``run_id``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.torn = 0

    def load(self) -> dict[str, dict[str, Any]]:
        """Every complete row written so far (the last row of a run wins)."""
        rows: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return rows
        with self.path.open(encoding="utf-8") as fh:
            for number, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                    rows[row["run_id"]] = row
                except (json.JSONDecodeError, KeyError, TypeError):
                    self.torn += 1
                    print(
                        f"{self.path}:{number}: torn or foreign line skipped (that run is redone)",
                        file=sys.stderr,
                    )
        with self.path.open("rb+") as fh:  # end a torn last line, so the next row stands alone
            if fh.seek(0, os.SEEK_END) and (fh.seek(-1, os.SEEK_END), fh.read(1))[1] != b"\n":
                fh.write(b"\n")
        return rows

    def append(self, row: dict[str, Any]) -> None:
        """Write one row and make it durable before the next run is counted done."""
        line = json.dumps({k: _jsonable(v) for k, v in row.items()}, sort_keys=True)
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())
