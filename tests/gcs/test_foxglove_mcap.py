"""The recording carries Foxglove's well-known schemas beside today's JSON channels,
metadata records and the configs as attachments — read back with the ``mcap``
library as any viewer reads it (gcs.recorder.writer, gcs.recorder.metadata)."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from onboard.bus import keys
from onboard.messages import AgentInfo, AgentTelemetry, SimTruth
from onboard.model import load_robot, make_q
from onboard.model.geometry import igm
from onboard.model.rotations import euler_zyx_to_quat

from gcs.config import GcsConfig, load_gcs_config
from gcs.recorder import Recorder
from gcs.recorder.recovery import open_recording

from .test_foxglove_scene import cylinder_ends, decoder

ROOT = Path(__file__).resolve().parents[2]


def _record(tmp_path: Path, seconds: float = 2.0, scene_hz: float = 10.0) -> tuple[Path, np.ndarray]:
    """Two seconds of a hovering robot at the demo's rates, log times 1 ms apart per message."""
    cfg = GcsConfig()
    rc = msgspec.structs.replace(cfg.recorder, directory=str(tmp_path), scene_hz=scene_hz)
    cfg = msgspec.structs.replace(cfg, recorder=rc)
    q = make_q([0.0, 0.0, 1.0], euler_zyx_to_quat(0.02, -0.01, 0.5), np.radians([45.0, 46.0, 47.0]))
    rec = Recorder(cfg.recorder, effective={"gcs": cfg}).start()
    t0 = 1_700_000_000_000_000_000
    for k in range(int(seconds * 50)):  # 50 Hz ticks: info x3, truth every 2.5 ticks (20 Hz), telemetry at 10 Hz
        t = t0 + k * 20_000_000
        for i in range(3):
            rec.record_struct(keys.agent_info("fpr", i), AgentInfo(agent=i, seq=k, theta_rad=float(q[7 + i]),
                                                                   v_fp_mps=(0.0, 0.0, 0.0), thrust_n=10.0),
                              log_time_ns=t + i)
            if k % 5 == 0:
                rec.record_struct(keys.agent_telemetry("fpr", i), AgentTelemetry(agent=i, seq=k, state="offboard"),
                                  log_time_ns=t + 10 + i)
        if k % 5 in (0, 2):
            rec.record_struct(keys.sim_truth("fpr"), SimTruth(t_s=k * 0.02, q=q.tolist(), nu=[0.0] * 9,
                                                              thrust_n=[11.0] * 3), log_time_ns=t + 20)
    stats = rec.stop()
    assert stats.state == "stopped" and stats.dropped == 0 and rec.scene_errors == 0
    return stats.files[0], q


def test_well_known_schemas_metadata_and_attachments(tmp_path):
    path, q = _record(tmp_path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        chans = {c.topic: c for c in summary.channels.values()}
        counts = {chans_id: n for chans_id, n in summary.statistics.channel_message_counts.items()}
        by_topic = {c.topic: counts.get(cid, 0) for cid, c in summary.channels.items()}
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        att = {a.name: a for a in reader.iter_attachments()}
        scenes = [(m.log_time, decoder(schemas["foxglove.SceneUpdate"]).FromString(m.data))
                  for _, _, m in reader.iter_messages(topics=["/fpr/scene"])]
    # the well-known schemas, protobuf, on their channels
    assert schemas["foxglove.SceneUpdate"].encoding == "protobuf"
    assert schemas["foxglove.FrameTransforms"].encoding == "protobuf"
    assert chans["/fpr/scene"].message_encoding == "protobuf" and chans["/tf"].message_encoding == "protobuf"
    assert chans["/fpr/agent/0/plot"].message_encoding == "json"
    # today's JSON channels unchanged, at full rate; the 3D ones at scene_hz (10 Hz of 2 s)
    assert by_topic["fpr/fpr/agent/0/info"] == 100 and by_topic["fpr/fpr/sim/truth"] == 40
    assert chans["fpr/fpr/agent/0/info"].message_encoding == "json"
    assert schemas["onboard.messages.AgentInfo"].encoding == "jsonschema"
    assert 19 <= by_topic["/fpr/scene"] <= 21 and by_topic["/tf"] == by_topic["/fpr/scene"]
    # the scene in the file is the model's: leg tips on the IGM
    legs = next(e for e in scenes[-1][1].entities if e.id == "truth/legs")
    tips = igm(load_robot(ROOT / "config" / "robot.yaml"), q)
    for i, c in enumerate(legs.cylinders):
        a, b = cylinder_ends(c)
        assert min(np.linalg.norm(a - tips[i]), np.linalg.norm(b - tips[i])) < 1e-4  # 2^-16 rounding on the wire
    # metadata: software, robot, gains, recorder
    sw = meta["fpr.software"]
    assert sw["package"] == "fpr-ground-station" and sw["version"]
    if (ROOT / ".git").exists():
        assert len(sw["git_revision"].split("-")[0]) == 40
    assert meta["fpr.robot"]["n_legs"] == "3" and meta["fpr.robot"]["legs.length"] == "1.043"
    assert meta["fpr.robot"]["robot_config"].endswith("robot.yaml")
    assert meta["fpr.gains"]["pid.legs.kp"] == "9.0"
    assert meta["fpr.recorder"]["scene_hz"] == "10.0"
    # attachments: the config files as read, the effective GCS config
    assert yaml.safe_load(att["config/robot.yaml"].data)["name"] == "fpr-thesis"
    assert "pid" in yaml.safe_load(att["config/gains.yaml"].data)
    eff = yaml.safe_load(att["effective/gcs.yaml"].data)
    assert eff["live"]["port"] == 8765 and eff["recorder"]["robot_config"] == "config/robot.yaml"
    assert att["effective/gcs.yaml"].media_type == "application/yaml"


def test_tools_still_read_json_only(tmp_path):
    """What fpr-log and the calibration read (open_recording) is the bus' JSON, as
    before; ``scene_hz: 0`` records no 3D channel. (Size per minute: measured on a
    demo recording by tests/bench/test_bench_foxglove.py, docs/performance.md.)"""
    with_3d, _ = _record(tmp_path / "a")
    without, _ = _record(tmp_path / "b", scene_hz=0.0)
    reader = open_recording(with_3d)
    topics = {rm.topic for rm in reader.messages()}
    assert reader.report.complete
    assert "/fpr/scene" not in topics and "/tf" not in topics and "fpr/fpr/agent/0/info" in topics
    for rm in open_recording(with_3d).messages():
        json.loads(rm.message.data)  # every message is JSON
    with open(without, "rb") as f:
        assert "/fpr/scene" not in {c.topic for c in make_reader(f).get_summary().channels.values()}


def test_gcs_config_live_port_is_validated(tmp_path):
    p = tmp_path / "gcs.yaml"
    from onboard.configfile import ConfigError

    for text, field, value in (("live: {port: 70000}", "live.port", "70000"), ("live: {port: -1}", "live.port", "-1"),
                               ("live: {host: 'ground station'}", "live.host", "'ground station'"),
                               ("live: {scene_hz: 0}", "live.scene_hz", "0"),
                               ("recorder: {scene_hz: 500}", "recorder.scene_hz", "500")):
        p.write_text(text + "\n")
        with pytest.raises(ConfigError) as exc:
            load_gcs_config(p)
        msg = str(exc.value)
        assert str(p) in msg and f"field '{field}' = {value}" in msg and "\n" not in msg, msg
    p.write_text("live: {enabled: false, port: 9000}\n")
    cfg = load_gcs_config(p)
    assert cfg.live.enabled is False and cfg.live.port == 9000


def test_a_cut_recording_keeps_its_3d_channels_through_repair(tmp_path):
    """A recording cut short (no footer, as after kill -9): the tools read its JSON
    up to the damage, and ``repair`` keeps the 3D channels with their protobuf schemas."""
    from gcs.recorder import repair

    path, _ = _record(tmp_path / "rec", seconds=4.0)
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.7)])
    reader = open_recording(cut)
    topics = {rm.topic for rm in reader.messages()}
    assert not reader.report.complete and "fpr/fpr/agent/0/info" in topics and "/fpr/scene" not in topics
    fixed = tmp_path / "fixed.mcap"
    rep = repair(cut, fixed)
    assert rep.messages > 0
    with open(fixed, "rb") as f:
        summary = make_reader(f).get_summary()
    names = {s.name: s.encoding for s in summary.schemas.values()}
    assert names["foxglove.SceneUpdate"] == "protobuf" and names["foxglove.FrameTransforms"] == "protobuf"
    scene_id = next(cid for cid, c in summary.channels.items() if c.topic == "/fpr/scene")
    assert summary.statistics.channel_message_counts[scene_id] > 0


def test_bus_to_recording_as_fpr_gcs_record_wires_it(tmp_path):
    """Real bus messages over zenoh -> GcsLink -> Recorder(cfg.recorder) of a loaded GCS
    config (what ``fpr-gcs record`` builds): the file has the truth scene on the IGM."""
    import time

    import zenoh

    from gcs.bus import GcsLink, loopback_config

    from .test_foxglove_server import BusRig

    cfg_file = tmp_path / "gcs.yaml"
    cfg_file.write_text(f"recorder: {{directory: {tmp_path / 'logs'}, scene_hz: 20}}\nbus: {{robot: t}}\n")
    cfg = load_gcs_config(cfg_file)
    rig = BusRig()  # its publisher session; the recorder listens on a session of its own
    rec = Recorder(cfg.recorder).start()
    session = zenoh.open(loopback_config(connect=[f"tcp/127.0.0.1:{_listen_port(rig)}"]))
    link = GcsLink(session, "t", recorder=rec)
    try:
        t_end = time.monotonic() + 10.0
        while rec.stats.enqueued < 200:
            assert time.monotonic() < t_end, rec.stats
            rig.publish_round()
            time.sleep(0.02)
    finally:
        link.close()
        stats = rec.stop()
        session.close()
        rig.close()
    with open(stats.files[0], "rb") as f:
        reader = make_reader(f)
        schemas = {s.name: s for s in reader.get_summary().schemas.values()}
        scenes = [decoder(schemas["foxglove.SceneUpdate"]).FromString(m.data)
                  for _, _, m in reader.iter_messages(topics=["/fpr/scene"])]
    assert scenes
    legs = next(e for e in scenes[-1].entities if e.id == "truth/legs")
    tips = igm(rig.params, rig.q)
    for i, c in enumerate(legs.cylinders):
        a, b = cylinder_ends(c)
        assert min(np.linalg.norm(a - tips[i]), np.linalg.norm(b - tips[i])) < 1e-4


def _listen_port(rig) -> int:
    return int(rig.endpoint.rsplit(":", 1)[1])
