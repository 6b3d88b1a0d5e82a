"""Flight log analysis (``fpr-log``): our MCAP recordings, optionally merged
with the PX4 ULog of each quadrotor; thesis-style tables, PNG plots and one
self-contained HTML report."""

from .flight import Flight, extract_flight
from .metrics import compute_metrics
from .recording import LogReadError, Recording, read_recording

__all__ = ["Flight", "LogReadError", "Recording", "compute_metrics", "extract_flight", "read_recording"]
