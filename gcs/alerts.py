"""Operator alerts shared by every ground-station component.

Components never print or raise for an operational problem (disk full, agent
silent, battery low): they push an :class:`Alert` into an :class:`AlertLog`,
which the UI (or a log handler) shows.
"""

from __future__ import annotations

import enum
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["Severity", "Alert", "AlertLog"]

_log = logging.getLogger("gcs.alerts")


class Severity(enum.IntEnum):
    INFO = 0
    WARNING = 1
    CRITICAL = 2


@dataclass(frozen=True)
class Alert:
    """One operator alert; ``key`` identifies the condition (for de-duplication)."""

    severity: Severity
    source: str
    text: str
    key: str = ""
    time_s: float = field(default_factory=time.time)

    def __str__(self) -> str:
        return f"[{self.severity.name}] {self.source}: {self.text}"


class AlertLog:
    """Thread-safe bounded list of alerts, with listeners.

    An alert with the same ``key`` as the active one is not repeated;
    :meth:`clear` ends a condition so that it may alert again.
    """

    def __init__(self, maxlen: int = 500) -> None:
        self._alerts: deque[Alert] = deque(maxlen=maxlen)
        self.total = 0  # alerts raised so far (monotonic, unlike len())
        self._active: dict[str, Alert] = {}
        self._lock = threading.Lock()
        self._listeners: list[Callable[[Alert], None]] = []

    def subscribe(self, fn: Callable[[Alert], None]) -> None:
        self._listeners.append(fn)

    def raise_(self, alert: Alert) -> bool:
        """Record ``alert``; returns False when its condition was already active."""
        with self._lock:
            if alert.key and alert.key in self._active:
                return False
            if alert.key:
                self._active[alert.key] = alert
            self._alerts.append(alert)
            self.total += 1
        level = {Severity.INFO: logging.INFO, Severity.WARNING: logging.WARNING}.get(
            alert.severity, logging.ERROR
        )
        _log.log(level, "%s", alert)
        for fn in list(self._listeners):
            try:
                fn(alert)
            except Exception:  # a broken listener must not break the caller
                _log.exception("alert listener failed")
        return True

    def clear(self, key: str) -> None:
        with self._lock:
            self._active.pop(key, None)

    def active(self) -> list[Alert]:
        with self._lock:
            return list(self._active.values())

    def since(self, total: int) -> tuple[list[Alert], int]:
        """Alerts raised after the first ``total`` ones (those still kept), and the new total."""
        with self._lock:
            k = min(self.total - total, len(self._alerts))
            return (list(self._alerts)[len(self._alerts) - k:] if k > 0 else []), self.total

    def recent(self, n: int = 20) -> list[Alert]:
        with self._lock:
            return list(self._alerts)[-n:]

    def __len__(self) -> int:
        with self._lock:
            return len(self._alerts)
