"""fpr-calibrate-thrust on our own flight recordings (ground-station MCAP).

The MCAP files are written by the real recorder (gcs.recorder.Recorder) from
AgentTelemetry messages of a synthetic hover with a known f_max(V) = a_f V + b_f.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from gcs.recorder import Recorder, RecorderConfig
from onboard.bus import keys
from onboard.messages import AgentInfo, AgentTelemetry
from tools.battery_calibration import calibrate, read_log
from tools.battery_calibration.cli import main
from tools.battery_calibration.hoverlog import HoverLog, LogError
from tools.battery_calibration.mcap_log import read_mcap, telemetry_agents

from .conftest import TRUTH

NEW_FIELDS = ("quat_enu_flu", "acc_z_mps2", "v_enu_mps", "p_enu_m")


def _telemetry(log: HoverLog, agent: int, k: int, t0: float) -> AgentTelemetry:
    q = log.quat[k] / np.linalg.norm(log.quat[k])
    return AgentTelemetry(
        agent=agent, state="offboard", link_ok=True, px4_mode="OFFBOARD", armed=True,
        battery_v=float(log.voltage[k]), thrust_norm=float(log.u_f[k]),
        quat_enu_flu=tuple(float(x) for x in q), acc_z_mps2=float(log.acc_z[k]),
        v_enu_mps=tuple(float(x) for x in log.v_world[k]),
        p_enu_m=(0.0, 0.0, float(log.z[k])), stamp_s=t0 + float(log.t[k]), seq=k + 1,
    )


def record(tmp_path: Path, log: HoverLog, every: int = 1, agent: int = 1, old: bool = False,
           chunk: int = 1 << 20, with_peer: bool = True) -> Path:
    """Write the hover as the GCS would record it (plus a peer's info channel)."""
    d = tmp_path / f"rec-{agent}-{every}-{old}-{chunk}"
    rec = Recorder(RecorderConfig(directory=str(d), chunk_size_bytes=chunk, queue_size=1 << 20,
                                  rotate_interval_s=0.0))
    t0 = 1000.0  # the agent's monotonic clock
    wall0 = 1_765_000_000_000_000_000
    with rec:
        topic = keys.agent_telemetry("fpr", agent)
        for k in range(0, len(log), every):
            msg = _telemetry(log, agent, k, t0)
            ns = wall0 + int(log.t[k] * 1e9) + 3_000_000   # arrival: a few ms later
            if old:   # an agent from before the calibration fields: same schema version
                raw = msgspec.to_builtins(msg)
                for f in NEW_FIELDS:
                    del raw[f]
                rec.record(topic, msgspec.json.encode(raw), schema=AgentTelemetry, log_time_ns=ns)
            else:
                rec.record_struct(topic, msg, log_time_ns=ns)
            if with_peer and k % (10 * every) == 0:
                rec.record_struct(keys.agent_info("fpr", 0),
                                  AgentInfo(agent=0, theta_rad=0.8, v_fp_mps=(0.0, 0.0, 0.0), seq=k + 1),
                                  log_time_ns=ns)
    (path,) = rec.stats.files
    return path


@pytest.fixture(scope="module")
def mcap_50hz(tmp_path_factory, hover_log) -> Path:
    return record(tmp_path_factory.mktemp("mcap"), hover_log, every=2, chunk=16 << 10)


def _within(res, rel=0.03):
    assert res.a_f == pytest.approx(TRUTH.a_f, rel=rel)
    assert res.b_f == pytest.approx(TRUTH.b_f, rel=rel)


def test_our_recording_calibrates_within_3_percent(mcap_50hz):
    hl = read_log(mcap_50hz, mcap_options={"agent": 1})
    assert len(hl) > 5000 and hl.t[0] == 0.0 and hl.z is not None
    assert np.all(np.abs(np.linalg.norm(hl.quat, axis=1) - 1) < 1e-9)
    assert np.median(hl.acc_z[hl.u_f > 0.2]) == pytest.approx(9.81, abs=0.3)  # body-z specific force
    res = calibrate(hl, 1.0)
    assert res.method == "velocity"
    _within(res)
    assert not any("damaged" in n for n in res.notes)


def test_cli_reads_mcap_by_extension_and_takes_the_mass_from_the_robot(tmp_path, mcap_50hz, capsys):
    robot = Path(__file__).resolve().parents[2] / "config" / "robot.yaml"
    agent_cfg = tmp_path / "uav2.yaml"
    agent_cfg.write_text("agent: 1\nbattery:\n  a_f: 1.0\n  b_f: 2.0\n")
    rc = main([str(mcap_50hz), "--agent", "1", "--robot", str(robot), "--config", str(agent_cfg),
               "--dry-run"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "mass 1.028 kg: quadrotor 1" in out and "dry run: would change" in out
    # the wrong mass scales f_max: a_f, b_f by 1.028 (the synthetic quad weighs 1.0 kg)
    a_f = float(out.split("a_f = ")[1].split()[0])
    assert a_f == pytest.approx(TRUTH.a_f * 1.028, rel=0.03)
    assert main([str(mcap_50hz), "--agent", "1", "--mass", "1.0"]) == 0
    out = capsys.readouterr().out
    assert float(out.split("a_f = ")[1].split()[0]) == pytest.approx(TRUTH.a_f, rel=0.03)


def test_default_telemetry_rate_still_calibrates_and_says_to_raise_it(tmp_path, hover_log):
    path = record(tmp_path, hover_log, every=10, agent=0, with_peer=False)   # 10 Hz, AgentConfig default
    assert telemetry_agents(path) == {0: len(range(0, len(hover_log), 10))}
    res = calibrate(read_mcap(path), 1.0)            # one agent: --agent not needed
    _within(res, rel=0.05)
    assert any("telemetry_hz: 50" in n for n in res.notes)


def test_old_recording_without_the_fields_is_refused(tmp_path, hover_log, capsys):
    path = record(tmp_path, hover_log, every=20, old=True)
    with pytest.raises(LogError, match="lacks acc_z_mps2, p_enu_m, quat_enu_flu, v_enu_mps"):
        read_mcap(path, agent=1)
    assert main([str(path), "--agent", "1", "--mass", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err and "older than these AgentTelemetry fields" in err


def test_missing_channel_or_agent_is_refused(tmp_path, hover_log, capsys):
    path = record(tmp_path, hover_log, every=20)
    assert main([str(path), "--agent", "2", "--mass", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no telemetry of agent 2 (agents present: 1)" in err and "\n" not in err
    # only the peer's info channel: no telemetry at all
    d = tmp_path / "info-only"
    with Recorder(RecorderConfig(directory=str(d))) as rec:
        for k in range(5):
            rec.record_struct(keys.agent_info("fpr", 0), AgentInfo(agent=0, theta_rad=0.8, v_fp_mps=(0, 0, 0)))
    (info_only,) = rec.stats.files
    assert main([str(info_only), "--mass", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no agent telemetry channel" in err and "\n" not in err
    # two agents and no --agent
    with Recorder(RecorderConfig(directory=str(tmp_path / "two"))) as rec:
        for k in range(0, len(hover_log), 50):
            for i in (0, 2):
                rec.record_struct(keys.agent_telemetry("fpr", i), _telemetry(hover_log, i, k, 0.0))
    (two,) = rec.stats.files
    assert main([str(two), "--mass", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "several agents" in err and "--agent I" in err and "\n" not in err


def test_truncated_recording_calibrates_up_to_the_damage(tmp_path, mcap_50hz, capsys):
    data = mcap_50hz.read_bytes()
    cut = tmp_path / "crashed.mcap"
    cut.write_bytes(data[: int(len(data) * 0.75)])    # the recorder was killed: no footer
    hl = read_mcap(cut, agent=1)
    assert 60.0 < hl.duration < 0.8 * 129.0
    assert any("recording damaged, read up to byte" in n for n in hl.notes)
    res = calibrate(hl, 1.0)
    _within(res)
    assert main([str(cut), "--agent", "1", "--mass", "1.0"]) == 0
    assert "recording damaged" in capsys.readouterr().out
    # too little left: refused with the reason, not a crash
    short = tmp_path / "early.mcap"
    short.write_bytes(data[: int(len(data) * 0.08)])
    assert main([str(short), "--agent", "1", "--mass", "1.0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no usable hover" in err and "recording damaged, read up to byte" in err


@pytest.mark.parametrize("content,needle", [
    (b"", "file is empty"),
    (b"\x89MCAP0\r\n" + b"\0" * 64, "no intact MCAP record"),
    (b"not an mcap file at all", "not an MCAP file"),
])
def test_bad_mcap_files_give_one_line_errors(tmp_path, capsys, content, needle):
    p = tmp_path / "bad.mcap"
    p.write_bytes(content)
    assert main([str(p), "--agent", "0", "--mass", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and str(p) in err


def test_agent_fills_the_fields_and_the_gcs_records_them(tmp_path):
    """Real chain: PX4-like peer (UDP) -> agent link (z-up) -> zenoh -> GcsLink -> Recorder -> reader."""
    from gcs.bus import GcsLink
    from onboard.model.rotations import quat_to_rot
    from tests.agent.harness import make_rig

    rig = make_rig(index=0, battery_v=15.5, velocity_frd=(1.0, 0.0, 0.0))   # 1 m/s forward, facing north
    rec = Recorder(RecorderConfig(directory=str(tmp_path / "gcs"))).start()
    link = GcsLink(rig.gcs.session, rig.robot, recorder=rec)
    try:
        assert rig.tick_until(lambda: (t := rig.telemetry()) is not None and t.link_ok
                              and t.acc_z_mps2 > 9.0 and t.p_enu_m[2] > 2.0 and t.battery_v > 15.0
                              and t.seq >= 10)
        tel = rig.telemetry()
    finally:
        link.close()
        rec.stop()
        rig.close()
    assert tel.acc_z_mps2 == pytest.approx(9.81)                # FRD z -9.81 -> FLU +9.81
    assert tel.p_enu_m == pytest.approx((2.0, 1.0, 3.0))       # NED (1, 2, -3)
    R = quat_to_rot(np.array(tel.quat_enu_flu))
    # the peer echoes the agent's attitude setpoint (the placeholder's hover-share tilt, a few
    # degrees): the heading is what the conversion must get right, body x (forward) north
    fwd = R[:2, 0] / np.linalg.norm(R[:2, 0])
    assert fwd == pytest.approx([0.0, 1.0], abs=1e-6) and R[2, 2] > 0.98
    assert tel.v_enu_mps == pytest.approx(R[:, 0], abs=1e-6)  # 1 m/s body forward, in ENU
    (path,) = rec.stats.files
    hl = read_mcap(path, agent=0)
    assert len(hl) >= 2 and np.all(hl.acc_z == pytest.approx(9.81))
    assert hl.voltage[-1] == pytest.approx(15.5) and hl.z[-1] == pytest.approx(3.0)
