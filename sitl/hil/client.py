"""A real PX4 behind the plant's simulator interface (:class:`~sitl.simapi.SimulatorClient`).

:class:`Px4Client` is what Gazebo's / jMAVSim's MAVLink interface is for PX4:
every autopilot step it sends the quadrotor's sensor messages
(:mod:`sitl.hil.sensors`, HIL_SENSOR last) and takes back
``HIL_ACTUATOR_CONTROLS``, whose ``controls[0:4]`` (PX4 quad-X motor order,
0..1, see :func:`sitl.airframe.quad_rotor_layout`) drive the rotors and whose
``mode & MAV_MODE_FLAG_SAFETY_ARMED`` (128) is the armed flag
(``SimulatorMavlink::actuator_controls_from_outputs``).

Lockstep as PX4 does it: PX4 sets its clock from each ``HIL_SENSOR.time_usec``
(``handle_message_hil_sensor`` → ``px4_clock_settime``) and answers once its
controllers have run (``send`` → ``px4_lockstep_wait_for_components`` →
``send_controls``, ``flags`` bit 0 = lockstep). Before PX4's first answer
(booting: no actuator outputs yet) the simulator sends at about real time
without waiting; after an answer with the lockstep flag it waits for one
answer per HIL_SENSOR. Without the flag (a Pixhawk in HITL runs its own
clock) it never waits and holds the latest outputs — run the simulation in
real time then.

With ``battery_port`` (PX4 SITL: its payload MAVLink port ``14280 + N``, see
``HilConfig.battery_port_base``) the plant's battery also goes to PX4, as ``BATTERY_STATUS`` at ``battery_rate_hz``
(:meth:`sitl.hil.sensors.Px4Sensors.battery_status`): PX4's simulator link
carries no battery, and PX4 SITL's own ``battery_simulator`` knows nothing
of the plant's sag.

Incoming ``COMMAND_LONG`` ``MAV_CMD_SET_MESSAGE_INTERVAL`` for
HIL_STATE_QUATERNION (``SimulatorMavlink::request_hil_state_quaternion``)
sets the ground-truth rate. Anything else is counted and dropped.

Failures raise :class:`~sitl.hil.link.HilError` with one line naming the
quadrotor and link: no PX4 connects (``connect_timeout_s``), PX4 connected
but never answers (``startup_timeout_s``), a lockstep answer is missing
(``answer_timeout_s``), the link closes. :class:`~sitl.lockstep.Simulation`
turns that into "this quadrotor's rotors stop, the others fly on".
"""

from __future__ import annotations

import logging
import socket
import time

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl.hil.config import HilConfig
from sitl.hil.link import HilError, Link, UdpGateway
from sitl.hil.sensors import Px4Sensors
from sitl.simapi import HilActuatorControls, HilBattery, HilSensor, HilState

log = logging.getLogger(__name__)

__all__ = ["Px4Client", "ARMED_FLAG", "LOCKSTEP_FLAG"]

ARMED_FLAG = mav.MAV_MODE_FLAG_SAFETY_ARMED  #: 128, HIL_ACTUATOR_CONTROLS.mode
LOCKSTEP_FLAG = 1  #: HIL_ACTUATOR_CONTROLS.flags bit 0 (PX4 built with the lockstep scheduler)


class Px4Client:
    """PX4 (SITL over TCP or HITL over serial) as the autopilot of quadrotor ``index``."""

    def __init__(self, index: int, link: Link, cfg: HilConfig | None = None, *, period_s: float = 0.004,
                 gateway: UdpGateway | None = None, battery_port: int | None = None,
                 sysid: int | None = None) -> None:
        self.index = index
        self.link = link
        self.gateway = gateway  #: HITL: the Pixhawk's other MAVLink traffic <-> UDP 14540+i
        self.cfg = cfg or HilConfig()
        self.sensors = Px4Sensors(index, self.cfg, sysid=sysid)
        #: PX4 SITL's payload MAVLink port (14280 + N): the plant's battery goes there as BATTERY_STATUS
        self.battery_port = battery_port if self.cfg.battery_to_px4 else None
        self._bat_sock: socket.socket | None = None
        self._bat_next_usec = 0
        self.battery_sent = 0
        self.period_s = period_s
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self.connected = False
        self.lockstep: bool | None = None  #: unknown until PX4's first answer
        self.controls = np.zeros(4)
        self.armed = False
        self.heartbeats = 0
        self.answers = 0
        self.dropped = 0  #: bad or unhandled messages
        self._connected_at = 0.0
        self._last_answer_wall = 0.0
        self._fresh = False
        self._sent_usec = 0
        self._sent_wall = 0.0

    def __repr__(self) -> str:
        return f"Px4Client({self.index}, {self.link.name})"

    def _fail(self, what: str) -> HilError:
        return HilError(f"autopilot {self.index} ({self.link.name}): {what}")

    # -- incoming ---------------------------------------------------------------
    def _pump(self, timeout_s: float) -> None:
        data = self.link.recv(timeout_s)
        if not data:
            return
        for m in self._parser.parse_buffer(data) or []:
            self._handle(m)

    def _handle(self, m) -> None:
        mid = m.get_msgId()
        if mid == mav.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
            u = np.asarray(m.controls[:4], float)
            u = np.where(np.isfinite(u), u, 0.0)  # PX4 sends NaN for disarmed outputs
            self.controls = np.clip(u, 0.0, 1.0)
            self.armed = bool(m.mode & ARMED_FLAG)
            self.lockstep = bool(m.flags & LOCKSTEP_FLAG)
            self.answers += 1
            self._last_answer_wall = time.monotonic()
            self._fresh = True
        elif mid == mav.MAVLINK_MSG_ID_HEARTBEAT:
            self.heartbeats += 1
            if self.gateway is not None:
                self.gateway.send(m.get_msgbuf())
        elif mid == mav.MAVLINK_MSG_ID_COMMAND_LONG and m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(m.param1) == mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
                self.sensors.set_state_interval_us(m.param2)
            else:
                self.dropped += 1
        elif self.gateway is not None and not isinstance(m, mav.MAVLink_bad_data):
            self.gateway.send(m.get_msgbuf())  # telemetry, acks, params ... to the agent
        else:
            self.dropped += 1  # bad data, or a message the simulator interface does not use

    def connect(self) -> None:
        """Wait (``connect_timeout_s``) for PX4 to connect; a no-op once connected.
        Called by the first :meth:`handle_sensors`, or before a real-time run starts."""
        if self.connected:
            return
        try:
            self.link.open(self.cfg.connect_timeout_s)
        except HilError as exc:
            raise HilError(f"autopilot {self.index}: {exc} (is `px4 -i {self.index}` running? see docs/hil.md)") from None
        self.connected = True
        self._connected_at = time.monotonic()
        log.info("autopilot %d: PX4 connected (%s)", self.index, self.link.name)

    # -- SimulatorClient -----------------------------------------------------------
    def handle_sensors(self, sensor: HilSensor, state: HilState, battery: HilBattery) -> HilActuatorControls:
        """:meth:`send_sensors` then :meth:`receive_controls` (one quadrotor on its own)."""
        self.send_sensors(sensor, state, battery)
        return self.receive_controls()

    def send_sensors(self, sensor: HilSensor, state: HilState, battery: HilBattery) -> None:
        """First half of a step: send this sample (HIL_SENSOR last). :class:`~sitl.lockstep.Simulation`
        sends to every PX4 before waiting for any answer, so n PX4 compute in parallel."""
        c = self.cfg
        self.connect()
        self._pump(0.0)  # heartbeats, interval requests queued since the last step
        if self.gateway is not None:
            for frame in self.gateway.poll():  # the agent's commands and setpoints to the Pixhawk
                self.link.send(frame)
        self._fresh = False
        if self.lockstep is False and time.monotonic() - self._last_answer_wall > c.answer_timeout_s:
            raise self._fail(f"no HIL_ACTUATOR_CONTROLS for {c.answer_timeout_s:g} s")  # a silent Pixhawk
        self.link.send(self.sensors.pack(self.sensors.messages(sensor, state)))
        if self.battery_port is not None and sensor.time_usec >= self._bat_next_usec:
            self._send_battery(battery)
            self._bat_next_usec = sensor.time_usec + int(1e6 / self.cfg.battery_rate_hz)
        self._sent_usec = sensor.time_usec
        self._sent_wall = time.monotonic()

    def receive_controls(self) -> HilActuatorControls:
        """Second half: in lockstep wait (``answer_timeout_s``) for PX4's answer to the sample sent;
        booting, pace at about real time; HITL, never wait. Returns the outputs to hold."""
        c = self.cfg
        if self.lockstep:
            deadline = self._sent_wall + c.answer_timeout_s
            while not self._fresh:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise self._fail(f"no HIL_ACTUATOR_CONTROLS within {c.answer_timeout_s:g} s of HIL_SENSOR "
                                     f"t = {self._sent_usec * 1e-6:.3f} s (lockstep lost)")
                self._pump(left)
        elif self.lockstep is None:
            # booting: pace at about real time (from the send: n clients wait together), wait for a first answer
            self._pump(max(0.0, self._sent_wall + self.period_s - time.monotonic()))
            if self.answers == 0 and time.monotonic() - self._connected_at > c.startup_timeout_s:
                raise self._fail(f"PX4 connected but sent no HIL_ACTUATOR_CONTROLS within {c.startup_timeout_s:g} s")
        else:
            self._pump(0.0)  # HITL: PX4 runs its own clock; hold the latest outputs
        return HilActuatorControls(self._sent_usec, self.controls.copy(), self.armed)

    def _send_battery(self, battery: HilBattery) -> None:
        """BATTERY_STATUS to PX4 (MAVLink 2, PX4's sysid, MAV_COMP_ID_BATTERY: PX4 drops a battery
        from another system or from itself). Not on the offboard link: PX4 latches a UDP link's
        partner to the first local sender, and that must be the agent (seen on this build)."""
        if self._bat_sock is None:
            self._bat_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._bat_sock.setblocking(False)
        host = getattr(self.link, "peer_host", None) or "127.0.0.1"
        try:
            self._bat_sock.sendto(self.sensors.pack_battery(battery), (host, self.battery_port))
            self.battery_sent += 1
        except OSError:
            pass  # PX4's MAVLink not up yet (ICMP refused): fine for UDP

    def close(self) -> None:
        if self._bat_sock is not None:
            self._bat_sock.close()
        self.link.close()
        if self.gateway is not None:
            self.gateway.close()
