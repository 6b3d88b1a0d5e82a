"""Synthetic calibration flights with a known f_max(t) = a_f V(t) + b_f.

:class:`PointMassQuad` is a :class:`.flight.HoverVehicle` whose physics is
independent of the observer's equations (drag and gusts, motor lag, attitude
tracking lag, ground contact, sensor noise); the battery voltage falls
linearly (with noise) and the produced thrust is u_f · f_max(V).  Flown by
:func:`.flight.fly_calibration` (PD hold, no integral term).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onboard.model.rotations import quat_to_rot

from .controller import PDGains
from .flight import FlightProfile, VehicleSample, fly_calibration
from .hoverlog import HoverLog

__all__ = ["SyntheticTruth", "PointMassQuad", "simulate_hover_flight"]

G = 9.81


@dataclass(frozen=True)
class SyntheticTruth:
    a_f: float = 8.02      # thesis Table C.1, quadrotor 1
    b_f: float = -61.66
    mass: float = 1.0
    v_start: float = 12.45
    v_end: float = 11.45


class PointMassQuad:
    """Simulated quadrotor for calibration flights (integrates at ``physics_hz``)."""

    def __init__(self, truth: SyntheticTruth, discharge_s: float, t_discharge0: float = 5.0,
                 seed: int = 0, acc_noise: float = 0.3, vel_noise: float = 0.01,
                 volt_noise: float = 0.01, gust: float = 0.05, physics_hz: float = 200.0) -> None:
        self.truth, self.rng = truth, np.random.default_rng(seed)
        self.discharge_s, self.t_dis0 = discharge_s, t_discharge0
        self.noise = (acc_noise, vel_noise, volt_noise)
        self.gust, self.h = gust, 1.0 / physics_hz
        self.t = 0.0
        self.p, self.v, self.wind = np.zeros(3), np.zeros(3), np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.thrust, self.u, self.q_des = 0.0, 0.0, self.q.copy()
        self.spec_z = G

    def voltage(self, t: float) -> float:
        tr = self.truth
        s = min(max((t - self.t_dis0) / self.discharge_s, 0.0), 1.0)
        return tr.v_start + (tr.v_end - tr.v_start) * s

    def f_max(self, t: float) -> float:
        return self.truth.a_f * self.voltage(t) + self.truth.b_f

    def sample(self) -> VehicleSample:
        an, vn, un = self.noise
        return VehicleSample(self.t, self.p.copy(), self.v + self.rng.normal(0, vn, 3), self.q.copy(),
                             self.spec_z + self.rng.normal(0, an), self.voltage(self.t) + self.rng.normal(0, un))

    def command(self, u_f: float, quat: np.ndarray) -> None:
        self.u, self.q_des = float(u_f), np.asarray(quat, dtype=float)

    def wait(self, dt: float) -> None:
        m, h = self.truth.mass, self.h
        for _ in range(max(1, int(round(dt / h)))):
            q = self.q
            q = q + (h / 0.05) * (self.q_des * np.sign(self.q_des @ q) - q) + self.rng.normal(0, 2e-4, 4)
            self.q = q / np.linalg.norm(q)
            self.thrust += (h / 0.03) * (self.u * self.f_max(self.t) - self.thrust)
            R = quat_to_rot(self.q)
            self.wind += h * (-self.wind / 2.0) + self.rng.normal(0, self.gust * np.sqrt(h), 3)
            f = R[:, 2] * self.thrust - 0.15 * (self.v - self.wind) + np.array([0.0, 0.0, -m * G])
            acc = f / m
            if self.p[2] <= 0.0 and acc[2] <= 0.0:     # resting on the ground
                acc = np.zeros(3)
                self.v[:] = 0.0
            else:
                self.v = self.v + acc * h
                self.p = self.p + self.v * h
                if self.p[2] < 0.0:
                    self.p[2], self.v[:] = 0.0, 0.0
            self.spec_z = float((R.T @ (acc + np.array([0.0, 0.0, G])))[2])
            self.t += h


def simulate_hover_flight(truth: SyntheticTruth = SyntheticTruth(), hover_s: float = 120.0,
                          rate_hz: float = 100.0, seed: int = 0, altitude: float = 1.5,
                          f_max_nominal: float | None = None, gains: PDGains = PDGains(),
                          **vehicle_options) -> HoverLog:
    """Idle 2 s, take off 3 s, hover ``hover_s`` (battery discharging), land 3 s."""
    prof = FlightProfile(hover_s=hover_s, altitude=altitude)
    quad = PointMassQuad(truth, discharge_s=hover_s, t_discharge0=prof.idle_s + prof.takeoff_s,
                         seed=seed, **vehicle_options)
    f_nom = f_max_nominal or (truth.a_f * truth.v_start + truth.b_f)
    log = fly_calibration(quad, truth.mass, f_nom, prof, rate_hz, gains)
    log.source = f"<synthetic seed {seed}>"
    return log
