"""Agent runtime benchmarks (issue 6, deliverable 5).

    .venv/bin/python -m pytest tests/bench/test_bench_agent.py --benchmark-enable -s

- three ``fpr-agent`` processes at 250 Hz, each against its own PX4-like
  MAVLink peer over UDP and all three exchanging ζ over zenoh on loopback:
  loop jitter p99 (over the whole window), overruns and the tick's duration
  (p99 over the last 10 s). ``control``: ``onboard.control`` (the real
  controller, placeholder estimator), ``placeholder`` (both placeholders) or
  ``vision`` (issue 21: the real controller and the real estimator — ArUco +
  EKF — on rendered 640x480 camera frames at 30 Hz sent to each agent over
  zenoh as the real-time simulator does; the detection runs in the agent's
  worker thread). Window:
  ``FPR_BENCH_AGENT_S`` seconds (default 20 with --benchmark-enable; the
  issue's target is stated for 60 s), 1.5 s when benchmarks are disabled;
  ``FPR_BENCH_AGENT_HZ`` sets another loop rate (50 Hz is the agents' default);
- ζ one-way latency agent -> agent over zenoh on loopback: a sender process
  stamps each AgentInfo with CLOCK_MONOTONIC (system-wide on Linux) just
  before encoding, the receiver takes the arrival time in its callback after
  decoding and validation;
- the codec alone (encode + validated decode of one ζ), timed by pytest-benchmark.

While the agents run, one stall probe per CPU (:mod:`onboard.runtime.stallprobe`,
SCHED_FIFO above the agents, pinned) records every time the machine itself
kept a top-priority thread off its CPU for more than 1 ms (the hypervisor of
this VM does, idle or not). Each overrun is reported as *during a machine
stall* or *unexplained*.

Targets (p99 jitter <= 1 ms, no overrun that a machine stall does not
explain, p99 latency <= 1 ms) are only asserted with ``FPR_BENCH_STRICT=1``:
the machine is shared, figures are "measured under load" and written to
docs/performance.md by hand.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import AgentInfo
from onboard.bus.session import Bus, BusConfig
from onboard.runtime.stallprobe import during_stalls
from tests.link.px4_peer import Px4Peer, free_udp_port
from tests.ports import free_tcp_port

STRICT = os.environ.get("FPR_BENCH_STRICT") == "1"
#: camera frame rate of the ``vision`` case
CAMERA_HZ = float(os.environ.get("FPR_BENCH_CAMERA_HZ", "30"))
#: SCHED_FIFO priority of the agents' loop threads (0 = normal scheduling)
RT = os.environ.get("FPR_BENCH_RT", "20")
#: loop rate of the three-agent benchmark (the issue's target is for 250 Hz; 50 Hz is the default rate)
HZ = float(os.environ.get("FPR_BENCH_AGENT_HZ", "250"))
#: the agents' telemetry rate (10 Hz: 4 % of the ticks at 250 Hz build and publish one)
TELEMETRY_HZ = float(os.environ.get("FPR_BENCH_TELEMETRY_HZ", "10"))


_tcp_port = free_tcp_port


def _window(benchmark, default_enabled: float) -> float:
    if getattr(benchmark, "disabled", False):
        return 1.5
    return float(os.environ.get("FPR_BENCH_AGENT_S", default_enabled))


def _p(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


class _Frames:
    """Rendered marker images for each agent at its hover pose, published at ``hz`` over
    zenoh (:class:`onboard.bus.camera.CameraPublisher`) from a thread of this process,
    stamped with CLOCK_MONOTONIC at publication (the agents' capture stamps)."""

    def __init__(self, robot: str, listen: str, hz: float) -> None:
        import threading

        import numpy as np

        from onboard.bus.camera import CameraPublisher
        from onboard.estimation.config import EstimationConfig
        from onboard.estimation.render import Effects, render_marker
        from onboard.estimation.synthetic import hover_truth
        from onboard.estimation.transforms import cam_T_marker
        from onboard.messages import AgentTelemetry
        from onboard.model import load_robot

        cfg = EstimationConfig()
        btc, ptm = cfg.camera.body_T_camera.matrix(), cfg.marker.platform_T_marker.matrix()
        tr = hover_truth(load_robot("config/robot.yaml"), btc, duration_s=1.0, rate_hz=10.0, seed=1)
        rng = np.random.default_rng(0)
        self.images = [[render_marker(cfg.camera, cfg.marker, cam_T_marker(tr.T_pb[0, i], btc, ptm), rng,
                                      Effects(noise_std=2.0)) for _ in range(4)] for i in range(3)]
        self.bus = Bus(BusConfig(robot=robot, listen=[listen])).open()  # the agents connect to it
        self.telemetry = self.bus.inbox(keys.all_agents(robot, "telemetry"), AgentTelemetry)
        self.pubs = [CameraPublisher(self.bus.session, robot, i) for i in range(3)]
        self.hz = hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0, k = time.monotonic(), 0
        while not self._stop.is_set():
            for i, pub in enumerate(self.pubs):
                pub.push(self.images[i][k % 4], time.monotonic())
            k += 1
            self._stop.wait(max(0.0, t0 + k / self.hz - time.monotonic()))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for pub in self.pubs:
            pub.close()
        self.bus.close()


@pytest.mark.parametrize("control", ["onboard.control", "placeholder", "vision"])
def test_bench_three_agents_at_250hz(benchmark, tmp_path: Path, control: str):
    window = _window(benchmark, 20.0)
    warmup = "0.5" if getattr(benchmark, "disabled", False) else "2"
    robot = f"bench{os.getpid()}"
    zports = [_tcp_port() for _ in range(3)]
    udps = [free_udp_port() for _ in range(3)]
    peers = [Px4Peer(remote_port=udps[i], sysid=i + 1, heartbeat_hz=1.0).start() for i in range(3)]
    cfgs = []
    camera = "camera: {source: sim, device: bus}" if control == "vision" else ""
    frames_at = f"tcp/127.0.0.1:{_tcp_port()}"
    frames = _Frames(robot, frames_at, CAMERA_HZ) if control == "vision" else None
    for i in range(3):
        others = [f"tcp/127.0.0.1:{zports[j]}" for j in range(3) if j != i] + ([frames_at] if frames else [])
        p = tmp_path / f"uav{i + 1}.yaml"
        p.write_text(textwrap.dedent(f"""
            agent: {i}
            robot_config: config/robot.yaml
            gains_config: config/gains.yaml
            rate_hz: {HZ}
            telemetry_hz: {TELEMETRY_HZ}
            {camera}
            link: {{url: "udp://127.0.0.1:{udps[i]}", sysid: {i + 1}, autopilot_pin_s: 0.2}}
            bus: {{robot: {robot}, listen: ["tcp/127.0.0.1:{zports[i]}"], connect: {json.dumps(others)}}}
        """))
        cfgs.append(p)

    results: dict[str, object] = {}
    cpus = sorted(os.sched_getaffinity(0))
    detections: list[float] = []

    def run() -> None:
        probes = [
            subprocess.Popen(
                [sys.executable, "-m", "onboard.runtime.stallprobe", "--duration", str(window + float(warmup) + 15),
                 "--cpu", str(c), "--priority", str(int(RT) + 20 if int(RT) > 0 else 0)],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )
            for c in cpus
        ]
        procs = [
            subprocess.Popen(
                [sys.executable, "-m", "onboard.agent", "--config", str(c), "--duration", str(window), "--warmup", warmup, "--rt-priority", RT,
                 "--log-level", "INFO", *(["--placeholder-control"] if control == "placeholder" else [])],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )
            for c in cfgs
        ]
        if frames is not None:  # the agents' own detection rate (telemetry), mid-window
            time.sleep(float(warmup) + 0.5 * window)
            for rec in frames.telemetry.latest_all().values():
                detections.append(rec.msg.detection_rate_hz if not rec.msg.ekf_stale else 0.0)
        stats = []
        for pr in procs:
            _, err = pr.communicate(timeout=window + 90)
            assert pr.returncode == 0, err[-2000:]
            m = re.search(r"loop stats (\{.*\})", err)
            assert m, err[-2000:]
            stats.append(json.loads(m.group(1)))
        results["agents"] = stats
        machine = []
        for pr in probes:
            pr.terminate()
            out, err = pr.communicate(timeout=30)
            assert out.strip(), err[-2000:]
            machine.append(json.loads(out.strip().splitlines()[-1]))
        results["machine"] = machine

    try:
        benchmark.pedantic(run, rounds=1, iterations=1)
    finally:
        for p in peers:
            p.stop()
        if frames is not None:
            frames.close()
    stats, machine = results["agents"], results["machine"]
    worst_p99 = max(s["jitter_p99_total_ms"] for s in stats)
    worst_tick = max(s["tick_duration_p99_ms"] for s in stats)
    worst_cpu = max(s["tick_cpu_p99_ms"] for s in stats)  # the loop thread's own CPU time: no preemption
    overruns = sum(s["overruns"] for s in stats)
    stalls = [tuple(x) for m in machine for x in m["stalls"]]
    at = [x for s in stats for x in s["overruns_at"]]  # [start s, duration ms, late ms], the last 256 per agent
    # from the tick's deadline to its end: a stall may delay the wake-up or the work
    explained = during_stalls([(t - lt * 1e-3, (d + lt) * 1e-3) for t, d, lt in at], stalls)
    unexplained = overruns - sum(explained)
    others = [x for x, e in zip(at, explained) if not e]
    big = [late for _, late in stalls if late >= 1e-3]
    benchmark.extra_info.update({"window_s": window, "worst_jitter_p99_ms": worst_p99, "worst_tick_p99_ms": worst_tick,
                                 "worst_tick_cpu_p99_ms": worst_cpu,
                                 "detection_rate_hz": detections, "overruns": overruns,
                                 "overruns_unexplained": unexplained, "agents": stats, "machine": machine})
    print(f"\n3 agents @{HZ:g} Hz ({control}) for {window:g} s: worst jitter p99 {worst_p99:.3f} ms, overruns {overruns}"
          f" ({overruns - unexplained} during machine stalls, {unexplained} unexplained), worst tick p99 {worst_tick:.3f} ms"
          f" (its own CPU time p99 {worst_cpu:.3f} ms)")
    if frames is not None:
        print(f"   camera {CAMERA_HZ:g} Hz: detection rate per agent (telemetry, mid-window) "
              + ", ".join(f"{d:.0f} Hz" for d in detections))
    print(f"   machine stalls >= 1 ms: {len(big)} on {len(machine)} CPUs, >= 4 ms: {sum(x >= 4e-3 for x in big)},"
          f" worst {1e3 * max(big, default=0.0):.1f} ms")
    for t, d, lt in others[:20]:
        near = min(stalls, key=lambda x: abs(x[0] - t), default=(math.nan, math.nan))
        print(f"   unexplained overrun at {t:.3f} s: {d:.2f} ms long, started {lt:.2f} ms late;"
              f" nearest stall {1e3 * near[1]:.2f} ms, ending {1e3 * (near[0] - t):+.1f} ms from the tick's start")
    for s in stats:
        print("  ", {k: v for k, v in s.items() if k != "overruns_at"})
    for s in stats:
        assert s["ticks"] > 0.9 * HZ * window
    # each agent's setpoints reached its PX4 peer at about the loop rate
    for p in peers:
        assert len(p.rx.setpoints) > 0.5 * HZ * window
    if frames is not None and not getattr(benchmark, "disabled", False):
        # the real estimator ran on the frames: each agent's EKF fresh, detecting at about the camera rate
        assert len(detections) == 3 and min(detections) >= 0.5 * CAMERA_HZ, detections
    if STRICT:
        assert worst_p99 <= 1.0 and unexplained == 0


SENDER = textwrap.dedent(
    """
    import sys, time
    from onboard.bus import keys
    from onboard.messages import AgentInfo
    from onboard.bus.session import Bus, BusConfig
    robot, listen, n, rate = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    bus = Bus(BusConfig(robot=robot, listen=[listen])).open()
    pub = bus.publisher(keys.agent_info(robot, 1), AgentInfo)
    print("ready", flush=True)
    sys.stdin.readline()
    t0 = time.monotonic()
    for k in range(n):
        target = t0 + k / rate
        while time.monotonic() < target:
            time.sleep(max(0.0, target - time.monotonic() - 2e-4))
        pub.put(AgentInfo(agent=1, theta_rad=0.78, v_fp_mps=(0.1, 0.0, -0.2), q_fp=(1.0, 0.0, 0.0, 0.0),
                          thrust_n=11.4, stamp_s=time.monotonic(), seq=k + 1))
    time.sleep(0.3)
    bus.close()
    """
)


def test_bench_zeta_latency_one_way(benchmark):
    n = 1000 if getattr(benchmark, "disabled", False) else int(os.environ.get("FPR_BENCH_ZETA_N", 10000))
    robot = f"lat{os.getpid()}"
    port = _tcp_port()
    lat: list[float] = []
    rx = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{_tcp_port()}"], connect=[f"tcp/127.0.0.1:{port}"]))
    rx.open()
    rx.inbox(keys.agent_info(robot, 1), AgentInfo, on_message=lambda r: lat.append(r.t_rx - r.msg.stamp_s))
    sender = subprocess.Popen(
        [sys.executable, "-c", SENDER, robot, f"tcp/127.0.0.1:{port}", str(n), "250"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert sender.stdout.readline().strip() == "ready"
        end = time.monotonic() + 10
        while not rx.peers() and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(0.3)

        def run() -> None:
            sender.stdin.write("go\n")
            sender.stdin.flush()
            sender.wait(timeout=n / 250 + 60)

        benchmark.pedantic(run, rounds=1, iterations=1)
    finally:
        if sender.poll() is None:
            sender.kill()
        rx.close()
    assert len(lat) >= 0.99 * n
    p50, p99, pmax = _p(lat, 0.5) * 1e3, _p(lat, 0.99) * 1e3, max(lat) * 1e3
    benchmark.extra_info.update({"n": len(lat), "p50_ms": p50, "p99_ms": p99, "max_ms": pmax})
    print(f"\nzeta one-way latency over zenoh loopback, {len(lat)} msgs @250 Hz: p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {pmax:.3f} ms")
    assert all(x > 0 for x in lat)
    if STRICT:
        assert p99 <= 1.0


def test_bench_zeta_codec(benchmark):
    codec = Codec(AgentInfo)
    msg = AgentInfo(agent=1, theta_rad=0.78, v_fp_mps=(0.1, 0.0, -0.2), thrust_n=11.4, stamp_s=1.0, seq=7)
    out = benchmark(lambda: codec.decode(codec.encode(msg)))
    assert out == msg
