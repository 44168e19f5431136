"""Shared test set-up: ``tests/support`` (helpers shared by several test modules, such as the
daemon harness) is importable from every test module."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
