"""fpr-calibrate-extrinsics: Table D.1 recovered from a simulated bench run, no motion capture.

True transforms: Table D.1 perturbed by 3 deg and 1 cm. Each multirotor is tilted by
hand about its spherical joint; every camera frame is rendered with the simulator's
camera model and detected by the agent's marker detector (real OpenCV), PX4's attitude
carries 0.1 deg noise and an unknown heading reference. Recordings are written by the
ground station's real MCAP recorder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.recorder import Recorder, RecorderConfig
from onboard.bus import keys
from onboard.configfile import convert
from onboard.estimation.config import CameraConfig, MarkerConfig
from onboard.estimation.transforms import rot_angle
from onboard.messages import AgentTelemetry
from onboard.model.params import load_robot
from tools.extrinsics.cli import main, table_d1
from tools.extrinsics.handeye import (
    ExcitationError,
    attitude_at,
    calibrate,
    check_excitation,
    solve_pivot,
)
from tools.extrinsics.recording import MarkerObservation, marker_topic
from tools.extrinsics.synthetic import bench_sequence, joint_position, perturb

ROOT = Path(__file__).resolve().parents[2]
PARAMS = load_robot(ROOT / "config" / "robot.yaml")
CAM, MK = CameraConfig(), MarkerConfig()
X_NOM, Y_NOM = CAM.body_T_camera.matrix(), MK.platform_T_marker.matrix()
_rng = np.random.default_rng(20)
X_TRUE = {a: perturb(X_NOM, _rng, 3.0, 0.01) for a in range(PARAMS.n)}   # each camera mounted a bit off
Y_TRUE = perturb(Y_NOM, _rng, 3.0, 0.01)


def _err(T, T_ref):
    return np.degrees(rot_angle(T[:3, :3], T_ref[:3, :3])), float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3])) * 1e3


@pytest.fixture(scope="module")
def bench():
    return {a: bench_sequence(PARAMS, a, X_TRUE[a], Y_TRUE, CAM, MK, duration_s=15.0, seed=a) for a in range(PARAMS.n)}


def test_recovers_table_d1_within_half_a_degree_and_5_mm(bench):
    samples = {a: (attitude_at(s.t_att, s.q_att, s.t_cam), s.T_cm) for a, s in bench.items()}
    assert all(len(s.t_cam) > 0.9 * s.frames for s in bench.values())  # the marker stays in view
    cal = calibrate(samples, lambda a, th: joint_position(PARAMS, a, th), np.radians(45.0), n_boot=40)
    for a in samples:
        assert _err(X_NOM, X_TRUE[a])[0] > 2.9  # the nominal values are off
        rot, pos = _err(cal.body_T_cam[a], X_TRUE[a])
        assert rot <= 0.5 and pos <= 5.0, (a, rot, pos)
        ci = cal.body_T_cam_ci[a]
        assert 0 < ci.rot_half_deg < 0.5 and 0 < ci.pos_half_mm < 5.0
    rot, pos = _err(cal.platform_T_marker, Y_TRUE)
    assert rot <= 0.5 and pos <= 5.0, (rot, pos)
    assert np.allclose(np.degrees(cal.marker_fit.theta_rad), 45.0, atol=0.5)


def test_refuses_a_motion_without_yaw_naming_the_axis():
    s = bench_sequence(PARAMS, 0, X_TRUE[0], Y_TRUE, CAM, MK, duration_s=6.0, amp_deg=(15.0, 15.0, 0.5), seed=3)
    R = attitude_at(s.t_att, s.q_att, s.t_cam)
    with pytest.raises(ExcitationError, match=r"body axis z \(yaw\)"):
        check_excitation(R)
    with pytest.raises(ExcitationError, match=r"agent 0: .*z \(yaw\)"):
        calibrate({0: (R, s.T_cm)}, n_boot=2)
    # the same data with yaw allowed through fits, but its camera translation along yaw is poorly determined
    fit = solve_pivot(R, s.T_cm)
    assert fit.used.sum() > 0.9 * len(R)


def _record(path: Path, bench, agents, drop_marker: bool = False) -> Path:
    rec = Recorder(RecorderConfig(directory=str(path), rotate_interval_s=0.0, queue_size=1 << 20))
    t0, wall0 = 500.0, 1_765_000_000_000_000_000
    with rec:
        for a in agents:
            s = bench[a]
            for k, (t, q) in enumerate(zip(s.t_att, s.q_att)):
                q = q if q[0] >= 0 else -q
                msg = AgentTelemetry(agent=a, state="idle", quat_enu_flu=tuple(float(x) for x in q),
                                     stamp_s=t0 + float(t), seq=k + 1)
                rec.record_struct(keys.agent_telemetry("fpr", a), msg, log_time_ns=wall0 + int(t * 1e9) + 2_000_000)
            if drop_marker:
                continue
            from scipy.spatial.transform import Rotation
            for k, (t, T) in enumerate(zip(s.t_cam, s.T_cm)):
                qx = Rotation.from_matrix(T[:3, :3]).as_quat()
                obs = MarkerObservation(agent=a, stamp_s=t0 + float(t), p_cm_m=tuple(float(x) for x in T[:3, 3]),
                                        q_cm=(float(qx[3]), float(qx[0]), float(qx[1]), float(qx[2])), seq=k)
                rec.record_struct(marker_topic("fpr", a), obs, log_time_ns=wall0 + int(t * 1e9) + 30_000_000)
    (f,) = rec.stats.files
    return Path(f)


def _agent_config(tmp_path: Path, a: int) -> Path:
    src = (ROOT / "config" / "agents" / f"uav{a + 1}.yaml").read_text()
    cam = (ROOT / "config" / "agents" / "camera-example.yaml").read_text()
    body = "\n".join("  " + ln if ln.strip() else ln for ln in cam.splitlines() if not ln.startswith("#"))
    p = tmp_path / f"uav{a + 1}.yaml"
    p.write_text(src.rstrip() + "\ncamera:\n" + body + "\n")
    return p


def test_cli_reads_the_recording_and_writes_the_agent_configs(bench, tmp_path, capsys):
    mcap = _record(tmp_path / "rec", bench, range(PARAMS.n))
    cfgs = [_agent_config(tmp_path, a) for a in range(PARAMS.n)]
    before = [c.read_text() for c in cfgs]
    args = [str(mcap), *[x for c in cfgs for x in ("--config", str(c))], "--bootstrap", "20"]
    assert main(args + ["--dry-run"]) == 0
    out = capsys.readouterr().out
    assert [c.read_text() for c in cfgs] == before
    assert "95% CI" in out and "+    translation_cm" in out and "platform_T_marker" in out
    assert main(args) == 0
    for a, c in enumerate(cfgs):
        data = yaml.safe_load(c.read_text())
        old = yaml.safe_load(before[a])
        assert {k: v for k, v in data.items() if k not in ("camera", "marker")} == \
               {k: v for k, v in old.items() if k not in ("camera", "marker")}
        cam = convert(data["camera"], CameraConfig, "camera")
        mk = convert(data["marker"], MarkerConfig, "marker")
        assert cam.fx_px == 530.0  # the intrinsics are untouched
        rot, pos = _err(cam.body_T_camera.matrix(), X_TRUE[a])
        assert rot <= 0.5 and pos <= 5.0, (a, rot, pos)
        rot, pos = _err(mk.platform_T_marker.matrix(), Y_TRUE)
        assert rot <= 0.5 and pos <= 5.0, (rot, pos)


def test_table_d1_round_trip():
    tr, ang = table_d1(X_NOM)
    assert tr == pytest.approx([8.45, -9.35, 0.79]) and ang == pytest.approx([1.561, 0.708, 0.829], abs=1e-6)


@pytest.mark.parametrize("case", ["no_marker_channel", "not_mcap", "no_agent_field", "one_agent_marker"])
def test_cli_bad_input_is_one_line(case, bench, tmp_path, capsys):
    if case == "not_mcap":
        bad = tmp_path / "x.mcap"
        bad.write_bytes(b"not an mcap")
        args = [str(bad), "--agents", "0"]
    elif case == "no_marker_channel":
        args = [str(_record(tmp_path / "r", bench, [0], drop_marker=True)), "--agents", "0"]
    elif case == "no_agent_field":
        c = tmp_path / "cam.yaml"
        c.write_text((ROOT / "config" / "agents" / "camera-example.yaml").read_text())
        args = [str(tmp_path / "none.mcap"), "--config", str(c)]
    else:  # one agent: the camera is calibrated, the marker transform is not (printed note)
        args = [str(_record(tmp_path / "r1", bench, [0])), "--agents", "0", "--bootstrap", "5"]
    rc = main(args)
    cap = capsys.readouterr()
    if case == "one_agent_marker":
        assert rc == 0 and "marker transform not estimated" in cap.out
        return
    err = cap.err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    want = {"no_marker_channel": "no marker poses of agent 0", "not_mcap": "x.mcap",
            "no_agent_field": "field 'agent'"}[case]
    assert want in err, err
