"""Fixtures of the HIL tests: a plant whose quadrotors are flown by PX4-protocol peers."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from onboard.model import FPRModel, load_robot
from sitl.autopilot.autopilot import Autopilot
from sitl.config import SitlConfig, load_sitl_config
from sitl.hil.client import Px4Client
from sitl.hil.config import HilConfig
from sitl.hil.frames import GeoOrigin
from sitl.hil.link import TcpServerLink
from sitl.hil.px4_side import Px4Side
from sitl.lockstep import Simulation
from sitl.plant.plant import Plant
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML


@dataclass
class HilRig:
    model: FPRModel
    cfg: SitlConfig
    hil: HilConfig
    plant: Plant
    clients: list[Px4Client]
    sides: list[Px4Side]
    autopilots: list[Autopilot]
    sim: Simulation

    def close(self) -> None:
        for s in self.sides:
            s.stop()
        for c in self.clients:
            c.close()


def make_hil_rig(*, builtin: bool = True, hil: HilConfig | None = None, keep: bool = False,
                 state_interval_us: float = 4000.0, theta_deg: float = 45.0, **side_kw) -> HilRig:
    """Plant + one Px4Client (TCP, OS-chosen port) + one PX4-side peer per quadrotor;
    with ``builtin`` the peers run the built-in autopilot behind the wire protocol."""
    params = load_robot(ROBOT_YAML)
    model = FPRModel(params)
    cfg = load_sitl_config(SITL_YAML)
    hil = hil or HilConfig(connect_timeout_s=10.0, startup_timeout_s=10.0, answer_timeout_s=5.0)
    origin = GeoOrigin(hil.home_lat_deg, hil.home_lon_deg, hil.home_alt_m)
    links = [TcpServerLink("127.0.0.1", 0) for _ in range(params.n)]
    clients = [Px4Client(i, link, hil) for i, link in enumerate(links)]
    aps = [Autopilot(i, params, cfg) for i in range(params.n)] if builtin else []
    sides = [
        Px4Side("127.0.0.1", link.port, autopilot=aps[i] if builtin else None, origin=origin,
                state_interval_us=state_interval_us, keep=keep, sysid=1 + i, **side_kw).start()
        for i, link in enumerate(links)
    ]
    plant = Plant(params, cfg)
    plant.reset_flat(theta_deg)
    sim = Simulation(plant, clients, cfg.autopilot.rate_hz)
    return HilRig(model, cfg, hil, plant, clients, sides, aps, sim)


@pytest.fixture
def hil_rig():
    rigs: list[HilRig] = []

    def make(**kw) -> HilRig:
        r = make_hil_rig(**kw)
        rigs.append(r)
        return r

    yield make
    for r in rigs:
        r.close()
