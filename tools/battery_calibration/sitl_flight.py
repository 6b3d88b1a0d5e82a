"""The calibration flight in SITL, over the real interface, in lockstep.

One quadrotor (:class:`sitl.plant.single_quad.SingleQuadPlant`: the robot's
quadrotor ``index`` alone, with the simulator's battery whose *true*
f_max = a_f V + b_f is ``battery.a_f[index]``, ``battery.b_f[index]`` of the
simulator config), the built-in PX4-like autopilot and its MAVLink endpoint
on UDP 127.0.0.1, and on the other end the agent's own
:class:`onboard.link.mavlink_link.MavLink` driven by
:func:`.mavlink_vehicle.fly_over_mavlink` — exactly the code that flies the
robot. Only the clock differs: :class:`LockstepClock` advances the
simulator (endpoint polled every autopilot step, link polled after it), so
the flight runs as fast as the CPU allows (about 10x real time) and is
reproducible up to UDP delivery order on loopback.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import msgspec

from onboard.link.mavlink_link import LinkConfig, MavLink
from onboard.model import load_robot
from onboard.model.params import RobotParams
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint
from sitl.config import SitlConfig, load_sitl_config
from sitl.lockstep import Simulation
from sitl.plant.single_quad import SingleQuadPlant

from .controller import PDGains
from .flight import FlightProfile
from .hoverlog import HoverLog
from .mavlink_vehicle import MavlinkVehicle, SafetyLimits, fly_over_mavlink

__all__ = ["LockstepClock", "SitlQuad", "SitlFlight", "fly_sitl", "free_port_pair"]


def free_port_pair() -> int:
    """A port p with p and p + 1 free for UDP on 127.0.0.1 (agent link, autopilot)."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a:
            a.bind(("127.0.0.1", 0))
            p = a.getsockname()[1]
            if p >= 65000:
                continue
            try:
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b:
                    b.bind(("127.0.0.1", p + 1))
            except OSError:
                continue
            return p
    raise OSError("no two consecutive free UDP ports on 127.0.0.1")


class LockstepClock:
    """Simulator time; :meth:`advance` steps the simulation (fixed-rate schedule)."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self._target: float | None = None

    def now(self) -> float:
        return self.sim.time_s

    def advance(self, dt: float, poll: Callable[[float], None]) -> None:
        now = self.sim.time_s
        self._target = now + dt if self._target is None or self._target < now - dt else self._target + dt
        while self.sim.time_s < self._target - 1e-9:
            self.sim.step()
            poll(self.sim.time_s)


class SitlQuad:
    """Plant + autopilot + MAVLink endpoint + the agent-side link on UDP 127.0.0.1.

    Ports: the simulator config's (``mavlink.remote_port_base`` / ``local_port_base``,
    PX4's 14540 / 14580) unless ``port_base`` p is given (link p, autopilot p + 1).
    """

    def __init__(self, params: RobotParams, cfg: SitlConfig, *, index: int = 0, port_base: int | None = None) -> None:
        if port_base is not None:
            cfg = msgspec.structs.replace(
                cfg, mavlink=msgspec.structs.replace(cfg.mavlink, remote_port_base=port_base,
                                                     local_port_base=port_base + 1))
        self.params, self.cfg, self.index = params, cfg, index
        self.plant = SingleQuadPlant(params, cfg, index=index)
        self.autopilot = Autopilot(0, params, cfg)
        self.sim = Simulation(self.plant, [self.autopilot], cfg.autopilot.rate_hz)
        self.endpoint = MavlinkEndpoint(self.autopilot, cfg.mavlink)
        self.sim.every(1.0 / cfg.autopilot.rate_hz, lambda s: self.endpoint.poll(s.plant.time_usec))
        try:
            self.link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{self.endpoint.remote[1]}",
                                           sysid=self.autopilot.sysid))
        except OSError:
            self.endpoint.close()
            raise
        self.clock = LockstepClock(self.sim)
        self.vehicle = MavlinkVehicle(self.link, self.clock)

    @property
    def mass(self) -> float:
        return self.plant.mass

    @property
    def truth(self) -> tuple[float, float]:
        """The simulator's true (a_f, b_f) of this quadrotor's battery."""
        return self.plant.true_a_f, self.plant.true_b_f

    def close(self) -> None:
        self.link.close()
        self.endpoint.close()

    def __enter__(self) -> "SitlQuad":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class SitlFlight:
    log: HoverLog
    true_a_f: float
    true_b_f: float
    mass: float
    sim_s: float
    setpoints: int           # SET_ATTITUDE_TARGET received by the autopilot
    final_armed: bool


def fly_sitl(robot: str | Path | RobotParams = "config/robot.yaml",
             sitl: str | Path | SitlConfig = "config/sitl.yaml", *, index: int = 0,
             profile: FlightProfile = FlightProfile(), f_max_nominal: float | None = None,
             prior: tuple[float, float] = (8.02, -61.66), rate_hz: float = 100.0,
             gains: PDGains = PDGains(), port_base: int | None = None, limits: SafetyLimits = SafetyLimits(),
             log: Callable[[str], None] = lambda s: None) -> SitlFlight:
    """Fly the calibration sortie in SITL over MAVLink/UDP; returns the log and the truth."""
    params = robot if isinstance(robot, RobotParams) else load_robot(robot)
    cfg = sitl if isinstance(sitl, SitlConfig) else load_sitl_config(sitl)
    with SitlQuad(params, cfg, index=index, port_base=port_base) as q:
        q.vehicle.limits = limits
        hl = fly_over_mavlink(q.vehicle, q.mass, profile, f_max_nominal=f_max_nominal, prior=prior,
                              rate_hz=rate_hz, gains=gains, log=log)
        hl.source = f"<SITL quadrotor {index}, MAVLink udp {q.endpoint.remote[1]}>"
        a, b = q.truth
        return SitlFlight(hl, a, b, q.mass, q.sim.time_s, q.endpoint.stats.setpoints, q.autopilot.armed)
