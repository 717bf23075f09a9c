"""Structured logs for the daemon: one JSON object per line (for journald) or text.

Fields: ``ts`` (ISO 8601 UTC), ``level``, ``logger``, ``msg``, and, for
events and lifecycle transitions, the structured ``event`` the message came
from (kind, reason, guard values ...), so ``journalctl -o cat | jq`` can
filter on them. Per-cycle joint states go to telemetry, never to the log.
Libraries log through ``logging.getLogger(__name__)``; only the daemon's
command configures handlers, here.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import Any, Literal

from handctl.daemon.board import ENCODER

LogFormat = Literal["json", "text"]


class JsonFormatter(logging.Formatter):
    """One JSON line per record."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
            + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(), "logger": record.name,
            "msg": record.getMessage(), "thread": record.threadName}
        event = getattr(record, "event", None)
        if event is not None:
            out["event"] = event
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return ENCODER.encode(out).decode()


def setup(fmt: LogFormat | None = None, level: str = "info") -> None:
    """Configure the root logger for the daemon (JSON when stderr is not a terminal)."""
    if fmt is None:
        fmt = "text" if sys.stderr.isatty() else "json"
    handler = logging.StreamHandler(sys.stderr)
    if fmt == "json":
        handler.setFormatter(JsonFormatter())
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: "
                                               "%(message)s"))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level.upper())
