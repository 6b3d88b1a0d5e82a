"""Benchmarks of the simulator (run with --benchmark-enable).

Target (issue 7): lockstep with 3 quadrotors, cameras off, >= 5x real time.
One benchmark round = 1 s of simulated flight (250 autopilot steps, 1000
physics steps) of the FPR hovering in OFFBOARD; the real-time factor is
1 s / mean round time.
"""

from __future__ import annotations

import numpy as np
import pytest

from sitl.autopilot.autopilot import MainMode
from sitl.lockstep import Simulation
from tests.sitl.helpers import make_rig


@pytest.fixture(scope="module")
def hovering():
    """The FPR in the air, all autopilots in OFFBOARD with a fixed setpoint."""
    rig = make_rig()
    from sitl.scenarios.hover import fly_hover

    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=5.0)
    sps = [(a.setpoint.quat, a.setpoint.thrust) for a in rig.autopilots]

    def keep(_: Simulation) -> None:  # a steady setpoint stream, no controller cost
        for a, (q, t) in zip(rig.autopilots, sps):
            a.offboard_attitude(q, t)

    rig.sim.every(0.02, keep)
    return rig


def test_bench_lockstep_1s_3_quadrotors(benchmark, hovering) -> None:
    """Plant (MuJoCo, 1 kHz) + 3 autopilots (250 Hz), cameras off, 1 s simulated."""
    sim = hovering.sim
    benchmark.pedantic(sim.run, args=(1.0,), rounds=5, iterations=1, warmup_rounds=1)
    assert all(a.main_mode == MainMode.OFFBOARD for a in hovering.autopilots)


def test_bench_plant_only_1s(benchmark) -> None:
    """Physics alone: 1000 MuJoCo steps of the free-flying FPR in chunks of 4 (+ forward)."""
    rig = make_rig()
    pl = rig.plant
    pl.set_fpr_state(np.r_[0, 0, 50.0, 1, 0, 0, 0, np.full(3, 0.8)])

    def run() -> None:
        for _ in range(250):
            pl.step(4)

    benchmark.pedantic(run, rounds=5, iterations=1)


def test_bench_lockstep_1s_cameras_on(benchmark) -> None:
    """As above plus 3 synthetic cameras at 20 Hz (640x480, noise, blur, lighting); target >= 1x."""
    from onboard.estimation.config import CameraConfig, MarkerConfig
    from sitl.camera import attach_cameras
    from sitl.config import CameraSimConfig
    from sitl.scenarios.hover import fly_hover

    rig = make_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=3.0)
    sps = [(a.setpoint.quat, a.setpoint.thrust) for a in rig.autopilots]
    rig.sim.every(0.02, lambda _: [a.offboard_attitude(q, t) for a, (q, t) in zip(rig.autopilots, sps)])
    cams = attach_cameras(rig.sim, [CameraConfig()] * 3, MarkerConfig(), CameraSimConfig(enabled=True))
    benchmark.pedantic(rig.sim.run, args=(1.0,), rounds=3, iterations=1)
    assert all(c.captured > 0 for c in cams)


@pytest.mark.parametrize("rate_hz", [20.0, 50.0])
def test_bench_lockstep_1s_with_the_shipped_agents(benchmark, rate_hz) -> None:
    """1 s of hover flown by the shipped agent core x3 (truth + 4.4.1 noise, cameras
    off) on in-process ports, the agents at ``rate_hz``; target (issue 14) >= 5x real time."""
    from onboard.control import load_gains
    from sitl.loopback import BusHub
    from sitl.scenarios.fly import Operator, fly, lockstep_agents
    from sitl.scenarios.runner import Scenario, scenario_reference
    from tests.sitl.conftest import ROOT

    import msgspec

    rig = make_rig()
    gains = load_gains(ROOT / "config" / "gains.yaml")
    hub = BusHub(rig.params.n, lambda: rig.sim.time_s)
    agents = lockstep_agents(rig.sim, rig.autopilots, rig.params, gains, hub, rate_hz=rate_hz)
    sc = msgspec.convert({"name": "bench", "controller": "C", "duration_s": 5.0, "criteria": {"after_s": 1.0}}, Scenario)
    op = Operator(hub, scenario_reference(sc, rig.model, gains, rate_hz), rate_hz=rate_hz)
    assert fly(rig.sim, agents, op, 4.0).armed_ok
    for fn in (op.step, lambda s: [d.tick(s.time_s) for d in agents]):
        rig.sim.every(1.0 / rate_hz, fn, offset_s=rig.sim.time_s)
    benchmark.pedantic(rig.sim.run, args=(1.0,), rounds=5, iterations=1, warmup_rounds=1)
    assert all(a.main_mode == MainMode.OFFBOARD for a in rig.autopilots)
    if benchmark.stats is not None:  # None when the suite runs with --benchmark-disable
        print(f"\nshipped agents at {rate_hz:g} Hz: {1.0 / benchmark.stats['mean']:.1f}x real time")
