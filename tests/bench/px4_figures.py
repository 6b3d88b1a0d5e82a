"""Figures of docs/hil.md / docs/performance.md measured on real PX4 SITL (a script, not a test).

    .venv/bin/python -m tests.bench.px4_figures [--build ../shared/px4/px4_sitl.tar.gz]

1. The FPR hover (truth-controlled setpoints, lockstep) on 3 PX4 with each HIL
   sensor profile: hold RMSE, and the error of what the agents would read from
   PX4 (LOCAL_POSITION_NED position and velocity against the plant's truth),
   boot-to-ready, real-time factor.
2. The offboard-loss failsafe on one PX4 (single-quadrotor plant): time from
   the last SET_ATTITUDE_TARGET to PX4's mode change, for COM_OBL_RC_ACT 4 and 5.
"""

from __future__ import annotations

import argparse
import time

import msgspec
import numpy as np

from onboard.link.mavlink_link import LinkConfig
from onboard.model import FPRModel, load_robot
from sitl.config import MavlinkConfig, load_sitl_config
from sitl.hil.config import HilConfig
from sitl.hil.fleet import Px4Fleet
from sitl.hil.offboard import Px4Commander
from sitl.hil.px4_sitl import Px4Build, default_build_spec
from sitl.lockstep import Simulation
from sitl.plant.plant import Plant
from sitl.scenarios.hover import fly_hover
from tests.ports import random_base
from tests.px4.rig import single_quad_px4
from tests.px4.test_px4_flight import PARAMS, Agent, TimedLink, _arm_offboard_climb
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML


def hover(build: Px4Build, hil: HilConfig, duration_s: float = 12.0) -> dict:
    robot = load_robot(ROBOT_YAML)
    model = FPRModel(robot)
    base = random_base(16, step=16)
    cfg = msgspec.structs.replace(load_sitl_config(SITL_YAML),
                                  mavlink=MavlinkConfig(local_port_base=base, remote_port_base=base + 4))
    hil = msgspec.structs.replace(hil, tcp_port_base=base + 8)
    with Px4Fleet.start(build, robot, cfg, hil) as fleet:
        plant = Plant(robot, cfg)
        plant.reset_flat(45.0)
        sim = Simulation(plant, fleet.clients, cfg.autopilot.rate_hz)
        ready = fleet.wait_ready(sim, 60.0)
        cmds = [Px4Commander(i, sim, f"udp://127.0.0.1:{base + 4 + i}", 1 + i) for i in range(3)]
        err: list[tuple[float, float]] = []

        def sample(s: Simulation) -> None:
            if s.time_s - t0 < 6.0:
                return
            for i, c in enumerate(cmds):
                x = plant.hil_state(i)
                st = c.state
                p0 = origin[i]
                err.append((float(np.linalg.norm(np.asarray(st.p_enu) - (x.position_m - p0))),
                            float(np.linalg.norm(np.asarray(st.v_enu) - x.velocity_m_s))))

        # PX4's local origin: with GPS where it booted (first fix), with motion capture the mocap frame's
        origin = [np.zeros(3) if hil.vision_odometry else plant.hil_state(i).position_m.copy() for i in range(3)]
        t0 = sim.time_s
        sim.every(0.1, sample)
        w0 = time.monotonic()
        res = fly_hover(sim, cmds, model, duration_s=duration_s)
        wall = time.monotonic() - w0
        for c in cmds:
            c.close()
    e = np.asarray(err)
    r = res.rmse(t0=6.0)
    return {"armed": res.armed_ok, "roll_deg": r["roll_deg"], "pitch_deg": r["pitch_deg"],
            "theta_deg": r["mean_theta_deg"], "pos_est_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
            "vel_est_m_s": float(np.sqrt(np.mean(e[:, 1] ** 2))), "ready_s": ready, "rtf": duration_s / wall}


def failsafe(build: Px4Build, rc_act: int) -> tuple[float, str]:
    base = random_base(16, step=16)
    ports = (base, base + 4, base + 8)
    with single_quad_px4(build, ports, params={"COM_OBL_RC_ACT": rc_act, "COM_OF_LOSS_T": 1.0}) as rig:
        link = TimedLink(LinkConfig(url=f"udp://127.0.0.1:{ports[2]}", sysid=1, params=list(PARAMS)))
        try:
            agent = Agent(rig, link)
            rig.sim.every(0.02, agent.tick)
            _arm_offboard_climb(agent)
            agent.streaming = False
            t_stop = agent.t_last_sp
            agent.run_until(lambda: link.state.mode != "OFFBOARD", 3.0)
            t, mode = agent.mode_after(t_stop)
            return t - t_stop, mode
        finally:
            link.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default=default_build_spec())
    args = ap.parse_args()
    with Px4Build.resolve(args.build) as build:
        print("profile       armed  roll  pitch  theta [deg]  PX4 pos est  vel est   boot-to-ready [s]   x real time")
        for name, hil in (("gps mocap", HilConfig()), ("gps outdoor", HilConfig(gps_profile="outdoor")),
                          ("vision", HilConfig(vision_odometry=True))):
            h = hover(build, hil)
            print(f"{name:12s}  {h['armed']!s:5s}  {h['roll_deg']:.2f}  {h['pitch_deg']:.2f}   {h['theta_deg']:.2f}"
                  f"        {100 * h['pos_est_m']:.1f} cm      {100 * h['vel_est_m_s']:.1f} cm/s  "
                  f"{', '.join(f'{t:.1f}' for t in h['ready_s'])}      {h['rtf']:.2f}")
        for rc_act in (4, 5):
            dt, mode = failsafe(build, rc_act)
            print(f"COM_OBL_RC_ACT {rc_act}: {mode} {dt:.2f} s after the last setpoint (COM_OF_LOSS_T 1.0 s)")


if __name__ == "__main__":
    main()
