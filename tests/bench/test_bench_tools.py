"""Benchmarks of the tools and of the max-thrust observer (run with --benchmark-enable).

The observer runs in the agent's control loop (50-250 Hz): one update must be
a few µs.  The calibration of a 120 s log and the reading of a PX4 ULog are
offline, but should stay well under a second.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from onboard.estimation.max_thrust import G, MaxThrustObserver, MaxThrustVelocityObserver
from tools.battery_calibration import calibrate, read_log
from tools.battery_calibration.config_writer import update_battery_text
from tools.battery_calibration.synthetic import simulate_hover_flight

PX4_LOG = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "ulog" / "sample_px4_events.ulg"


def test_bench_observer_c4_update(benchmark) -> None:
    obs = MaxThrustObserver(K_I=1.0, f_max0=38.0)
    state = {"t": 0.0}

    def step():
        state["t"] += 0.004
        return obs.update(state["t"], 0.26, 9.9, 1.0)

    f = benchmark(step)
    assert 30.0 < f < 45.0


def test_bench_observer_c6_update(benchmark) -> None:
    obs = MaxThrustVelocityObserver(K_I=1.0, f_max0=38.0)
    state = {"t": 0.0}

    def step():
        state["t"] += 0.004
        return obs.update(state["t"], 0.26, 0.01, -G, 1.0)

    f = benchmark(step)
    assert 30.0 < f < 45.0


@pytest.fixture(scope="module")
def hover_log():
    return simulate_hover_flight(hover_s=120.0, rate_hz=100.0, seed=1)


def test_bench_calibrate_120s_log(benchmark, hover_log) -> None:
    res = benchmark(calibrate, hover_log)
    assert res.fit.r2 > 0.99


@pytest.mark.skipif(not PX4_LOG.exists(), reason="real PX4 log not present")
def test_bench_read_px4_ulog(benchmark) -> None:
    log = benchmark(read_log, PX4_LOG)
    assert len(log) > 7000


def test_bench_config_update(benchmark) -> None:
    text = "# agent\nid: 1\nbattery:\n  a_f: 7.0  # old\n  b_f: -50.0\ncamera: {fx: 500}\n" * 1
    out = benchmark(update_battery_text, text, 8.02, -61.66, "bench")
    assert "a_f: 8.02" in out
