"""MCAP recorder (:class:`Recorder`) and crash recovery (:func:`recover`)."""

from .recovery import RecoveredMessage, RecoveryReader, RecoveryReport, recover, repair
from .schema import inline_refs, json_schema_for
from .writer import Recorder, RecorderConfig, RecorderStats

__all__ = [
    "Recorder", "RecorderConfig", "RecorderStats",
    "RecoveryReader", "RecoveryReport", "RecoveredMessage", "recover", "repair",
    "json_schema_for", "inline_refs",
]
