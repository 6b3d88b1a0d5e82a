"""State estimate of one quadrotor, standing in for PX4's EKF2 fed by an
external vision/mocap source (thesis 4.4.1: velocities "enhanced by the
MOCAP system").

Attitude, velocity and position are the truth plus slowly varying errors
(Ornstein–Uhlenbeck processes with the configured standard deviations and a
2 s correlation time); the angular rate is the gyro minus a bias estimate
that converges like an EKF's (10 s time constant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from onboard.model.rotations import quat_from_axis_angle, quat_mul
from sitl.config import NoiseConfig
from sitl.simapi import HilSensor, HilState

Array = NDArray[np.float64]

__all__ = ["Estimate", "Estimator"]


@dataclass(frozen=True)
class Estimate:
    time_usec: int
    quat: Array  #: FLU → ENU
    omega_rad_s: Array  #: body
    position_m: Array  #: ENU
    velocity_m_s: Array  #: ENU
    acc_m_s2: Array  #: body specific force (IMU)
    gyro_rad_s: Array  #: raw gyro (IMU)
    mag_gauss: Array
    pressure_hpa: float
    pressure_alt_m: float
    temperature_c: float


@dataclass
class Estimator:
    noise: NoiseConfig
    rng: np.random.Generator
    corr_time_s: float = 2.0
    bias_time_s: float = 10.0
    _e_att: Array = field(default_factory=lambda: np.zeros(3))
    _e_vel: Array = field(default_factory=lambda: np.zeros(3))
    _e_pos: Array = field(default_factory=lambda: np.zeros(3))
    _bias: Array = field(default_factory=lambda: np.zeros(3))
    _last_usec: int | None = None
    last: Estimate | None = None

    def update(self, s: HilSensor, x: HilState) -> Estimate:
        dt = 0.0 if self._last_usec is None else max(0.0, (s.time_usec - self._last_usec) * 1e-6)
        self._last_usec = s.time_usec
        a = math.exp(-dt / self.corr_time_s)
        b = math.sqrt(max(0.0, 1.0 - a * a))
        nz = self.noise
        w = self.rng.standard_normal(9)
        self._e_att = a * self._e_att + (b * math.radians(nz.attitude_deg)) * w[0:3]
        self._e_vel = a * self._e_vel + (b * nz.velocity_m_s) * w[3:6]
        self._e_pos = a * self._e_pos + (b * nz.position_m) * w[6:9]
        kb = 1.0 - math.exp(-dt / self.bias_time_s)
        self._bias = self._bias + kb * ((s.gyro_rad_s - x.omega_rad_s) - self._bias)
        ang = float(np.linalg.norm(self._e_att))
        dq = quat_from_axis_angle(self._e_att / ang, ang) if ang > 1e-12 else np.array([1.0, 0, 0, 0])
        self.last = Estimate(
            time_usec=s.time_usec,
            quat=quat_mul(x.quat, dq),
            omega_rad_s=s.gyro_rad_s - self._bias,
            position_m=x.position_m + self._e_pos,
            velocity_m_s=x.velocity_m_s + self._e_vel,
            acc_m_s2=s.acc_m_s2,
            gyro_rad_s=s.gyro_rad_s,
            mag_gauss=s.mag_gauss,
            pressure_hpa=s.abs_pressure_hpa,
            pressure_alt_m=s.pressure_alt_m,
            temperature_c=s.temperature_c,
        )
        return self.last
