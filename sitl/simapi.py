"""The plant–autopilot boundary: what PX4's simulator MAVLink API carries.

The plant offers, per quadrotor and per autopilot step, a :class:`HilSensor`
(like MAVLink ``HIL_SENSOR``: IMU specific force, gyro, magnetometer,
barometer, temperature, ``fields_updated``), a :class:`HilState` (like
``HIL_STATE_QUATERNION``: ground truth) and a :class:`HilBattery`, and takes
back :class:`HilActuatorControls` (like ``HIL_ACTUATOR_CONTROLS``: normalised
motor outputs 0..1 in PX4's quad-X motor order, armed flag). Any
:class:`SimulatorClient` — the built-in autopilot, or a bridge to a real PX4
(hardware-in-the-loop issue) — sits behind this one interface.

Frames here are the thesis' (world ENU z-up, body FLU); a MAVLink bridge
converts with :mod:`sitl.autopilot.mavlink_endpoint`'s functions, the one
simulator module that knows NED/FRD.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = [
    "HilSensor",
    "HilState",
    "HilBattery",
    "HilActuatorControls",
    "SimulatorClient",
    "FIELDS_ALL",
]

#: ``HIL_SENSOR.fields_updated`` bits (MAVLink HIL_SENSOR_UPDATED_FLAGS):
#: acc 0–2, gyro 3–5, mag 6–8, abs pressure 9, diff pressure 10,
#: pressure altitude 11, temperature 12.
FIELDS_ACC = 0b111
FIELDS_GYRO = 0b111 << 3
FIELDS_MAG = 0b111 << 6
FIELDS_ABS_PRESSURE = 1 << 9
FIELDS_DIFF_PRESSURE = 1 << 10
FIELDS_PRESSURE_ALT = 1 << 11
FIELDS_TEMPERATURE = 1 << 12
FIELDS_ALL = (
    FIELDS_ACC | FIELDS_GYRO | FIELDS_MAG | FIELDS_ABS_PRESSURE | FIELDS_DIFF_PRESSURE
    | FIELDS_PRESSURE_ALT | FIELDS_TEMPERATURE
)


@dataclass(frozen=True)
class HilSensor:
    """IMU and air-data sample of one quadrotor (``HIL_SENSOR``), body FLU."""

    time_usec: int
    acc_m_s2: Array  #: specific force (a − 𝔤) in the body frame [m/s²]
    gyro_rad_s: Array  #: angular velocity in the body frame [rad/s]
    mag_gauss: Array  #: magnetic field in the body frame [gauss]
    abs_pressure_hpa: float
    diff_pressure_hpa: float
    pressure_alt_m: float
    temperature_c: float
    fields_updated: int = FIELDS_ALL


@dataclass(frozen=True)
class HilState:
    """Ground truth of one quadrotor (``HIL_STATE_QUATERNION``), ENU / FLU."""

    time_usec: int
    quat: Array  #: body FLU → world ENU, Hamilton, w first
    omega_rad_s: Array  #: body angular velocity [rad/s]
    position_m: Array  #: world position [m]
    velocity_m_s: Array  #: world velocity [m/s]
    accel_m_s2: Array  #: world acceleration [m/s²]


@dataclass(frozen=True)
class HilBattery:
    """Battery of one quadrotor as its power module measures it."""

    time_usec: int
    voltage_v: float
    current_a: float
    remaining: float  #: state of charge 0..1
    cells: int


@dataclass(frozen=True)
class HilActuatorControls:
    """Normalised motor outputs (``HIL_ACTUATOR_CONTROLS``), PX4 quad-X order."""

    time_usec: int
    controls: Array  #: (4,) in [0, 1]
    armed: bool


class SimulatorClient(Protocol):
    """An autopilot of one quadrotor behind the simulator interface (lockstep:
    the plant advances once the client has answered)."""

    def handle_sensors(self, sensor: HilSensor, state: HilState, battery: HilBattery) -> HilActuatorControls:
        """Consume one sample, return the motor outputs to hold until the next."""
        ...
