"""fpr-log on recordings written by the ground station's real MCAP recorder."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.recorder.writer import Recorder, RecorderConfig
from onboard.bus import keys
from onboard.messages import AgentInfo, AgentTelemetry, SimTruth, Teleop
from tools.battery_calibration import read_log
from tools.logs import compute_metrics, extract_flight, read_recording
from tools.logs.cli import main
from tools.logs.ulog_merge import align_offset

T0_NS = 1_700_000_000 * 10**9
ROBOT = "fpr1"
ROLL_BIAS_DEG = 1.0     # truth roll = reference + 1 deg  -> RMSE exactly 1 deg
EST_NOISE_DEG = 0.5


def _quat_rp(roll: float, pitch: float) -> list[float]:
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return [cr * cp, sr * cp, cr * sp, -sr * sp]


def record_flight(directory: Path, duration=30.0, ulog_u=None, chunk=16384) -> Path:
    """3 agents, teleop steps in roll, simulator truth; thrust saturates twice (agent 1)."""
    rng = np.random.default_rng(0)
    rec = Recorder(RecorderConfig(directory=str(directory), compression="zstd", chunk_size_bytes=chunk,
                                  rotate_size_bytes=0, rotate_interval_s=0))
    rec.start()
    n = 3
    theta_ref = math.radians(45.0)
    for k in range(int(duration * 50)):
        t = k / 50.0
        ns = T0_NS + int(t * 1e9)
        roll_ref = math.radians(5.0) if (t // 5) % 2 else 0.0
        if k % 5 == 0:
            rec.record_struct(keys.teleop(ROBOT), Teleop(roll_rad=roll_ref, theta_rad=[theta_ref] * n,
                                                         stamp_s=t, seq=k), log_time_ns=ns)
        roll = roll_ref + math.radians(ROLL_BIAS_DEG)
        th = [theta_ref + 0.01 * i for i in range(n)]
        rec.record_struct(keys.sim_truth(ROBOT), SimTruth(t_s=t, q=[0, 0, 1] + _quat_rp(roll, 0.0) + th,
                                                          nu=[0.0] * (6 + n), stamp_s=t, seq=k), log_time_ns=ns)
        for i in range(n):
            e = [float(x) for x in np.radians(rng.normal(0, EST_NOISE_DEG, 3))]
            rec.record_struct(keys.agent_info(ROBOT, i), AgentInfo(
                agent=i, theta_rad=th[i] + e[0], v_fp_mps=(0.0, 0.0, 0.0),
                platform_rp_rad=(roll + e[1], e[2]), thrust_n=8.0, stamp_s=t, seq=k), log_time_ns=ns + i)
            if k % 5 == 0:
                u = 0.3 if ulog_u is None or i != 0 else float(ulog_u(t))
                if i == 1 and (10.0 <= t < 11.0 or 20.0 <= t < 20.5):
                    u = 0.995
                rec.record_struct(keys.agent_telemetry(ROBOT, i), AgentTelemetry(
                    agent=i, state="offboard", link_ok=True, armed=True, battery_v=12.4 - 0.01 * t,
                    f_max_n=30.0 - 0.05 * t, detection_rate_hz=19.0 + i, ekf_stale=(i == 2 and t < 3.0),
                    thrust_norm=u, loop_rate_hz=50.0, loop_period_mean_s=0.02, loop_overruns=k // 100,
                    stamp_s=t, seq=k), log_time_ns=ns + 10 + i)
    rec.stop()
    files = sorted(Path(directory).glob("*.mcap"))
    assert len(files) == 1
    return files[0]


@pytest.fixture(scope="module")
def flight_file(tmp_path_factory):
    return record_flight(tmp_path_factory.mktemp("rec"))


def test_tables_from_a_recorded_flight(flight_file):
    rec = read_recording(flight_file)
    assert rec.complete and rec.damage is None
    fl = extract_flight(rec)
    assert fl.robot == ROBOT and sorted(fl.agents) == [0, 1, 2]
    m = compute_metrics(fl)
    # truth roll = reference + 1 deg; pitch and mean leg angle: truth theta mean = 45.01 deg
    assert m.values["rmse_roll_deg"] == pytest.approx(ROLL_BIAS_DEG, abs=0.02)
    assert m.values["rmse_pitch_deg"] == pytest.approx(0.0, abs=1e-6)
    assert m.values["rmse_theta_deg"] == pytest.approx(math.degrees(0.01), abs=1e-3)
    # estimation error against truth ~ the injected 0.5 deg noise
    for i in range(3):
        assert m.values[f"agent{i}_theta_est_rmse_deg"] == pytest.approx(EST_NOISE_DEG, rel=0.15)
    assert m.values["agent1_saturation_events"] == 2 and m.values["agent0_saturation_events"] == 0
    titles = " ".join(t.title for t in m.tables)
    for needle in ("Tables 4.2", "Table 4.6", "Table 4.8", "saturation", "loop timing", "observer"):
        assert needle in titles
    det = next(t for t in m.tables if "4.8" in t.title)
    assert det.rows[2][2] == "90.0"     # agent 2's EKF was stale for the first 3 s of 30


def test_cli_writes_pngs_and_self_contained_html(flight_file, tmp_path, capsys):
    out = tmp_path / "report"
    assert main([str(flight_file), "--out", str(out), "--progress", "on"]) == 0
    text = capsys.readouterr().out
    assert "Tracking RMSE" in text and "agents 0, 1, 2" in text
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3 and "<table>" in html and "src='http" not in html
    for name in ("tracking", "agents", "battery"):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"


def test_truncated_recording_is_read_up_to_the_damage(flight_file, tmp_path, capsys):
    data = flight_file.read_bytes()
    cut = tmp_path / "crashed.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    rec = read_recording(cut)
    full = read_recording(flight_file)
    assert not rec.complete and 0 < rec.messages < full.messages
    assert "read up to byte" in rec.damage
    out = tmp_path / "r"
    assert main([str(cut), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "WARNING: recording damaged, read up to byte" in text
    assert "Recording damaged" in (out / "report.html").read_text()


def test_clock_alignment_recovers_a_known_offset():
    t = np.arange(0, 30, 0.01)
    x = np.sin(0.7 * t) + (t > 12) * 0.5
    off, corr = align_offset(t + 7.25, x, t, x)
    assert off == pytest.approx(7.25, abs=0.06) and corr > 0.99


def test_px4_ulog_merged_into_the_flight(tmp_path, px4_log, capsys):
    """Agent 0's thrust is the real ULog's, seen 5 s later on the ground-station clock."""
    hl = read_log(px4_log)
    shift = 5.0
    f = record_flight(tmp_path, duration=32.0, ulog_u=lambda t: np.interp(t - shift, hl.t, hl.u_f))
    assert main([str(f), "--ulog", f"0={px4_log}"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("ULog"))
    off = float(line.split("clock offset ")[1].split(" s")[0])
    assert off == pytest.approx(shift, abs=0.15)


@pytest.mark.parametrize("content,needle", [
    (None, "no such file"), (b"", "file is empty"), (b"not mcap at all", "not an MCAP file"),
])
def test_bad_recordings_are_one_line(tmp_path, capsys, content, needle):
    p = tmp_path / "x.mcap"
    if content is not None:
        p.write_bytes(content)
    assert main([str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_bad_ulog_is_reported_not_fatal(flight_file, tmp_path, capsys):
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"garbage" * 10)
    assert main([str(flight_file), "--ulog", f"0={bad}"]) == 0
    assert "ULog not merged" in capsys.readouterr().out
    assert main([str(flight_file), "--ulog", "zero=x.ulg"]) == 2
