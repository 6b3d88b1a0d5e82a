from __future__ import annotations

from pathlib import Path

import pytest

from tools.battery_calibration.synthetic import SyntheticTruth, simulate_hover_flight

PX4_LOG = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "ulog" / "sample_px4_events.ulg"


@pytest.fixture(scope="session")
def px4_log() -> Path:
    # PX4/pyulog test/sample_px4_events.ulg (BSD-3-Clause), see ../shared/data/README.md
    if not PX4_LOG.exists():
        pytest.skip(f"real PX4 log not found at {PX4_LOG}")
    return PX4_LOG


TRUTH = SyntheticTruth()


@pytest.fixture(scope="session")
def hover_log():
    """A 120 s hover at 100 Hz, like the thesis' calibration flight (Fig. C.1)."""
    return simulate_hover_flight(TRUTH, hover_s=120.0, rate_hz=100.0, seed=1)
