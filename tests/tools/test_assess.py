"""``fpr-log --assess``: a scripted flight checked from a recording written by the real MCAP recorder.

The synthetic flight follows a script with a leg angle of 40 deg (not the demo's 45:
the hold reference must come from the recorded teleop, not a constant), four legs
(n from the teleop's θ^d), the script's clock 100 s after the recorder's (the
origin is the offboard command), a roll set, a vx stick phase and a landing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from gcs.recorder.writer import Recorder, RecorderConfig
from gcs.teleop.phases import load_phases
from onboard.bus import keys
from onboard.messages import (
    AgentInfo,
    AgentTelemetry,
    Command,
    CommandAck,
    SimTruth,
    Teleop,
)
from tools.logs.assess import assess
from tools.logs.cli import main
from tools.logs.recording import read_recording

ROBOT = "quad4"
N = 4
ORIGIN_S = 100.0            # log time of script time 0
THETA_DEG = 40.0
SCRIPT = """\
- {t: 1.0, event: arm}
- {t: 2.0, event: offboard}
- {t: 3.0, axes: {vz: 1.0}}
- {t: 5.0, axes: {vz: 0.0}}
- {t: 10.0, set: {roll: 5.0}}
- {t: 14.0, set: {roll: 0.0}}
- {t: 17.0, axes: {vx: 0.6}}
- {t: 19.0, axes: {vx: 0.0}}
- {t: 21.0, event: land}
- {t: 27.0, end: true}
"""


def _q_roll(roll: float) -> list[float]:
    return [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]


def _state(t: float, disarms: bool) -> str:
    if t < 1.0:
        return "ready"
    if t < 2.0:
        return "armed"
    if t < 21.0:
        return "offboard"
    return "disarmed" if t >= 25.0 and disarms else "landing"


def record_scripted_flight(directory: Path, roll_error_deg: float = 0.0, agent3_disarms: bool = True) -> Path:
    rec = Recorder(RecorderConfig(directory=str(directory), compression="zstd", rotate_size_bytes=0,
                                  rotate_interval_s=0))
    rec.start()

    def put(topic: str, msg, t: float) -> None:
        rec.record_struct(topic, msg, log_time_ns=int((ORIGIN_S + t) * 1e9))

    th = math.radians(THETA_DEG)
    for k, (t, action) in enumerate(((1.0, "arm"), (2.0, "offboard"), (21.0, "land"))):
        put(keys.command(ROBOT), Command(id=k + 1, action=action, stamp_s=t, seq=k), t)
        for i in range(N):
            put(keys.agent_ack(ROBOT, i), CommandAck(id=k + 1, agent=i, action=action, result="accepted",
                                                    state="armed", stamp_s=t, seq=k), t + 0.05)
    for i in range(N):
        rec.record(keys.agent_alive(ROBOT, i), b'{"alive": true}', log_time_ns=int(ORIGIN_S * 1e9))
    for k in range(int(27.5 * 50)):
        t = k / 50.0
        z = 0.77 + 0.3 * min(max(t - 3.0, 0.0), 2.0) - 0.15 * min(max(t - 21.0, 0.0), 4.0)
        x = 0.25 * min(max(t - 17.0, 0.0), 2.0)
        roll_ref = math.radians(5.0) if 10.0 <= t < 14.0 else 0.0
        roll = (math.radians(5.0) if 10.5 <= t < 14.0 else 0.0) + math.radians(roll_error_deg)
        put(keys.sim_truth(ROBOT), SimTruth(t_s=t, q=[x, 0.0, z] + _q_roll(roll) + [th] * N, nu=[0.0] * (6 + N),
                                            stamp_s=t, seq=k), t)
        put(keys.teleop(ROBOT), Teleop(roll_rad=roll_ref, theta_rad=[th] * N, stamp_s=t, seq=k), t)
        if k % 5 == 0:
            for i in range(N):
                put(keys.agent_info(ROBOT, i), AgentInfo(agent=i, theta_rad=th, v_fp_mps=(0.0, 0.0, 0.0),
                                                         platform_rp_rad=(roll, 0.0), thrust_n=9.0,
                                                         stamp_s=t, seq=k), t)
                state = _state(t, agent3_disarms or i != 3)
                put(keys.agent_telemetry(ROBOT, i), AgentTelemetry(
                    agent=i, state=state, link_ok=True, armed=state in ("armed", "offboard", "landing"),
                    detection_rate_hz=20.0, loop_rate_hz=50.0, comm_mode="C", stamp_s=t, seq=k), t)
    rec.stop()
    (f,) = Path(directory).glob("*.mcap")
    return f


@pytest.fixture(scope="module")
def script(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("script") / "script.yaml"
    p.write_text(SCRIPT)
    return p


@pytest.fixture(scope="module")
def good_flight(tmp_path_factory) -> Path:
    return record_scripted_flight(tmp_path_factory.mktemp("good"))


def test_a_flight_that_followed_its_script_passes(good_flight, script):
    a = assess(read_recording(good_flight), load_phases(script))
    assert a.passed, "\n".join(a.lines())
    assert a.robot == ROBOT and a.n == N and not a.missing_topics
    m = a.metrics
    assert m["hold_ref_mean_theta_deg"] == pytest.approx(THETA_DEG, abs=1e-6)   # from the teleop, not 45
    assert m["hold_mean_theta_rmse_deg"] == pytest.approx(0.0, abs=1e-6)
    assert m["z_max_m"] - m["z_ground_m"] == pytest.approx(0.6, abs=0.01)
    assert m["set_roll_5_at_10s_err_deg"] < 0.1    # the 0.5 s lag is over by 2.5 s (one sample at 14 s is 0)
    assert m["move_vx_at_17s_m"] == pytest.approx(0.5, abs=0.03)
    assert m["z_final_m"] == pytest.approx(m["z_ground_m"], abs=1e-6)
    assert a.final_states == {i: "disarmed" for i in range(N)}
    assert all(a.acks[act] == {i: "accepted" for i in range(N)} for act in ("arm", "offboard", "land"))


def test_a_bad_flight_fails_naming_what(tmp_path, script):
    f = record_scripted_flight(tmp_path, roll_error_deg=6.0, agent3_disarms=False)
    a = assess(read_recording(f), load_phases(script))
    assert not a.passed
    why = a.failure()
    assert "hold roll RMSE (Table 4.2 C): 5.97 deg (limit 4.1 deg)" in why   # 6 deg off (the window ends at the set)
    assert "agent 3 disarmed at the end (states ready > armed > offboard > landing)" in why
    assert "pitch RMSE" not in why and "agent 2" not in why


def test_cli_assesses_writes_json_and_exits_by_the_result(good_flight, script, tmp_path, capsys):
    out = tmp_path / "a" / "assessment.json"
    assert main([str(good_flight), "--assess", str(script), "--assessment", str(out)]) == 0
    text = capsys.readouterr().out
    assert "assessment: PASSED" in text and f"robot {ROBOT}, n = {N}" in text
    d = json.loads(out.read_text())
    assert d["passed"] and d["failure"] is None and d["metrics"]["hold_ref_mean_theta_deg"] == pytest.approx(THETA_DEG)
    assert out.with_suffix(".txt").read_text().splitlines() == d["lines"]
    bad = record_scripted_flight(tmp_path / "bad", agent3_disarms=False)
    assert main([str(bad), "--assess", str(script)]) == 1
    assert "assessment: FAILED: agent 3 disarmed" in capsys.readouterr().out


def test_bad_script_or_options_are_one_line(good_flight, script, tmp_path, capsys):
    p = tmp_path / "noland.yaml"
    p.write_text(SCRIPT.replace("event: land", "axes: {vx: 0.0}"))
    assert main([str(good_flight), "--assess", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"fpr-log: {p}: no step with event 'land' (a flight needs arm, offboard, land)"
    assert main([str(good_flight), "--assessment", str(tmp_path / "x.json")]) == 2
    assert "--assessment needs --assess SCRIPT" in capsys.readouterr().err


def test_report_tables_follow_the_script_phases(good_flight, script, tmp_path, capsys):
    """The report's tracking table has one row per script phase, on the flight clock (origin: offboard)."""
    from tools.logs import extract_flight
    from tools.logs.segments import script_segments

    rec = read_recording(good_flight)
    segs = script_segments(rec, extract_flight(rec), load_phases(script))
    names = [s.name for s in segs]
    assert names == ["take-off", "hold", "set roll 5°", "set roll 0°", "move vx 0.6", "landing"]
    hold = segs[1]
    assert (hold.t0, hold.t1) == pytest.approx((7.0, 10.0))      # script 5+2 .. 10 s; recording starts at script 0
    assert main([str(good_flight), "--script", str(script), "--out", str(tmp_path / "r")]) == 0
    text = capsys.readouterr().out
    table = text.split("Tracking RMSE")[1].split("\n\n")[0]
    for n in names[:-1]:
        assert f"\n{n} " in table
    assert "phases of the GCS script" in text
    est = text.split("Onboard estimate − simulator truth per phase")[1].split("\n\n")[0]
    hold_row = next(ln for ln in est.splitlines() if ln.startswith("hold "))
    assert hold_row.split()[-6:] == ["0.00"] * 6      # the agents' estimates are the truth here: θ_0..3, roll, pitch
    html = (tmp_path / "r" / "report.html").read_text()
    assert "<td>set roll 5°</td>" in html
