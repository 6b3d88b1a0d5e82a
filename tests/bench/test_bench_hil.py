"""Benchmarks of the HIL simulator interface (run with --benchmark-enable).

One round = 1 s of simulated hover (250 lockstep exchanges per quadrotor):
3 quadrotors, each flown by the built-in autopilot behind PX4's simulator
MAVLink protocol over TCP (HIL_SENSOR + HIL_STATE_QUATERNION [+ HIL_GPS] out,
HIL_ACTUATOR_CONTROLS back, the simulator waiting for every answer), compared
with the same flight with the built-in autopilot called in process.
"""

from __future__ import annotations

import pytest

from sitl.autopilot.autopilot import MainMode
from sitl.lockstep import Simulation
from sitl.scenarios.hover import fly_hover
from tests.hil.conftest import make_hil_rig


@pytest.fixture(scope="module")
def hovering_hil():
    rig = make_hil_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=4.0)
    sps = [(a.setpoint.quat, a.setpoint.thrust) for a in rig.autopilots]

    def keep(_: Simulation) -> None:  # steady setpoint stream, no controller cost
        for a, (q, t) in zip(rig.autopilots, sps):
            a.offboard_attitude(q, t)

    rig.sim.every(0.02, keep)
    yield rig
    rig.close()


def test_bench_hil_lockstep_1s_3_px4_protocol_autopilots(benchmark, hovering_hil) -> None:
    """Plant (MuJoCo 1 kHz) + 3 autopilots over PX4's simulator MAVLink API (TCP, lockstep), 1 s simulated."""
    rig = hovering_hil
    n0 = [c.answers for c in rig.clients]
    benchmark.pedantic(rig.sim.run, args=(1.0,), rounds=3, iterations=1, warmup_rounds=1)
    assert not rig.sim.disconnected
    assert all(a.main_mode == MainMode.OFFBOARD for a in rig.autopilots)
    assert all(c.answers > n for c, n in zip(rig.clients, n0))
