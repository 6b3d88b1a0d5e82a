"""Merging a PX4 ULog: its own vehicle's log of this flight is merged (with its match quality),
the two unrelated real ULogs (other vehicles, other flights) are refused with a one-line reason."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tools.logs import extract_flight, read_recording
from tools.logs.cli import main
from tools.logs.ulog_merge import AgentIdentity, MergeError, merge_ulog, read_ulog_track

from .test_logs import record_flight

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "ulog"
EVENTS = DATA / "sample_px4_events.ulg"
TAGGED = DATA / "sample_logging_tagged_and_default_params.ulg"
SHIFT_S = 5.0


def _need(p: Path) -> Path:
    if not p.exists():
        pytest.skip(f"real PX4 log not found at {p}")
    return p


@pytest.fixture(scope="module")
def px4_112(tmp_path_factory) -> Path:
    """The real SITL log as PX4 1.12 wrote them: no vehicle_thrust_setpoint, no actuator_controls_0."""
    from pyulog import ULog
    u = ULog(str(_need(EVENTS)))
    u._data_list = [d for d in u.data_list if d.name not in ("vehicle_thrust_setpoint", "actuator_controls_0")]
    p = tmp_path_factory.mktemp("u") / "px4_112.ulg"
    u.write_ulog(str(p))
    return p


@pytest.fixture(scope="module")
def own_flight(tmp_path_factory) -> Path:
    """Agent 0 sends the thrust the real ULog logged, seen 5 s later on the ground station's wall clock."""
    u = read_ulog_track(_need(EVENTS))
    t0_ns = int((u.utc_start_s - SHIFT_S) * 1e9)
    return record_flight(tmp_path_factory.mktemp("own"), duration=32.0, t0_ns=t0_ns,
                         ulog_u=lambda t: float(np.interp(t - SHIFT_S, u.t, u.u_f)))


def test_px4_112_thrust_from_the_rates_setpoint(px4_112):
    u = read_ulog_track(px4_112)
    assert u.thrust_source == "vehicle_rates_setpoint.thrust_body[2]"
    ref = read_ulog_track(EVENTS)
    assert ref.thrust_source == "vehicle_thrust_setpoint.xyz[2]"
    same = np.abs(np.interp(ref.t, u.t, u.u_f) - ref.u_f) < 0.02    # the same collective thrust
    assert same.mean() > 0.99 and u.u_f.max() > 0.5
    assert u.sysid == 1 and u.utc_start_s == pytest.approx(1710773350.3, abs=1.0)


@pytest.mark.parametrize("which", ["px4", "px4_112"])
def test_the_vehicles_own_log_is_merged_with_its_quality(own_flight, px4_112, which, capsys):
    log = EVENTS if which == "px4" else px4_112
    assert main([str(own_flight), "--ulog", f"0={log}"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("ULog"))
    off = float(line.split("clock offset ")[1].split(" s")[0])
    assert off == pytest.approx(SHIFT_S, abs=0.15)
    assert "correlation 0.99" in line or "correlation 1.00" in line
    assert "covers 8" in line and "UTC clock agrees" in line


def test_unrelated_real_ulogs_are_refused(tmp_path, capsys):
    """A demo-like flight of today against the public logs of 2022 / 2024."""
    f = record_flight(tmp_path, duration=32.0, t0_ns=1_796_000_000 * 10**9,
                      ulog_u=lambda t: 0.3 + 0.05 * math.sin(0.8 * t) + 0.1 * (t > 12))
    for log in (_need(EVENTS), _need(TAGGED)):
        for agent in (0, 1):
            assert main([str(f), "--ulog", f"{agent}={log}"]) == 0
            out = capsys.readouterr().out
            assert not any(ln.startswith("ULog ") for ln in out.splitlines())
            (why,) = [ln for ln in out.splitlines() if "ULog not merged" in ln]
            assert str(log) in why
            assert "another flight" in why or "not agent" in why


def test_unrelated_log_at_the_same_time_is_refused_on_its_thrust(tmp_path):
    """Even with the clocks agreeing, another flight's thrust does not match ours."""
    u = read_ulog_track(_need(EVENTS))
    f = record_flight(tmp_path, duration=32.0, t0_ns=int((u.utc_start_s - 1.0) * 1e9),
                      ulog_u=lambda t: 0.3 + 0.05 * math.sin(0.8 * t) + 0.1 * (t > 12))
    fl = extract_flight(read_recording(f))
    with pytest.raises(MergeError, match="not agent 0's log of this flight: thrust correlation"):
        merge_ulog(fl, 0, EVENTS, None, fl.t0)
    with pytest.raises(MergeError, match="the ULog spans 9.7 s, the agent flew 31.9 s"):
        merge_ulog(fl, 0, _need(TAGGED), None, None)


def test_another_vehicles_log_is_refused_on_identity(own_flight):
    fl = extract_flight(read_recording(own_flight))
    with pytest.raises(MergeError, match="ULog of system id 1, agent 0 flies sysid 2 .*another vehicle"):
        merge_ulog(fl, 0, EVENTS, AgentIdentity(sysid=2, source="uav1.yaml"), fl.t0)
    tr = merge_ulog(fl, 0, EVENTS, AgentIdentity(sysid=1, source="uav1.yaml"), fl.t0)
    assert "sysid 1 = agent's" in tr.quality() and tr.coverage >= 0.8 and 0.7 < tr.gain < 1.45


def test_a_shifted_copy_without_utc_must_still_cover_the_flight(own_flight):
    """Without UTC, a ULog sliding along our flight is only accepted where it covers most of it."""
    fl = extract_flight(read_recording(own_flight))
    tr = merge_ulog(fl, 0, EVENTS, None, None)
    assert tr.offset_s == pytest.approx(SHIFT_S, abs=0.15) and "UTC" not in tr.quality()
