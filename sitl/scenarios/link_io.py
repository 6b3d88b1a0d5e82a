"""Agents reach their autopilots the way the real agents do: through
``onboard.link.MavLink`` (their link layer, with its own NED/FRD conversion)
over real UDP to the autopilots' PX4-like endpoints. Used in lockstep: the
links and endpoints are polled on the simulator clock every autopilot step."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.link.mavlink_link import LinkConfig, MavLink
from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint
from sitl.lockstep import Simulation

Array = NDArray[np.float64]

__all__ = ["LinkIO"]


class LinkIO:
    """One ``MavLink`` per agent, bound where PX4's onboard link sends (14540 + i style)."""

    def __init__(self, sim: Simulation, endpoints: list[MavlinkEndpoint], timeout_s: float = 10.0) -> None:
        self.sim = sim
        self.endpoints = endpoints
        self.timeout_s = timeout_s
        self.links = [
            MavLink(LinkConfig(url=f"udp://127.0.0.1:{e.remote[1]}", sysid=e.ap.sysid)) for e in endpoints
        ]
        period = sim.steps_per_autopilot * sim.plant.dt
        sim.every(period, self._poll)

    def _poll(self, sim: Simulation) -> None:
        now = sim.time_s
        for e in self.endpoints:
            e.poll(sim.plant.time_usec)
        for lk in self.links:
            lk.poll(now)

    def ready(self) -> bool:
        return all(lk.state.alive and lk.state.t_attitude > -np.inf and lk.state.t_velocity > -np.inf for lk in self.links)

    def own(self, i: int) -> tuple[Array, Array, float | None]:
        st = self.links[i].state
        return np.asarray(st.q_enu_flu), np.asarray(st.v_enu), (st.battery_v if st.battery_v > 0 else None)

    def send(self, i: int, quat: Array, u_f: float, now: float) -> None:
        self.links[i].send_attitude_target(now, tuple(float(c) for c in quat), float(u_f))

    def _wait(self, pending: list, limit_s: float) -> bool:
        end = self.sim.time_s + limit_s
        while self.sim.time_s < end:
            if all(p.done for p in pending):
                return all(p.accepted for p in pending)
            self.sim.step()
        return False

    def start(self, sim: Simulation) -> bool:
        """Wait for the links, prestream, arm, OFFBOARD (as the agent does)."""
        end = sim.time_s + self.timeout_s
        while sim.time_s < end and not (self.ready() and all(lk.setpoint_stream_running(sim.time_s) for lk in self.links)):
            sim.step()
        if not self.ready():
            return False
        if not self._wait([lk.arm(sim.time_s) for lk in self.links], 3.0):
            return False
        return self._wait([lk.set_offboard(sim.time_s) for lk in self.links], 3.0)

    def close(self) -> None:
        for lk in self.links:
            lk.close()
