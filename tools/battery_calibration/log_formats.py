"""Any supported hover log into a :class:`.hoverlog.HoverLog`, the reader chosen by content.

PX4 ``.ulg`` (:mod:`.px4_ulog`), the ground station's MCAP recordings
(:mod:`.mcap_log`), our CSV / NPZ exports (:mod:`.hoverlog`). The readers
import :mod:`.hoverlog`; this module imports them (one way, no cycle).
"""

from __future__ import annotations

from pathlib import Path

from .hoverlog import HoverLog, LogError, read_csv, read_npz
from .mcap_log import read_mcap
from .px4_ulog import read_ulog

__all__ = ["read_log"]


def read_log(path: str | Path, *, mcap_options: dict | None = None, **ulog_options) -> HoverLog:
    """Read any supported log, choosing the reader by content (then suffix).

    ``ulog_options`` go to :func:`.px4_ulog.read_ulog`, ``mcap_options``
    (``agent``, ``robot_config``, ``mass``) to :func:`.mcap_log.read_mcap`.
    """
    mcap_options = mcap_options or {}
    p = Path(path)
    if not p.exists():
        raise LogError(f"{p}: no such file")
    if not p.is_file():
        raise LogError(f"{p}: not a regular file")
    try:
        with p.open("rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise LogError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if not head:
        raise LogError(f"{p}: file is empty")
    if head.startswith(b"ULog\x01\x12\x35"):
        return read_ulog(p, **ulog_options)
    if head.startswith(b"\x89MCAP"):
        return read_mcap(p, **mcap_options)
    if head.startswith(b"PK\x03\x04"):
        return read_npz(p)
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return read_csv(p)
    if suffix == ".ulg":
        raise LogError(f"{p}: not a ULog file (bad magic {head[:7]!r})")
    if suffix == ".npz":
        raise LogError(f"{p}: not a readable NPZ archive (bad magic {head[:4]!r})")
    if suffix == ".mcap":
        raise LogError(f"{p}: not an MCAP file (bad magic {head[:8]!r})")
    raise LogError(f"{p}: unknown log format (expected .mcap, .ulg, .csv or .npz)")
