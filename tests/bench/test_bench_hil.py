"""Benchmarks of the HIL simulator interface (run with --benchmark-enable).

One round = 1 s of simulated hover (250 lockstep exchanges per quadrotor):
3 quadrotors, each flown by the built-in autopilot behind PX4's simulator
MAVLink protocol over TCP (HIL_SENSOR + HIL_STATE_QUATERNION [+ HIL_GPS] out,
HIL_ACTUATOR_CONTROLS back, the simulator waiting for every answer), compared
with the same flight with the built-in autopilot called in process; and the
same hover flown by 3 real PX4 SITL (``-k real_px4 -s`` prints the figures).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import msgspec
import pytest

from onboard.model import FPRModel, load_robot
from sitl.autopilot.autopilot import MainMode
from sitl.config import MavlinkConfig, load_sitl_config
from sitl.hil.config import HilConfig
from sitl.hil.fleet import Px4Fleet
from sitl.hil.offboard import Px4Commander
from sitl.lockstep import Simulation, run_realtime
from sitl.plant.plant import Plant
from sitl.scenarios.hover import fly_hover
from sitl.truth_controller import TruthController, flat_target
from tests.hil.conftest import make_hil_rig
from tests.ports import random_base
from tests.px4.conftest import px4_build  # noqa: F401 - fixture
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML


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


# -- real PX4 SITL (../shared/px4/ or FPR_PX4): 3 PX4 processes fly the FPR hover ------------------------
#
# Figures for docs/performance.md ("Real PX4 SITL"): real-time factor in lockstep with the sensors sent
# to every PX4 before waiting for any answer (and, for comparison, one PX4 after the other), achieved
# factor when paced in real time, CPU per process, boot-to-ready. Printed and kept in extra_info.




_TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / _TICK  # utime + stime


class _Sequential:
    """A client seen without send_sensors: the simulator then waits for each PX4 in turn (as before)."""

    def __init__(self, c) -> None:
        self.c = c

    def handle_sensors(self, *a):
        return self.c.handle_sensors(*a)


@pytest.fixture(scope="module")
def px4_hover(px4_build):  # noqa: F811
    robot = load_robot(ROBOT_YAML)
    model = FPRModel(robot)
    base = random_base(16, step=16)
    cfg = load_sitl_config(SITL_YAML)
    cfg = msgspec.structs.replace(cfg, mavlink=MavlinkConfig(local_port_base=base, remote_port_base=base + 4))
    hil = HilConfig(tcp_port_base=base + 8, connect_timeout_s=30.0)
    t0 = time.monotonic()
    with Px4Fleet.start(px4_build, robot, cfg, hil) as fleet:
        plant = Plant(robot, cfg)
        plant.reset_flat(45.0)
        sim = Simulation(plant, fleet.clients, cfg.autopilot.rate_hz)
        ready = fleet.wait_ready(sim, 60.0)
        boot = time.monotonic() - t0
        cmds = [Px4Commander(i, sim, f"udp://127.0.0.1:{base + 4 + i}", 1 + i) for i in range(3)]
        res = fly_hover(sim, cmds, model, duration_s=5.0)
        assert res.armed_ok, [c.last_refusal for c in cmds]
        ctl, z = TruthController(model), res.target_z
        law = [(b.a_f, b.b_f) for b in plant.batteries]

        def hold(s: Simulation) -> None:  # keep hovering: the truth controller's setpoints to each PX4
            st = plant.state()
            for i, (sp, c) in enumerate(zip(ctl.setpoints(st.q, st.nu, flat_target(model, z, 45.0), 0.02), cmds)):
                v = c.battery.voltage_v if c.battery is not None else 12.0
                c.offboard_attitude(sp.quat, sp.thrust_n / max(1.0, law[i][0] * v + law[i][1]))

        sim.every(0.02, hold, offset_s=sim.time_s)
        yield {"sim": sim, "fleet": fleet, "cmds": cmds, "ready": ready, "boot_wall_s": boot, "plant": plant, "z": z}
        for c in cmds:
            c.close()


def _measure(rig, fn, label: str, extra: dict) -> None:
    pids = [x.pid for x in rig["fleet"].px4.instances]
    c0, s0, w0 = [_cpu_s(p) for p in pids], os.times(), time.monotonic()
    t_sim0 = rig["sim"].time_s
    fn()
    wall = time.monotonic() - w0
    s1 = os.times()
    px4 = [100.0 * (_cpu_s(p) - c) / wall for p, c in zip(pids, c0)]
    me = 100.0 * (s1.user + s1.system - s0.user - s0.system) / wall
    rtf = (rig["sim"].time_s - t_sim0) / wall
    extra.update({f"{label}_rtf": round(rtf, 2), f"{label}_cpu_px4_pct": [round(p) for p in px4],
                  f"{label}_cpu_simulator_pct": round(me)})
    print(f"\n{label}: {rtf:.2f}x real time; CPU PX4 {', '.join(f'{p:.0f}' for p in px4)} %, "
          f"simulator {me:.0f} % (nproc {os.cpu_count()}, load {os.getloadavg()[0]:.1f})")
    assert not rig["sim"].disconnected and all(c.state.mode == "OFFBOARD" for c in rig["cmds"])
    assert abs(rig["plant"].state().q[2] - rig["z"]) < 0.2  # still holding the hover


def test_bench_px4_lockstep_3_real_px4_parallel(benchmark, px4_hover) -> None:
    """3 real PX4 + plant in lockstep, sensors to all before any answer is awaited: 1 s simulated."""
    rig = px4_hover
    benchmark.extra_info["boot_to_ready_s"] = [round(t, 2) for t in rig["ready"]]
    benchmark.extra_info["start_to_ready_wall_s"] = round(rig["boot_wall_s"], 2)
    print(f"\nPX4 boot-to-ready {rig['ready']} s; fleet start to all ready {rig['boot_wall_s']:.1f} s")
    _measure(rig, lambda: benchmark.pedantic(rig["sim"].run, args=(1.0,), rounds=5, iterations=1, warmup_rounds=1),
             "lockstep_parallel", benchmark.extra_info)


def test_bench_px4_lockstep_3_real_px4_sequential(benchmark, px4_hover) -> None:
    """Same flight, each PX4 sent its sensors and awaited in turn (the simulator before issue 15)."""
    rig = px4_hover
    sim = rig["sim"]
    clients = sim.clients
    sim.clients = [_Sequential(c) for c in clients]
    try:
        _measure(rig, lambda: benchmark.pedantic(sim.run, args=(1.0,), rounds=5, iterations=1, warmup_rounds=1),
                 "lockstep_sequential", benchmark.extra_info)
    finally:
        sim.clients = clients


def test_bench_px4_realtime_3_real_px4(benchmark, px4_hover) -> None:
    """Paced to the wall clock (fpr-sitl realtime): achieved factor and CPU over 5 s."""
    rig = px4_hover
    _measure(rig, lambda: benchmark.pedantic(run_realtime, args=(rig["sim"], 5.0), rounds=1, iterations=1),
             "realtime", benchmark.extra_info)
