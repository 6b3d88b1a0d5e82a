"""Lockstep runner: the simulator clock drives everything, deterministically.

One :meth:`Simulation.step` is one autopilot period (4 ms at 250 Hz): each
quadrotor's client gets its sample and answers (as PX4 does in lockstep),
then the physics advances ``steps_per_autopilot`` timesteps. A client with
``send_sensors`` / ``receive_controls`` (a real PX4 behind
:class:`sitl.hil.client.Px4Client`) gets its sample in a first pass and is
waited for in a second, so n PX4 processes compute their step in parallel
rather than one after the other. Periodic tasks
(controllers, MAVLink endpoints, loggers) are called on the simulator clock.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from sitl.plant.plant import Plant
from sitl.simapi import HilActuatorControls, SimulatorClient

log = logging.getLogger(__name__)

__all__ = ["Simulation", "PeriodicTask", "run_realtime"]

_ZERO4 = np.zeros(4)


@dataclass
class PeriodicTask:
    """``fn(sim)`` every ``period_s`` of simulated time (first call at ``t = offset_s``)."""

    period_s: float
    fn: Callable[["Simulation"], None]
    offset_s: float = 0.0
    next_usec: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not self.period_s > 0:
            raise ValueError(f"task period must be > 0, got {self.period_s!r}")
        self.next_usec = int(round(self.offset_s * 1e6))


class Simulation:
    """Plant + one simulator client per quadrotor + periodic tasks."""

    def __init__(self, plant: Plant, clients: Sequence[SimulatorClient], autopilot_rate_hz: float = 250.0) -> None:
        if len(clients) != plant.n:
            raise ValueError(f"{len(clients)} autopilot clients for {plant.n} quadrotors")
        self.plant = plant
        self.clients = list(clients)
        ratio = 1.0 / (autopilot_rate_hz * plant.dt)
        self.steps_per_autopilot = int(round(ratio))
        if self.steps_per_autopilot < 1 or abs(ratio - self.steps_per_autopilot) > 1e-6:
            raise ValueError(f"autopilot rate {autopilot_rate_hz} Hz is not a divisor of the physics rate")
        self.tasks: list[PeriodicTask] = []
        #: clients that failed (exception, e.g. a PX4 link timeout) or answered
        #: garbage; their quadrotor's rotors stop, the others fly on
        self.disconnected: set[int] = set()
        self.bad_outputs = 0

    @property
    def time_s(self) -> float:
        return self.plant.time_s

    def every(self, period_s: float, fn: Callable[["Simulation"], None], offset_s: float = 0.0) -> PeriodicTask:
        task = PeriodicTask(period_s, fn, offset_s)
        self.tasks.append(task)
        return task

    def step(self) -> None:
        """One autopilot period: tasks due, clients answer, physics advances."""
        pl = self.plant
        now = pl.time_usec
        for t in self.tasks:
            if now >= t.next_usec:
                t.fn(self)
                t.next_usec += int(round(t.period_s * 1e6))
                if t.next_usec <= now:  # a slow task does not pile up calls
                    t.next_usec = now + int(round(t.period_s * 1e6))
        waiting: list[int] = []
        for i, c in enumerate(self.clients):  # every client gets its sample first ...
            if i in self.disconnected:
                pl.set_actuators(i, HilActuatorControls(now, _ZERO4, False))
                continue
            send = getattr(c, "send_sensors", None)
            try:
                if send is not None:
                    send(pl.hil_sensor(i), pl.hil_state(i), pl.hil_battery(i))
                    waiting.append(i)
                    continue
                ctl = c.handle_sensors(pl.hil_sensor(i), pl.hil_state(i), pl.hil_battery(i))
            except Exception as exc:  # noqa: BLE001 - a dead autopilot must not stop the world
                self._lost(i, exc)
                continue
            self._apply(i, ctl)
        for i in waiting:  # ... then the answers are collected: n PX4 compute in parallel
            try:
                ctl = self.clients[i].receive_controls()
            except Exception as exc:  # noqa: BLE001
                self._lost(i, exc)
                continue
            self._apply(i, ctl)
        pl.step(self.steps_per_autopilot)

    def _lost(self, i: int, exc: Exception) -> None:
        pl = self.plant
        log.warning("autopilot %d disconnected at t = %.3f s: %s; its rotors stop", i, pl.time_s, exc)
        self.disconnected.add(i)
        pl.set_actuators(i, HilActuatorControls(pl.time_usec, _ZERO4, False))

    def _apply(self, i: int, ctl: object) -> None:
        if not isinstance(ctl, HilActuatorControls):
            self.bad_outputs += 1
            ctl = HilActuatorControls(self.plant.time_usec, _ZERO4, False)
        self.plant.set_actuators(i, ctl)

    def run(self, duration_s: float, until: Callable[["Simulation"], bool] | None = None) -> None:
        """Advance ``duration_s`` of simulated time (or until ``until(sim)``)."""
        end = self.plant.time_usec + int(round(duration_s * 1e6))
        while self.plant.time_usec < end:
            self.step()
            if until is not None and until(self):
                return


def run_realtime(sim: Simulation, duration_s: float, stop: Callable[[], bool] | None = None, speed: float = 1.0) -> float:
    """Step ``sim`` paced to the wall clock (``speed`` x real time); returns the
    achieved real-time factor. Used with external agents over real sockets."""
    t0 = time.monotonic()
    s0 = sim.time_s
    while sim.time_s - s0 < duration_s:
        if stop is not None and stop():
            break
        sim.step()
        ahead = (sim.time_s - s0) / speed - (time.monotonic() - t0)
        if ahead > 0.002:
            time.sleep(ahead)
    wall = time.monotonic() - t0
    return (sim.time_s - s0) / wall if wall > 0 else float("inf")
