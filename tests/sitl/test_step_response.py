"""Step responses of the simulator's loops, separated (docs/performance.md, Simulator).

1. The built-in autopilot alone: one quadrotor (``SingleQuadPlant``) given a
   5° roll attitude setpoint (what SET_ATTITUDE_TARGET carries) — the inner
   loop (3.39–3.40, mixer 3.41, motor lag) is fast and well damped.
2. The whole robot with every simulated estimation error switched off
   (autopilot EKF stand-in, pose noise): the C-controller with the thesis
   gains holds the platform exactly level and follows a 5° roll step shaped
   by ``gcs.teleop`` with a small overshoot. The hold wander seen in
   ``fpr-sitl demo`` is therefore the outer loop's answer to the estimation
   errors (chiefly the autopilots' velocity errors, through ν = J⁺v (2.21)
   and K_D), not an oscillation of the simulator's own loops.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from onboard.model import FPRModel
from onboard.model.rotations import euler_zyx_to_quat, quat_to_euler_zyx
from sitl.autopilot.autopilot import Autopilot, MainMode
from sitl.config import NoiseConfig, load_sitl_config
from sitl.lockstep import Simulation
from sitl.plant.single_quad import SingleQuadPlant
import sitl.scenarios.runner as runner

from tests.sitl.conftest import SITL_YAML

STEP_DEG = 5.0


def test_autopilot_attitude_step_is_fast_and_damped(params3) -> None:
    cfg = load_sitl_config(SITL_YAML)
    plant = SingleQuadPlant(params3, cfg)
    plant.reset([0.0, 0.0, 2.0])
    ap = Autopilot(0, params3, cfg)
    sim = Simulation(plant, [ap], cfg.autopilot.rate_hz)
    u_hover = params3.m_b[0] * params3.g / plant.batteries[0].f_max()
    ap.offboard_attitude([1.0, 0.0, 0.0, 0.0], u_hover)
    sim.step()
    assert ap.arm(force=True) == 0 and ap.set_mode(int(MainMode.OFFBOARD)) == 0
    log: list[tuple[float, float]] = []

    def setpoint(s: Simulation) -> None:
        r = math.radians(STEP_DEG) if s.time_s >= 1.0 else 0.0
        ap.offboard_attitude(euler_zyx_to_quat(r, 0.0, 0.0), u_hover / math.cos(r))
        log.append((s.time_s, math.degrees(quat_to_euler_zyx(plant.state().q[3:7])[0])))

    sim.every(0.004, setpoint)
    sim.run(3.0)
    t, roll = np.asarray(log).T
    after = t >= 1.0
    peak = float(roll[after].max())
    t_peak = float(t[after][np.argmax(roll[after])]) - 1.0
    final = float(np.mean(roll[t >= 2.5]))
    assert (peak - STEP_DEG) / STEP_DEG < 0.25  # measured 13 %
    assert t_peak < 0.6  # measured 0.42 s
    assert abs(final - STEP_DEG) < 1.5  # the EKF stand-in's attitude error (noise.attitude_deg = 0.5° per axis)


def test_robot_without_estimation_errors_holds_still_and_steps_cleanly(params3) -> None:
    cfg = load_sitl_config(SITL_YAML)
    cfg = msgspec.structs.replace(cfg, noise=NoiseConfig(
        gyro_rad_s=0.0, gyro_bias_rad_s=0.0, accel_m_s2=0.0, attitude_deg=0.0, velocity_m_s=0.0, position_m=0.0,
    ))
    axis = {"initial": 0.0, "min": -20.0, "max": 20.0, "step": 2.0, "rate_limit": 10.0, "cutoff_hz": 1.0}
    sc = msgspec.convert({
        "name": "step-no-estimation-error", "kind": "hover", "controller": "C", "duration_s": 14.0,
        "theta_deg": 45.0, "climb_m": 0.75, "climb_time_s": 3.0, "control_rate_hz": 50.0,
        "pose_noise_m": 0.0, "pose_noise_deg": 0.0,
        "ground_station": {"teleop": {"rate_hz": 50, "n_legs": 3, "roll": axis, "pitch": axis},  # config/demo/gcs.yaml
                           "script": [{"t": 9.0, "set": {"roll": STEP_DEG}}]},
        "criteria": {"after_s": 5.0},
    }, runner.Scenario)
    res = runner.fly_scenario(sc, FPRModel(params3), cfg)[0]
    assert res.armed_ok
    t = np.asarray(res.times_s)
    w = np.asarray(res.rows)
    hold = (t >= 5.0) & (t < 9.0)
    assert np.sqrt(np.mean(w[hold, 3] ** 2)) < 0.1 and np.sqrt(np.mean(w[hold, 4] ** 2)) < 0.1  # measured 0.00
    step = t >= 9.0
    overshoot = (float(w[step, 3].max()) - STEP_DEG) / STEP_DEG
    assert overshoot < 0.2  # measured 11 %
    assert abs(float(np.mean(w[t >= 12.5, 3])) - STEP_DEG) < 0.5
