"""The built-in autopilot's command surface on a real PX4, over the agent's own MAVLink link.

The lockstep hover (:func:`sitl.scenarios.hover.fly_hover`) commands each
quadrotor's autopilot directly: ``arm()``, ``set_mode(OFFBOARD)``,
``offboard_attitude(quat, thrust)`` and reads ``battery.voltage_v``.
:class:`Px4Commander` offers the same calls for a PX4 SITL instance, through
:class:`onboard.link.mavlink_link.MavLink` (the agent's link: the one
agent-side module that knows NED/FRD) polled on the simulator clock, so the
same scenario flies real PX4 in lockstep. ``arm`` and ``set_mode`` step the
simulation until PX4 acknowledges (``COMMAND_ACK``) or ``command_timeout_s``
of simulated time passes; a refusal carries PX4's last STATUSTEXT in
:attr:`Px4Commander.last_refusal`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from onboard.link.mavlink_link import LinkConfig, MavLink
from sitl.autopilot.autopilot import MainMode, MavResult, OffboardSetpoint
from sitl.lockstep import Simulation

log = logging.getLogger(__name__)

__all__ = ["Px4Commander", "PX4_LINK_STREAMS"]

#: what the commander asks PX4 for on the offboard link (the agent's defaults, lighter)
PX4_LINK_STREAMS = {"ATTITUDE_QUATERNION": 50.0, "BATTERY_STATUS": 5.0, "SYS_STATUS": 2.0,
                    "EXTENDED_SYS_STATE": 5.0, "LOCAL_POSITION_NED": 10.0}
#: PX4's onboard-mode streams nobody here reads, turned off (MAV_CMD_SET_MESSAGE_INTERVAL -1): parsing
#: them cost the simulator's process a sixth of its time with 3 PX4 in lockstep
QUIET = (mav.MAVLINK_MSG_ID_HIGHRES_IMU, mav.MAVLINK_MSG_ID_ATTITUDE, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
         mav.MAVLINK_MSG_ID_ODOMETRY, mav.MAVLINK_MSG_ID_ALTITUDE, mav.MAVLINK_MSG_ID_VFR_HUD,
         mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 85,  # POSITION_TARGET_LOCAL_*
         mav.MAVLINK_MSG_ID_ATTITUDE_TARGET, mav.MAVLINK_MSG_ID_GPS_RAW_INT, 290, 291)  # ESC_INFO, ESC_STATUS


@dataclass
class _Battery:
    voltage_v: float = 0.0


class Px4Commander:
    """Quadrotor ``index``'s PX4, commanded like :class:`sitl.autopilot.autopilot.Autopilot`."""

    def __init__(self, index: int, sim: Simulation, url: str, sysid: int, *, poll_hz: float = 100.0,
                 command_timeout_s: float = 5.0) -> None:
        self.index = index
        self.sim = sim
        self.link = MavLink(LinkConfig(url=url, sysid=sysid, streams_hz=dict(PX4_LINK_STREAMS),
                                       params=["MC_BAT_SCALE_EN"]))
        self.command_timeout_s = command_timeout_s
        self.setpoint: OffboardSetpoint | None = None
        self.last_refusal = ""
        self._quieted = False
        self._task = sim.every(1.0 / poll_hz, self._poll)

    # -- what fly_hover reads ---------------------------------------------------------
    @property
    def state(self):
        return self.link.state

    @property
    def battery(self) -> _Battery | None:
        st = self.link.state
        return _Battery(st.battery_v) if st.battery_v > 0 else None

    @property
    def armed(self) -> bool:
        return self.link.state.armed

    @property
    def main_mode(self) -> int:
        return self.link.state.main_mode

    def _poll(self, sim: Simulation) -> None:
        st = self.link.poll(sim.time_s)
        if st.alive and not self._quieted:
            self._quieted = True
            cfg = self.link.cfg
            for mid in QUIET:
                self.link.mav.command_long_send(cfg.sysid, cfg.autopilot_compid, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                0, mid, -1, 0, 0, 0, 0, 0)
        for e in self.link.take_events():
            log.info("quadrotor %d link: %s", self.index, e)

    def _run_until(self, cond, timeout_s: float) -> bool:
        end = self.sim.time_s + timeout_s
        while not cond():
            if self.sim.time_s >= end:
                return False
            self.sim.run(0.01)
        return True

    def wait_link(self, timeout_s: float = 10.0) -> bool:
        """Step the simulation until PX4's heartbeat is seen on the offboard link."""
        return self._run_until(lambda: self.link.state.alive, timeout_s)

    def _result(self, pending, what: str) -> MavResult:
        ok = self._run_until(lambda: pending.done, self.command_timeout_s)
        if ok and pending.accepted:
            return MavResult.ACCEPTED
        texts = self.link.state.status_texts
        self.last_refusal = f"{pending.describe()}{': ' + texts[-1] if texts else ''}"
        log.warning("quadrotor %d: PX4 refused %s (%s)", self.index, what, self.last_refusal)
        if pending.result is not None:
            return MavResult(pending.result) if pending.result in MavResult._value2member_map_ else MavResult.FAILED
        return MavResult.FAILED

    # -- commands (the built-in autopilot's signatures) ------------------------------------
    def arm(self, force: bool = False) -> MavResult:
        if not self.wait_link():
            self.last_refusal = "no heartbeat from PX4 on the offboard link"
            return MavResult.FAILED
        return self._result(self.link.arm(self.sim.time_s), "arm")

    def disarm(self, force: bool = False) -> MavResult:
        return self._result(self.link.disarm(self.sim.time_s, force), "disarm")

    def land(self) -> MavResult:
        return self._result(self.link.land(self.sim.time_s), "land")

    def set_mode(self, main: int, sub: int = 0) -> MavResult:
        if main != MainMode.OFFBOARD:
            self.last_refusal = f"mode {main}: only OFFBOARD is commanded through this link"
            return MavResult.UNSUPPORTED
        t = self.sim.time_s
        if not self._run_until(lambda: self.link.setpoint_stream_running(self.sim.time_s), 2.0):
            self.last_refusal = "offboard setpoint stream not running"
            return MavResult.TEMPORARILY_REJECTED
        res = self._result(self.link.set_offboard(self.sim.time_s), "offboard")
        log.debug("quadrotor %d: OFFBOARD after %.2f s", self.index, self.sim.time_s - t)
        return res

    def offboard_attitude(self, quat, thrust: float, rates=None) -> bool:
        """Stream one SET_ATTITUDE_TARGET (attitude FLU→ENU, w first; thrust 0..1)."""
        q = np.asarray(quat, float)
        self.setpoint = OffboardSetpoint(self.sim.plant.time_usec, q, float(thrust), None)
        return self.link.send_attitude_target(self.sim.time_s, tuple(float(c) for c in q), float(thrust))

    def close(self) -> None:
        if self._task in self.sim.tasks:
            self.sim.tasks.remove(self._task)
        self.link.close()
