"""A digest of some of this project's modules' source: what says "the same code" for a
recording (``ppcdm replay``) and for a sweep's runs (``ppcdm tune`` resume)."""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Iterable
from pathlib import Path


def source_digest(module_names: Iterable[str]) -> str:
    """sha256 (hex) over each named module's name and source bytes, in the order given."""
    h = hashlib.sha256()
    for name in module_names:
        spec = importlib.util.find_spec(name)
        data = Path(spec.origin).read_bytes() if spec and spec.origin else b""
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()
