"""The daemon's logging: stderr, in the form journald keeps well (``<N>`` level prefixes under
systemd, plain timestamps otherwise; no colour)."""

from __future__ import annotations

import logging
import os
import sys

SYSLOG_LEVEL = {
    logging.DEBUG: 7,
    logging.INFO: 6,
    logging.WARNING: 4,
    logging.ERROR: 3,
    logging.CRITICAL: 2,
}


class _JournalFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"<{SYSLOG_LEVEL.get(record.levelno, 6)}>{super().format(record)}"


def setup_logging(level: int = logging.INFO) -> None:
    """stderr, with ``<N>`` level prefixes under journald (``JOURNAL_STREAM`` set)."""
    handler = logging.StreamHandler(sys.stderr)
    if os.environ.get("JOURNAL_STREAM"):
        handler.setFormatter(_JournalFormatter("%(name)s: %(message)s"))
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    logging.getLogger("canopen").setLevel(logging.WARNING)  # its INFO is one line per SDO
