"""structlog set-up, once per process: JSON lines on stderr.

Zenoh callbacks run on their own threads, where structlog contextvars do not
reach (docs/design.md, "Threads inside a process"), so the service and vehicle are bound on the logger itself.
"""

from __future__ import annotations

import logging
import sys
import threading

import structlog

_configured = False


_write_lock = threading.Lock()


class _StderrLogger:
    """One JSON line per event on whatever `sys.stderr` is when it is written (a logger made while a test
    captured stderr keeps working after the capture ends). The line and its newline go out in one write,
    under a lock: print() writes them separately, and two threads logging at once left two events on one
    line (a log reader then failed on it)."""

    def msg(self, message: str) -> None:
        with _write_lock:
            sys.stderr.write(message + "\n")
            sys.stderr.flush()

    debug = info = warning = warn = error = critical = exception = fatal = log = msg


def _stderr_logger(*_args) -> _StderrLogger:
    return _StderrLogger()


def configure(level: str = "info") -> None:
    global _configured
    if _configured:
        return
    structlog.configure(
        processors=[
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.format_exc_info,
            structlog.processors.JSONRenderer(),
        ],
        wrapper_class=structlog.make_filtering_bound_logger(logging.getLevelNamesMapping()[level.upper()]),
        logger_factory=_stderr_logger,
        cache_logger_on_first_use=False,
    )
    _configured = True


def get(service: str, vehicle: str | None = None, **bound):
    log = structlog.get_logger().bind(service=service, **bound)
    if vehicle is not None:
        log = log.bind(vehicle=vehicle)
    return log
