"""One real PX4 SITL flying the single-quadrotor plant through the HIL bridge.

:func:`single_quad_px4` owns both sides and stops them in the order the
issue asks for: PX4 first, then the simulator's TCP socket.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from onboard.model import load_robot
from onboard.model.params import RobotParams
from sitl.config import SitlConfig, load_sitl_config
from sitl.hil.client import Px4Client
from sitl.hil.config import HilConfig
from sitl.hil.link import TcpServerLink
from sitl.hil.params import px4_params
from sitl.hil.px4_sitl import Px4Build, Px4Sitl, origin_command
from sitl.lockstep import Simulation
from sitl.plant.single_quad import SingleQuadPlant
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML


@dataclass
class Px4Rig:
    robot: RobotParams
    cfg: SitlConfig
    hil: HilConfig
    plant: SingleQuadPlant
    client: Px4Client
    sim: Simulation
    px4: Px4Sitl

    @property
    def mavlink_url(self) -> str:
        """Where the agent link / MAVSDK listens (PX4 sends here)."""
        return f"udpin://127.0.0.1:{self.px4.instances[0].mavlink_remote_port}"


@contextlib.contextmanager
def single_quad_px4(build: Px4Build, ports: tuple[int, int, int], *, params: Mapping[str, float] | None = None,
                    hil: HilConfig | None = None, ready_timeout_s: float = 60.0, wait_ready: bool = True,
                    ) -> Iterator[Px4Rig]:
    """Plant + HIL client listening on ``ports[0]`` + one PX4 (FPR params + ``params``), ready."""
    tcp, local, remote = ports
    robot = load_robot(ROBOT_YAML)
    cfg = load_sitl_config(SITL_YAML)
    hil = hil or HilConfig(connect_timeout_s=20.0, startup_timeout_s=20.0, answer_timeout_s=5.0)
    p = px4_params(robot, cfg, 0, vision=hil.vision_odometry) | dict(params or {})
    client = Px4Client(0, TcpServerLink("127.0.0.1", tcp), hil, period_s=1.0 / cfg.autopilot.rate_hz,
                       sysid=1)
    after = [origin_command(hil)] if hil.vision_odometry else []
    px4 = Px4Sitl(build, 1, params=[p], tcp_port_base=tcp, mavlink_local_base=local, mavlink_remote_base=remote,
                  after_boot=after)
    try:
        px4.start()
        client.battery_port = px4.instances[0].payload_port if hil.battery_to_px4 else None
        plant = SingleQuadPlant(robot, cfg)
        sim = Simulation(plant, [client], cfg.autopilot.rate_hz)
        rig = Px4Rig(robot, cfg, hil, plant, client, sim, px4)
        if wait_ready:
            client.connect()
            px4.wait_ready(ready_timeout_s, step=lambda: sim.run(0.05))
        yield rig
    finally:
        px4.stop()  # PX4 first: its sim_rcv threads spin if the simulator closes TCP first
        client.close()
