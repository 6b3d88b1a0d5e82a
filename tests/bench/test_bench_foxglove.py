"""Live view and 3D recording benchmarks (``--benchmark-enable``; figures in docs/performance.md).

* ``test_bench_scene_frame``: one view frame (truth + estimate robots, ζ) built and
  encoded (SceneUpdate, FrameTransforms, plots) — the per-frame cost at scene_hz.
* ``test_bench_ws_demo_rates``: the demo's bus traffic (3 × ζ_i at 50 Hz, 3 ×
  telemetry at 10 Hz, truth at 20 Hz) for 10 s (1 s without --benchmark-enable) into the live server; a Foxglove
  client subscribed to everything; prints messages/s, bytes/s and the latency
  bus publish -> client receive (stamp_s is the publisher's wall clock).
* ``test_bench_mcap_size``: a demo recording (``FPR_BENCH_MCAP=path``, skipped
  without) replayed through the recorder with scene_hz 0 / 10 / 20: MB per minute.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest

from onboard.bus import keys
from onboard.messages import AgentInfo, SimTruth
from onboard.model import load_robot, make_q

from gcs.live.foxglove_msgs import encode_frame
from gcs.live.view import RobotView, capacity_margins_fn
from gcs.recorder import Recorder, RecorderConfig
from gcs.recorder.recovery import RecoveryReader

from ..gcs.test_foxglove_server import BusRig, FoxgloveClient

ROOT = Path(__file__).resolve().parents[2]


def test_bench_scene_frame(benchmark) -> None:
    p = load_robot(ROOT / "config" / "robot.yaml")
    q = make_q([0, 0, 1], [1, 0, 0, 0], np.radians([45, 46, 47]))
    view = RobotView(p, scene_hz=20, margin_fn=capacity_margins_fn(p))
    view.ingest(SimTruth(t_s=0, q=q.tolist(), nu=[0.0] * 9, thrust_n=[11.0] * 3), 0)
    for i in range(3):
        view.ingest(AgentInfo(agent=i, theta_rad=0.8, v_fp_mps=(0, 0, 0), thrust_n=10.0), 1)
    out = benchmark(lambda: encode_frame(view.frame(0)))
    print("\nframe bytes: " + ", ".join(f"{t} {len(b)}" for t, _, b in out))


def _demo_traffic(rig: BusRig, client: FoxgloveClient, duration: float) -> tuple[list, float]:
    """Publish the demo's traffic for ``duration`` s on 50 Hz ticks, reading the client between ticks."""
    from onboard.messages import AgentTelemetry

    got, k = [], 0
    t0 = next_t = time.monotonic()
    while time.monotonic() - t0 < duration:  # 50 Hz ticks: info x3 each, truth 20 Hz, telemetry 10 Hz
        now = time.time()
        for i in range(3):
            rig.seq += 1
            rig.put(keys.agent_info("t", i), AgentInfo(agent=i, seq=rig.seq, stamp_s=now, theta_rad=0.8,
                                                       v_fp_mps=(0, 0, 0), thrust_n=10.0))
        if k % 5 in (0, 2):
            rig.put(keys.sim_truth("t"), SimTruth(stamp_s=now, seq=k, t_s=now, q=rig.q.tolist(),
                                                  nu=[0.0] * 9, thrust_n=[11.0] * 3))
        if k % 5 == 0:
            for i in range(3):
                rig.put(keys.agent_telemetry("t", i), AgentTelemetry(agent=i, seq=k, stamp_s=now, state="offboard"))
        k += 1
        next_t += 0.02
        got += client.pump(max(0.0, next_t - time.monotonic()))
    got += client.pump(0.5)
    return got, time.monotonic() - t0


def test_bench_ws_demo_rates(benchmark) -> None:
    duration = 10.0 if benchmark.enabled else 1.0  # disabled (the default run): a 1 s smoke run
    rig = BusRig(scene_hz=20.0)
    try:
        with FoxgloveClient(rig.server.url) as c:
            t_end = time.monotonic() + 10
            while not {"/fpr/scene", "fpr/t/agent/0/info"} <= set(c.topics()):
                assert time.monotonic() < t_end
                rig.publish_round()
                c.pump(0.05)
            c.subscribe(sorted(c.topics()))
            c.pump(0.2)
            runs: list = []
            benchmark.pedantic(lambda: runs.append(_demo_traffic(rig, c, duration)), rounds=1, iterations=1)
        got, wall = runs[0]
        info = [(r.recv_ns * 1e-9 - r.data["stamp_s"]) * 1e3 for r in got if r.topic.endswith("/info")]
        truth = [(r.recv_ns * 1e-9 - r.data["stamp_s"]) * 1e3 for r in got if r.topic.endswith("/sim/truth")]
        scenes = [r for r in got if r.topic == "/fpr/scene"]
        assert info and scenes and rig.server.stats.dropped == 0 and rig.server.stats.errors == 0
        benchmark.extra_info.update(msgs_per_s=round(len(got) / wall), latency_p50_ms=float(np.percentile(info, 50)),
                                    latency_p99_ms=float(np.percentile(info, 99)))
        print(f"\n{len(got) / wall:.0f} msgs/s to the client, {len(scenes) / wall:.1f} scene/s; "
              f"bus -> client latency info p50 {np.percentile(info, 50):.2f} ms p99 {np.percentile(info, 99):.2f} ms "
              f"max {max(info):.2f} ms; truth (drives the scene) p50 {np.percentile(truth, 50):.2f} ms "
              f"p99 {np.percentile(truth, 99):.2f} ms; server stats {rig.server.stats}")
    finally:
        rig.close()


@pytest.mark.skipif(not os.environ.get("FPR_BENCH_MCAP"), reason="set FPR_BENCH_MCAP to a demo recording")
@pytest.mark.parametrize("scene_hz", [0.0, 10.0, 20.0])
def test_bench_mcap_size(tmp_path: Path, scene_hz: float) -> None:
    src = Path(os.environ["FPR_BENCH_MCAP"])
    msgs = [rm for rm in RecoveryReader(src, encodings=("json",)).messages() if rm.topic.startswith("fpr/")]
    t_first, t_last = msgs[0].message.log_time, msgs[-1].message.log_time
    cfg = RecorderConfig(directory=str(tmp_path), robot_config="config/robot.yaml", scene_hz=scene_hz)
    rec = Recorder(cfg).start()
    t0 = time.perf_counter()
    for rm in msgs:
        typ = keys.message_type(rm.topic)
        if typ is None:
            rec.record(rm.topic, rm.message.data, log_time_ns=rm.message.log_time)
        else:
            rec.record_struct(rm.topic, msgspec.json.decode(rm.message.data, type=typ), log_time_ns=rm.message.log_time)
    stats = rec.stop()
    dt = time.perf_counter() - t0
    size = stats.files[0].stat().st_size
    minutes = (t_last - t_first) / 60e9
    print(f"\nscene_hz {scene_hz:g}: {size / 1e6 / minutes:.2f} MB/min ({size} B over {minutes * 60:.1f} s; "
          f"source {src.stat().st_size / 1e6 / minutes:.2f} MB/min); written in {dt:.2f} s")
