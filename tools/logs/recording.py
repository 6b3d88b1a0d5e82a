"""Read an MCAP recording of the bus, tolerating a crashed recorder.

Uses the ground station's own streaming reader
(:class:`gcs.recorder.recovery.RecoveryReader`), which yields every intact
message up to the first damage and says where and why it stopped — so a
truncated file is analysed up to the damage and the report says so.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.recorder.recovery import UnreadableRecording, open_recording

__all__ = ["LogReadError", "Recording", "read_recording"]

#: the recording cannot be read at all (one line naming the file)
LogReadError = UnreadableRecording


@dataclass
class Recording:
    path: str
    topics: dict[str, list[tuple[float, dict[str, Any]]]] = field(default_factory=dict)
    complete: bool = False
    stop_reason: str = ""
    bytes_ok: int = 0
    file_size: int = 0
    messages: int = 0
    undecodable: int = 0

    @property
    def damage(self) -> str | None:
        """None for a complete file, else where reading stopped and why."""
        if self.complete:
            return None
        return f"read up to byte {self.bytes_ok} of {self.file_size}: {self.stop_reason}"

    @property
    def t0(self) -> float:
        ts = [s[0][0] for s in self.topics.values() if s]
        return min(ts) if ts else 0.0


def read_recording(path: str | Path, progress: Callable[[int, int], None] | None = None) -> Recording:
    """All intact messages by topic as (log time [s], decoded JSON)."""
    p = Path(path)
    reader = open_recording(p)
    rec = Recording(str(p))
    rep = reader.report
    last = 0
    for rm in reader.messages():
        try:
            data = json.loads(rm.message.data)
        except (ValueError, UnicodeDecodeError):
            rec.undecodable += 1
            continue
        rec.topics.setdefault(rm.topic, []).append((rm.message.log_time * 1e-9, data))
        if progress is not None and rep.bytes_ok != last:
            last = rep.bytes_ok
            progress(rep.bytes_ok, rep.file_size)
    rec.complete, rec.stop_reason = rep.complete, rep.reason
    rec.bytes_ok, rec.file_size, rec.messages = rep.bytes_ok, rep.file_size, rep.messages
    if progress is not None:
        progress(rep.file_size, rep.file_size)
    if rec.messages == 0 and not rec.complete:
        raise LogReadError(f"{p}: no intact message ({rep.reason})")
    return rec
