"""PX4 SITL for every quadrotor of the plant, launched and stopped with its simulator clients.

:class:`Px4Fleet` owns both sides of the simulator link, so it can stop them
in the order the issue asks for: PX4 first (SIGTERM, then SIGKILL), then the
simulator's TCP sockets — PX4's ``sim_rcv`` threads spin at ~97 % CPU when
the simulator closes first. Each PX4 gets the FPR parameters of
:func:`sitl.hil.params.px4_params` at boot, the mocap mode its EKF origin
(:func:`sitl.hil.px4_sitl.origin_command`), and the plant's battery arrives
on its payload link (:class:`sitl.hil.client.Px4Client`).

::

    with Px4Fleet.start(build, robot, cfg, hil) as fleet:       # PX4 connected to the clients
        sim = Simulation(plant, fleet.clients, cfg.autopilot.rate_hz)
        fleet.wait_ready(sim, 60.0)                              # steps sim until every PX4 is ready
        ...
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from typing import Self

from onboard.model.params import RobotParams
from sitl.config import SitlConfig
from sitl.hil.client import Px4Client
from sitl.hil.config import HilConfig
from sitl.hil.factory import AutopilotSpec, close_clients, make_clients
from sitl.hil.link import HilError
from sitl.hil.params import px4_params
from sitl.hil.px4_sitl import Px4Build, Px4Error, Px4Sitl, origin_command
from sitl.lockstep import Simulation

log = logging.getLogger(__name__)

__all__ = ["Px4Fleet"]


class Px4Fleet:
    """n PX4 SITL processes (:class:`Px4Sitl`) + the n :class:`Px4Client` they connect to."""

    def __init__(self, px4: Px4Sitl, clients: list[Px4Client]) -> None:
        self.px4 = px4
        self.clients = clients

    @classmethod
    def start(cls, build: Px4Build, robot: RobotParams, cfg: SitlConfig, hil: HilConfig, *,
              extra_params: Mapping[str, float] | None = None, speed_factor: float | None = None,
              ulog: bool = False, connect_timeout_s: float | None = None) -> Self:
        """Listen, start PX4 (ports of ``cfg.mavlink`` and ``hil.tcp_port_base``), wait for every
        connection (``hil.connect_timeout_s``); on any failure nothing is left running."""
        ml = cfg.mavlink
        clients = make_clients(AutopilotSpec("px4-sitl"), robot, cfg, hil)  # listening before PX4 starts
        params = [px4_params(robot, cfg, i, vision=hil.vision_odometry, battery_from_sim=hil.battery_to_px4)
                  | dict(extra_params or {}) for i in range(robot.n)]
        px4 = Px4Sitl(build, robot.n, params=params, tcp_port_base=hil.tcp_port_base,
                      mavlink_local_base=ml.local_port_base, mavlink_remote_base=ml.remote_port_base,
                      sysid_base=ml.sysid_base, speed_factor=speed_factor, ulog=ulog,
                      after_boot=[origin_command(hil)] if hil.vision_odometry else ())
        fleet = cls(px4, clients)  # type: ignore[arg-type]
        try:
            px4.start()
            for c, x in zip(clients, px4.instances):
                if c.battery_port is not None:
                    c.battery_port = x.payload_port
            fleet._connect(hil.connect_timeout_s if connect_timeout_s is None else connect_timeout_s)
        except BaseException:
            fleet.close()
            raise
        return fleet

    def _connect(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        for c in self.clients:
            while True:
                try:
                    c.link.open(0.1)
                    break
                except HilError:
                    self.px4.check()  # a PX4 that died says so at once
                    if time.monotonic() > deadline:
                        raise Px4Error(f"autopilot {c.index}: PX4 did not connect on {c.link.name} within "
                                       f"{timeout_s:g} s: {self.px4.instances[c.index].tail()}") from None
            c.connect()

    def wait_ready(self, sim: Simulation, timeout_s: float = 60.0, step_s: float = 0.05) -> list[float]:
        """Step ``sim`` (lockstep, as fast as PX4 answers) until every PX4 is ready; boot-to-ready [s]."""
        ready = self.px4.wait_ready(timeout_s, step=lambda: sim.run(step_s))
        log.info("PX4 ready: %s", ", ".join(f"quadrotor {i} {t:.1f} s" for i, t in enumerate(ready)))
        return ready

    def close(self) -> None:
        """PX4 first, then the simulator's sockets."""
        try:
            self.px4.stop()
        finally:
            close_clients(self.clients)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
