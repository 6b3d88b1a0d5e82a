"""Helpers for simulator tests: free UDP port blocks, a lockstep rig."""

from __future__ import annotations

import socket
from dataclasses import dataclass

import msgspec

from onboard.model import FPRModel, RobotParams, load_robot
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint
from sitl.config import MavlinkConfig, SitlConfig, load_sitl_config
from sitl.lockstep import Simulation
from sitl.plant.plant import Plant
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML
from tests.ports import random_base


def free_port_block(n: int) -> int:
    """A base port with ``n`` consecutive free UDP ports on 127.0.0.1."""
    for _ in range(200):
        base = random_base(n)
        socks = []
        try:
            for k in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free UDP port block")


@dataclass
class Rig:
    params: RobotParams
    model: FPRModel
    cfg: SitlConfig
    plant: Plant
    autopilots: list[Autopilot]
    sim: Simulation
    endpoints: list[MavlinkEndpoint]

    def close(self) -> None:
        for e in self.endpoints:
            e.close()


def make_rig(*, mavlink: bool = False, cfg: SitlConfig | None = None, params: RobotParams | None = None) -> Rig:
    params = params or load_robot(ROBOT_YAML)
    cfg = cfg or load_sitl_config(SITL_YAML)
    eps: list[MavlinkEndpoint] = []
    if mavlink:
        n = params.n
        cfg = msgspec.structs.replace(
            cfg, mavlink=MavlinkConfig(remote_port_base=free_port_block(n), local_port_base=free_port_block(n))
        )
    plant = Plant(params, cfg)
    aps = [Autopilot(i, params, cfg) for i in range(params.n)]
    sim = Simulation(plant, aps, cfg.autopilot.rate_hz)
    if mavlink:
        eps = [MavlinkEndpoint(a) for a in aps]
        sim.every(1.0 / cfg.autopilot.rate_hz, lambda s: [e.poll(s.plant.time_usec) for e in eps])
    return Rig(params, FPRModel(params), cfg, plant, aps, sim, eps)
