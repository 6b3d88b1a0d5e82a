"""Hover of the FPR at a flat configuration through the autopilots.

Take-off from the ground, climb, hold a level platform with all legs at θ^d
(thesis 4.4.1 Scenario I without the trajectory), flown by the centralized
ground-truth controller of :mod:`sitl.truth_controller` whose setpoints go to
each autopilot like SET_ATTITUDE_TARGET (FLU/ENU, collective thrust 0..1).
The thrust is normalised with f_max = a_f V + b_f from each power module's
voltage (Appendix C regulation) — with the true a_f, b_f unless given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from onboard.control.config import BatteryThrust
from onboard.control.setpoints import normalised_thrust
from onboard.model import FPRModel
from onboard.model.rotations import quat_to_euler_zyx
from sitl.autopilot.autopilot import Autopilot, MainMode, MavResult
from sitl.lockstep import Simulation
from sitl.truth_controller import TruthController, flat_target

__all__ = ["HoverResult", "fly_hover"]


@dataclass
class HoverResult:
    times_s: list[float] = field(default_factory=list)
    rows: list[np.ndarray] = field(default_factory=list)  #: [x, y, z, roll, pitch, yaw, θ...] (deg for angles)
    target_z: float = 0.0
    theta_deg: float = 45.0
    armed_ok: bool = False

    def window(self, t0: float) -> np.ndarray:
        t = np.asarray(self.times_s)
        return np.asarray(self.rows)[t >= t0]

    def rmse(self, t0: float) -> dict[str, float]:
        """RMS errors after ``t0``: roll, pitch, mean leg angle [deg], position [m]."""
        w = self.window(t0)
        th = w[:, 6:].mean(axis=1)
        pos = w[:, 0:3] - np.array([0.0, 0.0, self.target_z])
        return {
            "roll_deg": float(np.sqrt(np.mean(w[:, 3] ** 2))),
            "pitch_deg": float(np.sqrt(np.mean(w[:, 4] ** 2))),
            "mean_theta_deg": float(np.sqrt(np.mean((th - self.theta_deg) ** 2))),
            "position_m": float(np.sqrt(np.mean(np.sum(pos**2, axis=1)))),
        }


def fly_hover(
    sim: Simulation,
    autopilots: list[Autopilot],
    model: FPRModel,
    *,
    duration_s: float = 12.0,
    theta_deg: float = 45.0,
    climb_m: float = 0.6,
    climb_time_s: float = 4.0,
    control_rate_hz: float = 50.0,
    thrust_law: list[tuple[float, float]] | None = None,
) -> HoverResult:
    """Arm, enter OFFBOARD, climb ``climb_m`` and hold; returns the trajectory."""
    plant = sim.plant
    law = thrust_law or [(b.a_f, b.b_f) for b in plant.batteries]
    ctl = TruthController(model)
    s0 = plant.state()
    z0 = float(s0.q[2])
    res = HoverResult(target_z=z0 + climb_m, theta_deg=theta_deg)
    dt = 1.0 / control_rate_hz
    t_start = sim.time_s

    def control(s: Simulation) -> None:
        st = plant.state()
        t = s.time_s - t_start
        ramp = min(1.0, max(0.0, t - 0.5) / climb_time_s)
        ramp = ramp * ramp * (3 - 2 * ramp)  # smooth
        q_d = flat_target(model, z0 + climb_m * ramp, theta_deg)
        q_d[7:] = st.q[7:] * (1 - ramp) + q_d[7:] * ramp if t < 0.5 + climb_time_s else q_d[7:]
        sps = ctl.setpoints(st.q, st.nu, q_d, dt)
        for i, ap in enumerate(autopilots):
            v = ap.battery.voltage_v if ap.battery is not None else 12.0
            u_f, _ = normalised_thrust(sps[i].thrust_n, max(1.0, BatteryThrust(*law[i]).f_max(v)))  # (C.1, C.2)
            ap.offboard_attitude(sps[i].quat, u_f)
        e = np.degrees(quat_to_euler_zyx(st.q[3:7]))
        res.times_s.append(t)
        res.rows.append(np.r_[st.q[0:3], e, np.degrees(st.q[7:])])

    task = sim.every(dt, control, offset_s=sim.time_s)
    sim.run(0.1)  # estimates and setpoint stream exist before arming (PX4 rule)
    ok = all(ap.arm() == MavResult.ACCEPTED for ap in autopilots)
    ok = ok and all(ap.set_mode(MainMode.OFFBOARD) == MavResult.ACCEPTED for ap in autopilots)
    res.armed_ok = ok
    sim.run(duration_s - 0.1)
    sim.tasks.remove(task)
    return res
