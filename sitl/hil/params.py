"""The PX4 parameters the FPR needs, per quadrotor, generated from the robot model.

``python -m sitl.hil.params --instance i [--hitl] [--vision] [--format qgc|shell]``
prints them as a QGroundControl parameter file (``sysid compid name value
type``) or as PX4 shell ``param set`` lines (for a SITL ``etc/extras.txt``
or the ``pxh>`` console). See docs/hil.md for why each is there.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from onboard.control.allocation import hover_thrusts
from onboard.model import FPRModel, load_robot, make_q
from onboard.model.params import RobotParams
from sitl.airframe import quad_rotor_layout
from sitl.plant.battery import Battery
from sitl.config import SitlConfig, load_sitl_config

__all__ = ["HOVER_THETA_DEG", "vertical_hover_thrust", "px4_params", "main"]

#: the configuration the robot hovers in (the scenarios' and the demo's θ, ``Plant.reset_flat``)
HOVER_THETA_DEG = 45.0

_INT = {"SYS_HITL", "SYS_AUTOSTART", "MAV_SYS_ID", "MC_BAT_SCALE_EN", "COM_OBL_RC_ACT", "COM_RC_IN_MODE",
        "COM_RCL_EXCEPT", "NAV_DLL_ACT", "NAV_RCL_ACT", "CA_ROTOR_COUNT", "CA_AIRFRAME", "IMU_INTEG_RATE",
        "BAT1_N_CELLS", "EKF2_EV_CTRL", "EKF2_HGT_REF", "EKF2_GPS_CTRL", "SIM_BAT_ENABLE", "SDLOG_BACKEND"} | {
        f"PWM_MAIN_FUNC{j}" for j in range(1, 5)} | {f"HIL_ACT_FUNC{j}" for j in range(1, 5)}


def vertical_hover_thrust(robot: RobotParams, instance: int) -> float:
    """Quadrotor ``instance``'s share of the robot's weight [N]: the vertical component of
    its static hover thrust (:func:`hover_thrusts`), the robot level at θ = ``HOVER_THETA_DEG``.
    Over f_max (C.1) it is PX4's ``MPC_THR_HOVER``."""
    q = make_q(np.zeros(3), [1.0, 0.0, 0.0, 0.0], [math.radians(HOVER_THETA_DEG)] * robot.n)
    return float(hover_thrusts(FPRModel(robot), q)[instance, 2])


def _plant_hover_throttle(robot: RobotParams, cfg: SitlConfig, instance: int) -> float:
    """``MPC_THR_HOVER`` in SITL: :func:`vertical_hover_thrust` over the plant's f_max (C.2)
    at the voltage its full battery gives at that hover (SITL's quadrotors fly from full)."""
    f = vertical_hover_thrust(robot, instance)
    bat = Battery(cfg.battery, cfg.battery.a_f[instance], cfg.battery.b_f[instance])
    bat.update(0.0, [f / 4] * 4)
    return f / bat.f_max()


def px4_params(
    robot: RobotParams, cfg: SitlConfig, instance: int, *, hitl: bool = False, vision: bool = False,
    battery_from_sim: bool = True,
) -> dict[str, float]:
    """Parameter name → value for PX4 instance ``instance`` (quadrotor ``instance``).

    ``battery_from_sim`` (SITL): the simulator sends the plant's battery as BATTERY_STATUS
    (``HilConfig.battery_to_px4``), so PX4's own battery simulator is off; otherwise it is
    held near the plant's hover voltage (issue 15: SIM_BAT_DRAIN 10, SIM_BAT_MIN_PCT 83
    kept it at about 12.24 V; 50 let it fall to 11.64 V in 33 s).
    """
    p: dict[str, float] = {
        "MAV_SYS_ID": cfg.mavlink.sysid_base + instance,  # the agents expect sysid 1 + i
        # offboard loss: COM_OF_LOSS_T (short: before the leg swings), then AUTO.LAND, which the
        # other agents join (docs/failsafes.md)
        "COM_OF_LOSS_T": cfg.autopilot.offboard_loss_timeout_s,
        "COM_OBL_RC_ACT": 4,  # Land
        "MPC_LAND_SPEED": cfg.autopilot.land_speed_mps,
        # in a failsafe AUTO.LAND every quadrotor holds its corner against its leg (docs/failsafes.md)
        "MPC_XY_P": cfg.autopilot.xy_p,
        "MPC_XY_VEL_P_ACC": cfg.autopilot.xy_vel_p,
        # AUTO.LAND starts from it (PX4's hover-thrust estimator learns only above 1 m): at
        # PX4's 0.5, where each quadrotor of the robot hovers at ~0.3, a failsafe AUTO.LAND
        # first climbed 0.2-0.4 m, the corners apart (up to 79 deg, docs/failsafes.md)
        "MPC_THR_HOVER": round(_plant_hover_throttle(robot, cfg, instance), 3),
        "COM_RC_IN_MODE": 1,  # no RC transmitter in the loop
        "COM_RCL_EXCEPT": 4,  # ignore RC loss in Offboard
        "NAV_RCL_ACT": 0,
        "NAV_DLL_ACT": 0,
        # the agents compensate the battery sag in the thrust they send (f_max = a_f V + b_f)
        "MC_BAT_SCALE_EN": 0,
        "IMU_INTEG_RATE": 250,  # px4-rc.simulator: simulator IMU at 250 Hz
        "BAT1_N_CELLS": cfg.battery.cells,
        "BAT1_V_CHARGED": cfg.battery.cell_full_v,
        "BAT1_V_EMPTY": cfg.battery.cell_empty_v,
        "CA_AIRFRAME": 0,  # multirotor
        "CA_ROTOR_COUNT": 4,
    }
    pos, spin = quad_rotor_layout(robot.arm_length)
    for j in range(4):
        p[f"CA_ROTOR{j}_PX"] = round(float(pos[j, 0]), 4)  # forward
        p[f"CA_ROTOR{j}_PY"] = round(float(-pos[j, 1]), 4)  # right (FLU y is left)
        p[f"CA_ROTOR{j}_KM"] = round(float(-spin[j] * cfg.rotors.drag_to_thrust), 4)  # KM > 0: CCW
        p[f"PWM_MAIN_FUNC{j + 1}" if not hitl else f"HIL_ACT_FUNC{j + 1}"] = 101 + j  # Motor 1..4
    tau = cfg.autopilot.gains.tau  # (3.39): MC_*_P = 1 / tau
    p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"] = (round(1.0 / t, 3) for t in tau)
    if hitl:
        p["SYS_HITL"] = 1
        p["SYS_AUTOSTART"] = 1001  # HIL Quadcopter X
    else:
        p["SDLOG_BACKEND"] = 0  # no flight log (SDLOG_MODE -1 does not stop the logger in this build)
        if battery_from_sim:
            p["SIM_BAT_ENABLE"] = 0  # battery_simulator off: the plant's battery comes as BATTERY_STATUS
        else:
            p["SIM_BAT_DRAIN"] = 10.0  # [s] reach the floor quickly after arming ...
            p["SIM_BAT_MIN_PCT"] = 83.0  # ... and stay there: 3 x (3.5 + 0.83 x 0.7) = 12.24 V
    if vision:
        # motion capture only: EKF2 fuses ODOMETRY for position, height and yaw, no GPS.
        # Arming also needs a global origin (Hold, the mode before OFFBOARD, needs a global
        # position): the launcher runs `commander set_ekf_origin` (sitl.hil.px4_sitl).
        p["EKF2_EV_CTRL"] = 15  # horizontal + vertical position, velocity, yaw from ODOMETRY
        p["EKF2_HGT_REF"] = 3  # vision
        p["EKF2_GPS_CTRL"] = 0
    return p


def _format(p: dict[str, float], fmt: str, sysid: int) -> str:
    lines = []
    for k in sorted(p):
        v = p[k]
        if fmt == "shell":
            lines.append(f"param set {k} {int(v) if k in _INT else v}")
        else:  # QGC .params: vehicle-id component-id name value type (6 = INT32, 9 = REAL32)
            lines.append(f"{sysid}\t1\t{k}\t{int(v) if k in _INT else v}\t{6 if k in _INT else 9}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl.hil.params", description="PX4 parameters for FPR quadrotor i")
    ap.add_argument("--robot", default="config/robot.yaml")
    ap.add_argument("--sitl", default="config/sitl.yaml")
    ap.add_argument("--instance", type=int, default=0, help="quadrotor / PX4 instance i")
    ap.add_argument("--hitl", action="store_true", help="Pixhawk in HIL mode (SYS_HITL=1, airframe 1001)")
    ap.add_argument("--vision", action="store_true", help="EKF2 fuses ODOMETRY (motion capture) instead of GPS")
    ap.add_argument("--px4-battery", action="store_true",
                    help="SITL: keep PX4's simulated battery (near the plant's hover voltage) instead of "
                         "the plant's battery sent as BATTERY_STATUS")
    ap.add_argument("--format", choices=("qgc", "shell"), default="qgc")
    args = ap.parse_args(argv)
    try:
        robot = load_robot(args.robot)
        cfg = load_sitl_config(args.sitl)
        if not 0 <= args.instance < robot.n:
            raise ValueError(f"--instance {args.instance}: the robot has quadrotors 0..{robot.n - 1}")
    except (OSError, ValueError) as exc:
        print(f"sitl.hil.params: {exc}", file=sys.stderr)
        return 2
    p = px4_params(robot, cfg, args.instance, hitl=args.hitl, vision=args.vision,
                   battery_from_sim=not args.px4_battery)
    sys.stdout.write(_format(p, args.format, cfg.mavlink.sysid_base + args.instance))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
