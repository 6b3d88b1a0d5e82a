"""PX4-named parameters of the built-in autopilot (read/write over MAVLink).

Integer parameters travel byte-wise in PARAM_VALUE's float (PX4's encoding,
which MAVSDK expects from a PX4 autopilot).
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.config import AutopilotConfig, BatteryConfig

__all__ = ["Param", "ParamTable", "INT32", "REAL32"]

INT32 = 6  #: MAV_PARAM_TYPE_INT32
REAL32 = 9  #: MAV_PARAM_TYPE_REAL32


@dataclass
class Param:
    name: str
    value: float | int
    type: int


class ParamTable:
    """Ordered PX4-like parameter set; names are at most 16 characters."""

    def __init__(self, ap: AutopilotConfig, bat: BatteryConfig, sysid: int) -> None:
        g = ap.gains
        items: list[tuple[str, float | int, int]] = [
            ("SYS_AUTOSTART", 4001, INT32),  # generic quadrotor x
            ("MAV_SYS_ID", sysid, INT32),
            ("MAV_TYPE", 2, INT32),
            ("COM_OF_LOSS_T", ap.offboard_loss_timeout_s, REAL32),
            # offboard loss action (commander_params.c): 0 Position, 1 Altitude, 2 Stabilized/Manual,
            # 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm; 4 as the FPR sets it (sitl/hil/params.py)
            ("COM_OBL_RC_ACT", 4, INT32),
            ("COM_RC_IN_MODE", 1, INT32),  # manual control from MAVLink only (PX4 SITL's rcS default)
            ("COM_RC_LOSS_T", 0.5, REAL32),  # manual control lost after [s]
            ("COM_DISARM_LAND", 2.0, REAL32),  # auto-disarm after landing [s] (<= 0: off)
            ("COM_DISARM_PRFLT", 10.0, REAL32),  # auto-disarm if no takeoff after arming [s] (<= 0: off)
            ("MPC_LAND_SPEED", ap.land_speed_mps, REAL32),  # AUTO.LAND descent speed [m/s] (PX4: 0.7)
            ("MPC_XY_P", ap.xy_p, REAL32),  # horizontal position gain (PX4: 0.95)
            ("MPC_XY_VEL_P_ACC", ap.xy_vel_p, REAL32),  # horizontal velocity gain (PX4: 1.8)
            ("MPC_TKO_SPEED", 1.5, REAL32),  # AUTO.TAKEOFF climb speed [m/s]
            ("MIS_TAKEOFF_ALT", 2.5, REAL32),  # AUTO.TAKEOFF height above home [m]
            ("RTL_RETURN_ALT", 60.0, REAL32),  # AUTO.RTL return height above home [m]
            ("MPC_THR_HOVER", 0.5, REAL32),  # initial hover thrust (then learned)
            ("MPC_THR_MIN", 0.12, REAL32),
            ("MPC_MANTHR_MIN", 0.08, REAL32),
            ("LNDMC_TRIG_TIME", 1.0, REAL32),
            ("LNDMC_Z_VEL_MAX", 0.25, REAL32),
            ("LNDMC_XY_VEL_MAX", 1.5, REAL32),
            ("LNDMC_ROT_MAX", 20.0, REAL32),
            ("MC_BAT_SCALE_EN", 0, INT32),
            ("MC_ROLL_P", 1.0 / g.tau[0], REAL32),
            ("MC_PITCH_P", 1.0 / g.tau[1], REAL32),
            ("MC_YAW_P", 1.0 / g.tau[2], REAL32),
            ("MC_ROLLRATE_P", g.kp[0], REAL32),
            ("MC_ROLLRATE_I", g.ki[0], REAL32),
            ("MC_ROLLRATE_D", g.kd[0], REAL32),
            ("MC_PITCHRATE_P", g.kp[1], REAL32),
            ("MC_PITCHRATE_I", g.ki[1], REAL32),
            ("MC_PITCHRATE_D", g.kd[1], REAL32),
            ("MC_YAWRATE_P", g.kp[2], REAL32),
            ("MC_YAWRATE_I", g.ki[2], REAL32),
            ("MC_YAWRATE_D", g.kd[2], REAL32),
            ("BAT1_N_CELLS", bat.cells, INT32),
            ("BAT1_V_CHARGED", bat.cell_full_v, REAL32),
            ("BAT1_V_EMPTY", bat.cell_empty_v, REAL32),
        ]
        self._p = {n: Param(n, v, t) for n, v, t in items}
        self.version = 0  #: incremented on every set (lets users cache derived gains)
        self.names = [n for n, _, _ in items]

    def __contains__(self, name: str) -> bool:
        return name in self._p

    def get(self, name: str) -> Param:
        return self._p[name]

    def value(self, name: str) -> float:
        return float(self._p[name].value)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def by_index(self, i: int) -> Param:
        return self._p[self.names[i]]

    def set(self, name: str, value: float) -> Param:
        p = self._p[name]
        p.value = int(round(value)) if p.type == INT32 else float(value)
        self.version += 1
        return p

    def __len__(self) -> int:
        return len(self.names)
