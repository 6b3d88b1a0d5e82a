"""Logging while the terminal UI runs: to a file and to the UI's log pane, never the terminal.

A :class:`logging.StreamHandler` on stderr/stdout (``logging.basicConfig``)
writes straight to the terminal and so over the textual screen.
:func:`tui_logging` takes every such handler off every logger while the UI
runs, logs to a file and into a bounded buffer the UI drains into its log pane
(:class:`PaneHandler`), routes :mod:`warnings` through logging, and puts
everything back afterwards.

The log file, unless given (``fpr-gcs run --log-file``): next to the
recordings, ``<recorder.directory>/<recorder.prefix>_gcs_<UTC stamp>.log``
(the stamp as in the MCAP file names, :mod:`gcs.recorder.writer`).
"""

from __future__ import annotations

import contextlib
import logging
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path

__all__ = ["PaneHandler", "default_log_path", "tui_logging", "LOG_FORMAT"]

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


class PaneHandler(logging.Handler):
    """Keep the last ``maxlen`` formatted records for the UI (thread-safe; any thread may log).

    Records of the loggers ``exclude`` (default ``gcs.alerts``: the UI shows the
    alerts in their own pane) are left out; the log file still has them.
    """

    def __init__(self, maxlen: int = 2000, level: int = logging.NOTSET,
                 exclude: tuple[str, ...] = ("gcs.alerts",)) -> None:
        super().__init__(level)
        self.exclude = exclude
        self._lines: deque[tuple[int, str]] = deque(maxlen=maxlen)
        self._lock2 = threading.Lock()
        self.total = 0  # records seen (monotonic)
        self.setFormatter(logging.Formatter(LOG_FORMAT, "%H:%M:%S"))

    def emit(self, record: logging.LogRecord) -> None:
        if record.name in self.exclude:
            return
        try:
            line = self.format(record)
        except Exception:
            self.handleError(record)
            return
        with self._lock2:
            self._lines.append((record.levelno, line))
            self.total += 1

    def drain(self) -> list[tuple[int, str]]:
        """The records kept since the last drain, oldest first."""
        with self._lock2:
            out = list(self._lines)
            self._lines.clear()
        return out


def default_log_path(directory: str | Path, prefix: str, now_s: float | None = None) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(time.time() if now_s is None else now_s))
    return Path(directory) / f"{prefix}_gcs_{stamp}.log"


def _terminal_handler(h: logging.Handler) -> bool:
    if isinstance(h, logging.FileHandler) or not isinstance(h, logging.StreamHandler):
        return False
    return h.stream in (sys.stderr, sys.stdout, sys.__stderr__, sys.__stdout__) or getattr(h.stream, "isatty", lambda: False)()


def _all_loggers() -> list[logging.Logger]:
    out = [logging.getLogger()]
    out += [lg for lg in list(logging.Logger.manager.loggerDict.values()) if isinstance(lg, logging.Logger)]
    return out


@contextlib.contextmanager
def tui_logging(path: Path | None, pane: PaneHandler | None = None) -> Iterator[PaneHandler]:
    """While the block runs: terminal handlers off, records to ``path`` (if given) and ``pane``."""
    pane = pane or PaneHandler()
    removed: list[tuple[logging.Logger, logging.Handler]] = []
    for lg in _all_loggers():
        for h in list(lg.handlers):
            if _terminal_handler(h):
                lg.removeHandler(h)
                removed.append((lg, h))
    root = logging.getLogger()
    ours: list[logging.Handler] = [pane]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = logging.FileHandler(path, encoding="utf-8")
        fh.setFormatter(logging.Formatter(LOG_FORMAT))
        ours.append(fh)
    for h in ours:
        root.addHandler(h)
    logging.captureWarnings(True)
    last_resort, logging.lastResort = logging.lastResort, pane  # type: ignore[assignment]
    try:
        yield pane
    finally:
        logging.lastResort = last_resort
        logging.captureWarnings(False)
        for h in ours:
            root.removeHandler(h)
            if h is not pane:
                h.close()
        for lg, h in removed:
            lg.addHandler(h)
