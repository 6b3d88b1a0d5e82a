"""fpr-log on recordings written by the ground station's real MCAP recorder."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.recorder.writer import Recorder, RecorderConfig
from onboard.bus import keys
from onboard.messages import AgentInfo, AgentTelemetry, SimTruth, Teleop
from tools.logs import compute_metrics, extract_flight, read_recording
from tools.logs import thesis_tables as tt
from tools.logs.cli import main
from tools.logs.segments import detect_segments
from tools.logs.ulog_merge import align_offset

T0_NS = 1_700_000_000 * 10**9
ROBOT = "fpr1"
ROLL_BIAS_DEG = 1.0     # in flight: truth roll = reference + 1 deg  -> in-flight RMSE exactly 1 deg
EST_NOISE_DEG = 0.5
TAKEOFF_S, CLIMB_S = 2.0, 0.5     # on the ground before, at 1 m after TAKEOFF_S + CLIMB_S
F_MAX_GROUND, F_MAX_AIR = 50.0, 30.0


def _quat_rp(roll: float, pitch: float) -> list[float]:
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return [cr * cp, sr * cp, cr * sp, -sr * sp]


def height(t: float, duration: float) -> float:
    up = min(max((t - TAKEOFF_S) / CLIMB_S, 0.0), 1.0)
    down = min(max((t - (duration - TAKEOFF_S - CLIMB_S)) / CLIMB_S, 0.0), 1.0)
    return up - down


def record_flight(directory: Path, duration=30.0, ulog_u=None, chunk=16384, t0_ns=T0_NS) -> Path:
    """3 agents, teleop steps in roll, simulator truth; take-off at 2 s, landed 2 s before the end;
    thrust saturates twice (agent 1); on the ground the roll error is 0 and f̂_max is 50 N."""
    rng = np.random.default_rng(0)
    rec = Recorder(RecorderConfig(directory=str(directory), compression="zstd", chunk_size_bytes=chunk,
                                  rotate_size_bytes=0, rotate_interval_s=0))
    rec.start()
    n = 3
    theta_ref = math.radians(45.0)
    for k in range(int(duration * 50)):
        t = k / 50.0
        ns = t0_ns + int(t * 1e9)
        z = height(t, duration)
        air = z > 0.02       # below the detector's 5 cm: in flight for the fixture, ground for fpr-log
        roll_ref = math.radians(5.0) if (t // 5) % 2 else 0.0
        if k % 5 == 0:
            rec.record_struct(keys.teleop(ROBOT), Teleop(roll_rad=roll_ref, theta_rad=[theta_ref] * n,
                                                         stamp_s=t, seq=k), log_time_ns=ns)
        roll = roll_ref + math.radians(ROLL_BIAS_DEG) if air else roll_ref
        th = [theta_ref + 0.01 * i for i in range(n)]
        rec.record_struct(keys.sim_truth(ROBOT), SimTruth(t_s=t, q=[0.1 * t, 0, z] + _quat_rp(roll, 0.0) + th,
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
                    f_max_n=F_MAX_AIR - 0.05 * t if air else F_MAX_GROUND, detection_rate_hz=19.0 + i,
                    ekf_stale=(i == 2 and 10.0 <= t < 13.0), thrust_norm=u, loop_rate_hz=50.0,
                    loop_period_mean_s=0.02, loop_jitter_p99_s=0.001 * (i + 1), loop_overruns=k // 100,
                    marker_age_s=0.05, stamp_s=t, seq=k), log_time_ns=ns + 10 + i)
    rec.stop()
    files = sorted(Path(directory).glob("*.mcap"))
    assert len(files) == 1
    return files[0]


@pytest.fixture(scope="module")
def flight_file(tmp_path_factory):
    return record_flight(tmp_path_factory.mktemp("rec"))


def test_flight_segments_are_detected_from_the_truth(flight_file):
    segs = detect_segments(extract_flight(read_recording(flight_file)))
    assert [(s.name, s.in_flight) for s in segs] == [("ground", False), ("flight 1", True), ("ground", False)]
    assert segs[1].t0 == pytest.approx(TAKEOFF_S + 0.025 * CLIMB_S * 2, abs=0.05)
    assert segs[1].t1 == pytest.approx(30.0 - TAKEOFF_S - 0.05 * CLIMB_S, abs=0.05)


def test_tables_in_flight_by_default_with_the_thesis_values(flight_file):
    rec = read_recording(flight_file)
    assert rec.complete and rec.damage is None
    fl = extract_flight(rec)
    assert fl.robot == ROBOT and sorted(fl.agents) == [0, 1, 2]
    m = compute_metrics(fl)
    # in flight: truth roll = reference + 1 deg; on the ground 0 -> the whole-recording figure is lower
    assert m.values["rmse_roll_deg"] == pytest.approx(ROLL_BIAS_DEG, abs=0.02)
    assert m.values["whole_rmse_roll_deg"] == pytest.approx(ROLL_BIAS_DEG * math.sqrt(25.0 / 30.0), abs=0.03)
    assert m.values["rmse_pitch_deg"] == pytest.approx(0.0, abs=1e-6)
    # thesis "mean θ_l": mean of the legs' RMSEs, legs off by 0, 0.01, 0.02 rad
    assert m.values["rmse_theta_deg"] == pytest.approx(math.degrees(0.01), abs=1e-3)
    for i in range(3):
        assert m.values[f"agent{i}_theta_est_rmse_deg"] == pytest.approx(EST_NOISE_DEG, rel=0.15)
    assert m.values["agent1_saturation_events"] == 2 and m.values["agent0_saturation_events"] == 0
    titles = " ".join(t.title for t in m.tables)
    for needle in ("Tables 4.2, 4.3, 4.7", "Table 4.6", "Table 4.8", "saturation", "loop timing", "observer"):
        assert needle in titles
    trk = m.tables[0]
    assert all(("RMS" in h or "max|e|" in h) for h in trk.header[2:7])   # every error column says which
    thesis = {r[0]: r[2:5] for r in trk.rows[-trk.thesis_rows:]}
    assert thesis["thesis Table 4.2 C-controller"] == ["4.1", "2.9", "2.8"]
    assert thesis["thesis Table 4.7 Scenario II"] == ["4.6", "5.9", "5.3"]
    assert trk.thesis_rows == sum(len(t.columns) for t in tt.TRACKING_TABLES)
    assert [r[0] for r in trk.rows[:3]] == ["flight 1", "all (in flight)", "whole recording (incl. ground)"]
    det = next(t for t in m.tables if "4.8" in t.title)
    assert "%" in det.header[1] and "Hz" not in " ".join(det.header)
    assert [r[1] for r in det.rows] == ["95.0", "100.0", "100.0"]          # 19, 20, 21 Hz of 20 fps
    assert float(det.rows[2][3]) == pytest.approx(100 * (1 - 3.0 / 25.0), abs=1.0)   # stale 3 s of 25 in flight
    assert det.rows[0][4:] == ["93.1", "95.3"]                                # Table 4.8, UAV 1
    obs = next(t for t in m.tables if "observer" in t.title)
    assert all(float(r[3]) <= F_MAX_AIR for r in obs.rows)                   # the 50 N on the ground left out


def test_whole_recording_on_request(flight_file):
    m = compute_metrics(extract_flight(read_recording(flight_file)), in_flight_only=False)
    assert m.values["rmse_roll_deg"] == m.values["whole_rmse_roll_deg"] < 0.95
    obs = next(t for t in m.tables if "observer" in t.title)
    assert float(obs.rows[0][3]) == F_MAX_GROUND


def test_cli_writes_figures_and_a_self_contained_html(flight_file, tmp_path, capsys):
    out = tmp_path / "report"
    cfg = tmp_path / "config"
    cfg.mkdir()
    for i in range(3):
        (cfg / f"uav{i + 1}.yaml").write_text(f"agent: {i}\nlink: {{sysid: {i + 1}}}\nbattery: {{a_f: 8.0, b_f: -70.0}}\n"
                                              "gains_config: config/gains.yaml\ncamera: {fps: 25.0}\n")
    assert main([str(flight_file), "--out", str(out), "--progress", "on", "--config", str(cfg)]) == 0
    text = capsys.readouterr().out
    assert "Tracking RMSE" in text and "agents 0, 1, 2" in text
    assert "recorded: 2023-11-14 22:13:20 UTC" in text
    assert "agent 1 config: sysid 2" in text and "gains: law pid" in text and "git revision" in text
    assert "not recorded: EKF innovations" in text
    html = (out / "report.html").read_text()
    figs = ("tracking", "estimate_error", "trajectory", "ekf", "detections", "loop_timing", "saturation",
            "battery", "f_max")
    assert html.count("data:image/png;base64,") == len(figs) >= 8 and "<table>" in html and "src='http" not in html
    for name in figs:
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert "report generated" in html and "thesis Table 4.2 C-controller" in html
    # detections against the configured 25 fps
    assert "detection_rate_hz / 25 fps (agent config)" in html


def test_figures_carry_phase_markers_and_units(flight_file):
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from tools.logs.report import make_figures

    fl = extract_flight(read_recording(flight_file))
    segs = detect_segments(fl)
    opened = []
    orig = plt.subplots

    def spy(*a, **k):
        fig, axs = orig(*a, **k)
        opened.append(fig)
        return fig, axs

    plt.subplots = spy
    try:
        figs = make_figures(fl, [], segs, None, 0.98, segs)
    finally:
        plt.subplots = orig
    assert len(figs) == 9
    for fig in opened:
        for ax in fig.axes:
            if ax.get_xlabel() == "t [s]" or ax.get_shared_x_axes().get_siblings(ax) != [ax]:
                starts = sorted(float(ln.get_xdata()[0]) for ln in ax.lines if ln.get_gid() == "phase")
                assert starts == pytest.approx([s.t0 for s in segs])   # a marker per phase
            if ax.get_ylabel():
                assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel()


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
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "ULog not merged" in ln)
    assert "not a readable ULog" in line
    assert main([str(flight_file), "--ulog", "zero=x.ulg"]) == 2
    assert main([str(flight_file), "--config", str(tmp_path / "nope")]) == 2


def test_flight_segments_without_truth_from_armed_offboard_agents():
    from tools.logs.flight import AgentSeries, Flight

    t = np.arange(0.0, 20.0, 0.1)
    state = np.where(t < 3, "ready", np.where(t < 15, "offboard", np.where(t < 17, "landing", "disarmed")))
    agents = {}
    for i in range(2):
        a = AgentSeries(i)
        a.tel_t, a.state, a.armed = t, state, (t >= 2.0 + i) & (t < 17.0)     # agent 1 arms a second later
        agents[i] = a
    e = np.zeros(0)
    fl = Flight("r", 0.0, agents, e, e, e, np.zeros((0, 0)), e, np.zeros((0, 3)), e, e, np.zeros((0, 0)))
    segs = detect_segments(fl)
    assert [(s.name, s.in_flight) for s in segs] == [("ground", False), ("flight 1", True), ("ground", False)]
    assert segs[1].t0 == pytest.approx(3.0) and segs[1].t1 == pytest.approx(16.9)


def test_header_reads_mcap_metadata_and_attachments(tmp_path, capsys):
    """Metadata records and a gains attachment (written by the mcap library) reach the header."""
    import json

    from mcap.writer import Writer

    p = tmp_path / "meta.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start()
        w.add_metadata("fpr.software", {"version": "9.9.9", "git_revision": "abc123def456"})
        gains = (Path(__file__).resolve().parents[2] / "config" / "gains.yaml").read_bytes()
        w.add_attachment(create_time=T0_NS, log_time=T0_NS, name="config/gains.yaml", media_type="application/yaml",
                         data=gains)
        ch = w.register_channel(topic=keys.teleop(ROBOT), message_encoding="json", schema_id=0)
        for k in range(10):
            w.add_message(channel_id=ch, log_time=T0_NS + k * 10**8, publish_time=T0_NS + k * 10**8,
                          data=json.dumps({"roll_rad": 0.0, "theta_rad": [0.7] * 3}).encode())
        w.finish()
    assert main([str(p), "--out", str(tmp_path / "r")]) == 0
    text = capsys.readouterr().out
    assert "git_revision: abc123def456 (MCAP metadata 'fpr.software')" in text
    assert "gains: law pid" in text and "(MCAP attachment config/gains.yaml)" in text
    assert "<b>MCAP attachments</b></td><td>config/gains.yaml" in (tmp_path / "r" / "report.html").read_text()


def test_without_ground_truth_the_agents_estimates_are_tracked(flight_file):
    from tools.logs.report import make_figures, missing_channels

    rec = read_recording(flight_file)
    del rec.topics[keys.sim_truth(ROBOT)]
    fl = extract_flight(rec)
    m = compute_metrics(fl)
    trk = m.tables[0]
    assert "agent 0's estimate (no ground truth recorded)" in trk.title
    # no truth: in flight = every agent armed in offboard, i.e. the whole recording here; noise 0.5 deg + 1 deg bias
    assert trk.rows[0][0] == "flight 1" and 0.9 < m.values["rmse_roll_deg"] < 1.3
    assert not any("Table 4.6" in t.title for t in m.tables)
    figs = make_figures(fl, [], detect_segments(fl))
    assert "estimate_error" not in figs and "trajectory" not in figs and len(figs) == 7
    assert any("simulator ground truth" in x for x in missing_channels(fl))
