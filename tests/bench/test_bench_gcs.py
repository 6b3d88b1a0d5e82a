"""Ground-station benchmarks (run with --benchmark-enable; figures in docs/performance.md).

Recorder: >= 10,000 messages/s sustained with zero drops (writer thread + bounded queue).
"""

from __future__ import annotations

import time
from pathlib import Path

import zenoh

from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import AgentInfo, AgentTelemetry

from gcs.bus import GcsLink, loopback_config
from gcs.recorder import Recorder, RecorderConfig, recover
from gcs.teleop import OperatorInput, TeleopConfig, TeleopShaper

from ..gcs.peers import free_port


def _info(i: int) -> AgentInfo:
    return AgentInfo(agent=i % 3, theta_rad=0.8, v_fp_mps=(0.1, 0.2, 0.3), q_fp=(1.0, 0.0, 0.0, 0.0),
                     thrust_n=7.5, stamp_s=i * 1e-3, seq=i)


def test_bench_recorder_burst(benchmark, tmp_path: Path) -> None:
    """Enqueue N typed messages as fast as possible, then stop (footer written): end-to-end rate."""
    n = 20_000
    msgs = [_info(i) for i in range(n)]
    runs = []

    def run() -> None:
        d = tmp_path / f"r{len(runs)}"
        rec = Recorder(RecorderConfig(directory=str(d), queue_size=n + 10)).start()
        t0 = time.perf_counter()
        for i, m in enumerate(msgs):
            rec.record_struct(f"fpr/b/agent/{i % 3}/info", m)
        stats = rec.stop()
        runs.append((n / (time.perf_counter() - t0), stats))

    benchmark.pedantic(run, rounds=3 if benchmark.enabled else 1, iterations=1)
    rate, stats = runs[-1]
    benchmark.extra_info["messages_per_s"] = round(rate)
    assert stats.dropped == 0 and stats.written == n
    assert sum(recover(p)[1].messages for p in stats.files) == n


def test_bench_recorder_sustained_paced(benchmark, tmp_path: Path) -> None:
    """12,000 msg/s offered for a few seconds, small queue (2,000): zero drops means the
    writer keeps up in real time (queue never fills)."""
    rate_hz = 12_000
    duration = 3.0 if benchmark.enabled else 0.5
    rec = Recorder(RecorderConfig(directory=str(tmp_path), queue_size=2_000)).start()
    n = int(rate_hz * duration)
    payload = [_info(i) for i in range(1000)]

    def run() -> None:
        t0 = time.perf_counter()
        i = 0
        while i < n:
            due = int((time.perf_counter() - t0) * rate_hz)
            while i < min(due, n):
                rec.record_struct("fpr/b/agent/0/info", payload[i % 1000])
                i += 1
            time.sleep(0.0005)

    benchmark.pedantic(run, rounds=1, iterations=1)
    stats = rec.stop()
    benchmark.extra_info.update(offered=n, written=stats.written, dropped=stats.dropped)
    assert stats.dropped == 0 and stats.written == n


def test_bench_bus_to_mcap_over_zenoh(benchmark, tmp_path: Path) -> None:
    """Real zenoh: a peer publishes telemetry+info; the GCS decodes (msgpack, validated),
    re-encodes JSON and records every message."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    gs = zenoh.open(loopback_config(listen=[ep]))
    pub_s = zenoh.open(loopback_config(connect=[ep]))
    rec = Recorder(RecorderConfig(directory=str(tmp_path), queue_size=100_000)).start()
    link = GcsLink(gs, "b", recorder=rec)
    time.sleep(0.5)
    info_c, tel_c = Codec(AgentInfo), Codec(AgentTelemetry)
    pubs = [pub_s.declare_publisher(keys.agent_info("b", i), congestion_control=zenoh.CongestionControl.BLOCK)
            for i in range(3)]
    tel_pub = pub_s.declare_publisher(keys.agent_telemetry("b", 0), congestion_control=zenoh.CongestionControl.BLOCK)
    n = 30_000 if benchmark.enabled else 3_000
    blobs = [info_c.encode(_info(i)) for i in range(n)]
    tel = tel_c.encode(AgentTelemetry(agent=0, state="armed", battery_v=15.9))
    t_start = [0.0]

    def run() -> None:
        t_start[0] = time.perf_counter()
        for i, b in enumerate(blobs):
            pubs[i % 3].put(b)
            if i % 100 == 0:
                tel_pub.put(tel)
        end = time.monotonic() + 60
        while link.received < n + n // 100 and time.monotonic() < end:
            time.sleep(0.01)

    benchmark.pedantic(run, rounds=1, iterations=1)
    elapsed = time.perf_counter() - t_start[0]
    stats = rec.stop()
    link.close()
    pub_s.close()
    gs.close()
    total = n + (n + 99) // 100
    benchmark.extra_info.update(messages=total, messages_per_s=round(total / elapsed), dropped=stats.dropped,
                                bus_drops=dict(link.drops))
    assert link.received == total and stats.written == total and stats.dropped == 0 and not link.drops


def test_bench_teleop_step(benchmark) -> None:
    """One 50 Hz teleop shaping step (budget: 20 ms)."""
    sh = TeleopShaper(TeleopConfig())
    inp = OperatorInput(axes={"vx": 0.5, "yaw_rate": -0.2}, nudges={})
    msg = benchmark(sh.step, inp, 0.02, 0.0)
    assert msg.v_p_mps[0] > 0
