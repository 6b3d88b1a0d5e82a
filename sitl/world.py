"""World disturbances on the simulator clock: wind gusts, payloads attached
and detached mid-flight (Exp. II, 4.4.2). The stiff board of Exp. IV is
geometry (``world.board`` → :func:`sitl.plant.mjcf.build_mjcf`); occlusion
windows belong to the cameras (:mod:`sitl.camera`) and the pose source
(:mod:`sitl.sensing`); the communication cut to the in-process bus
(:class:`sitl.loopback.BusHub`)."""

from __future__ import annotations

import math

import numpy as np

from sitl.config import WorldConfig
from sitl.lockstep import Simulation

__all__ = ["World", "attach_world"]


class World:
    """Applies the configured disturbances to ``sim.plant`` every autopilot step.

    Payload times count from ``origin_s`` of the simulator clock (0 by default;
    a scenario sets it at take-off, so that "attached 4 s into the flight" holds
    whatever the autopilots' start-up took).
    """

    def __init__(self, sim: Simulation, cfg: WorldConfig, origin_s: float = 0.0) -> None:
        self.sim, self.cfg = sim, cfg
        self.origin_s = origin_s
        self.rng = np.random.default_rng(cfg.wind.seed)
        self.gust = np.zeros(3)
        self.payload_attached: list[bool] = [False] * len(cfg.payloads)
        pl = sim.plant
        self._quad_ids = [pl.body_id(f"quad{i}") for i in range(pl.n)]
        self._platform_id = pl.body_id("platform")
        self.wind_m_s = np.asarray(cfg.wind.mean_m_s, float)

    def update(self, sim: Simulation) -> None:
        pl, t = sim.plant, sim.time_s - self.origin_s
        w = self.cfg.wind
        if w.enabled:
            dt = sim.steps_per_autopilot * pl.dt
            a = math.exp(-dt / w.gust_time_s)
            self.gust = a * self.gust + math.sqrt(1 - a * a) * w.gust_std_m_s * self.rng.standard_normal(3)
            self.wind_m_s = np.asarray(w.mean_m_s, float) + self.gust
            st = pl.state()
            d = pl.data
            for i, b in enumerate(self._quad_ids):
                v = pl.hil_state(i).velocity_m_s
                rel = self.wind_m_s - v
                d.xfrc_applied[b, 0:3] = w.quad_drag * rel * np.linalg.norm(rel)
            rel = self.wind_m_s - st.nu[0:3]
            d.xfrc_applied[self._platform_id, 0:3] = w.platform_drag * rel * np.linalg.norm(rel)
        total, offset = 0.0, np.zeros(3)
        changed = False
        for k, p in enumerate(self.cfg.payloads):
            on = t >= p.attach_s and (p.detach_s is None or t < p.detach_s)
            changed |= on != self.payload_attached[k]
            self.payload_attached[k] = on
            if on:
                offset = (offset * total + p.mass_kg * np.asarray(p.offset_m, float)) / (total + p.mass_kg)
                total += p.mass_kg
        if changed:
            pl.set_platform_load(total, offset)

    @property
    def payload_mass_kg(self) -> float:
        return float(sum(p.mass_kg for p, on in zip(self.cfg.payloads, self.payload_attached) if on))


def attach_world(sim: Simulation, cfg: WorldConfig, origin_s: float = 0.0) -> World:
    w = World(sim, cfg, origin_s)
    sim.every(sim.steps_per_autopilot * sim.plant.dt, w.update)
    return w
