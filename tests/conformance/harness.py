"""One autopilot (real PX4 SITL or the built-in one) flying the single-quadrotor plant, seen
from a ground station: a pymavlink client on the autopilot's offboard UDP port.

The simulation runs in a background thread, as fast as it can (``speed = None``) or paced
to the wall clock (``speed = 1.0``, for clients that keep wall-clock timeouts: MAVSDK,
MAVProxy). Every received message is stamped with the simulator time, and waits are in
simulator time, so a case reads the same against either target. Setpoint streams are sent
from the simulation thread on the simulator clock (:meth:`Vehicle.stream_attitude`).
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mav

from sitl.lockstep import Simulation
from sitl.plant.single_quad import SingleQuadPlant

GCS_SYSID, GCS_COMPID = 245, 190


@dataclass
class _Stream:
    fn: Callable[[], object]
    active: bool = True


@dataclass
class Vehicle:
    """The autopilot under test (``kind`` "px4" or "builtin") and its plant."""

    kind: str
    sim: Simulation
    plant: SingleQuadPlant
    client_port: int  #: where the autopilot sends (we listen)
    autopilot_port: int  #: where the autopilot listens
    sysid: int = 0
    speed: float | None = None
    msgs: list = field(default_factory=list)
    dead: str = ""
    _stop: bool = False

    def __post_init__(self) -> None:
        self.mav = mav.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.mav.robust_parsing = True
        self.lock = threading.Lock()
        self.sock: socket.socket | None = None
        self.attach()
        self._streams: list[_Stream] = []
        self.sim.every(0.004, self._run_streams)
        self.thread = threading.Thread(target=self._loop, name=f"sim-{self.kind}", daemon=True)
        self.thread.start()
        hb = self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 30.0)
        if hb is None:
            raise RuntimeError(f"{self.kind}: no heartbeat")
        self.sysid = hb[1].get_srcSystem()

    # -- the simulation thread ------------------------------------------------------
    def _loop(self) -> None:
        t_wall, t_sim, speed = time.monotonic(), self.sim.time_s, self.speed
        try:
            while not self._stop:
                if self.speed != speed:
                    t_wall, t_sim, speed = time.monotonic(), self.sim.time_s, self.speed
                self.sim.step()
                if self.sim.disconnected:
                    self.dead = "the simulator lost the autopilot (lockstep)"
                    return
                self._drain()
                if speed:
                    ahead = (self.sim.time_s - t_sim) / speed - (time.monotonic() - t_wall)
                    if ahead > 0.002:
                        time.sleep(ahead)
        except Exception as exc:  # noqa: BLE001 - reported by the next wait
            self.dead = f"simulation thread: {exc!r}"

    def _drain(self) -> None:
        s = self.sock
        if s is None:
            return
        while True:
            try:
                data, _ = s.recvfrom(65535)
            except (BlockingIOError, OSError):
                return
            out = self.mav.parse_buffer(data) or []
            if out:
                t = self.sim.time_s
                with self.lock:
                    self.msgs.extend((t, m) for m in out)

    def _run_streams(self, _sim) -> None:
        for s in self._streams:
            if s.active:
                s.fn()

    # -- the client --------------------------------------------------------------------
    def attach(self) -> None:
        """(Re)bind the client port (after a real client such as MAVSDK had it)."""
        if self.sock is None:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(("127.0.0.1", self.client_port))
            s.setblocking(False)
            self.sock = s

    def detach(self) -> None:
        """Free the client port for another client (MAVSDK, MAVProxy); the simulation goes on."""
        s, self.sock = self.sock, None
        if s is not None:
            s.close()

    @property
    def url(self) -> str:
        return f"127.0.0.1:{self.client_port}"

    def send(self, msg) -> None:
        if self.sock is not None:
            try:
                self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", self.autopilot_port))
            except OSError:
                pass

    def send_raw(self, data: bytes) -> None:
        if self.sock is not None:
            self.sock.sendto(data, ("127.0.0.1", self.autopilot_port))

    @property
    def t(self) -> float:
        return self.sim.time_s

    def mark(self) -> int:
        with self.lock:
            return len(self.msgs)

    def since(self, mark: int, kind: str | None = None) -> list:
        with self.lock:
            out = self.msgs[mark:]
        return [x for x in out if kind is None or x[1].get_type() == kind]

    def clear(self) -> None:
        with self.lock:
            self.msgs.clear()

    def _check(self) -> None:
        if self.dead:
            raise RuntimeError(f"{self.kind}: {self.dead}")

    def run(self, sim_s: float) -> None:
        """Let ``sim_s`` of simulated time pass."""
        end = self.t + sim_s
        while self.t < end:
            self._check()
            time.sleep(0.002)

    def wait(self, pred: Callable, sim_s: float, mark: int | None = None):
        """First ``(t, msg)`` from ``mark`` on (default: now) with ``pred(msg)``, within ``sim_s``."""
        i = self.mark() if mark is None else mark
        end = self.t + sim_s
        while True:
            with self.lock:
                new = self.msgs[i:]
            i += len(new)
            for t, m in new:
                if pred(m):
                    return t, m
            if self.t >= end:
                return None
            self._check()
            time.sleep(0.002)

    def wait_until(self, cond: Callable[[], bool], sim_s: float) -> bool:
        end = self.t + sim_s
        while self.t < end:
            if cond():
                return True
            self._check()
            time.sleep(0.005)
        return cond()

    # -- commands ------------------------------------------------------------------------
    def command(self, command: int, *params: float, target: int | None = None, comp: int = 1,
                sim_s: float = 1.0) -> int | None:
        """COMMAND_LONG; the result of the *last* COMMAND_ACK for it within ``sim_s`` (None: no ACK).
        (This PX4 build sends a provisional ACCEPTED before commander's result for DO_SET_MODE.)"""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        m0 = self.mark()
        self.send(self.mav.command_long_encode(self.sysid if target is None else target, comp, command, 0, *p))
        return self._last_ack(m0, command, sim_s)

    def _last_ack(self, m0: int, command: int, sim_s: float) -> int | None:
        first = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, sim_s, m0)
        if first is None:
            return None
        self.run(0.3)
        acks = [m for _, m in self.since(m0, "COMMAND_ACK") if m.command == command]
        return int(acks[-1].result)

    def set_mode_msg(self, base: int, main: int, sub: int = 0, target: int | None = None) -> int | None:
        """SET_MODE (11); the ACK PX4 sends for it (as DO_SET_MODE)."""
        m0 = self.mark()
        self.send(self.mav.set_mode_encode(self.sysid if target is None else target, base, (main << 16) | (sub << 24)))
        return self._last_ack(m0, mav.MAV_CMD_DO_SET_MODE, 1.0)

    def set_mode(self, main: int, sub: int = 0) -> int | None:
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def heartbeat(self, sim_s: float = 2.0):
        r = self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                      and m.get_srcSystem() == self.sysid, sim_s)
        assert r is not None, f"{self.kind}: no heartbeat"
        return r[1]

    def mode(self) -> tuple[int, int, bool]:
        """(main, sub, armed) from the next HEARTBEAT."""
        hb = self.heartbeat()
        return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF, bool(hb.base_mode & 128)

    def wait_mode(self, main: int, sub: int | None = None, sim_s: float = 5.0):
        """First HEARTBEAT in (main, sub) within ``sim_s``: (t, msg) or None."""
        return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                         and (m.custom_mode >> 16) & 0xFF == main
                         and (sub is None or (m.custom_mode >> 24) & 0xFF == sub), sim_s)

    def armed(self) -> bool:
        return self.mode()[2]

    def set_param(self, name: str, value: float, integer: bool) -> float | None:
        m0 = self.mark()
        v = struct.unpack("<f", struct.pack("<i", int(value)))[0] if integer else float(value)
        typ = mav.MAV_PARAM_TYPE_INT32 if integer else mav.MAV_PARAM_TYPE_REAL32
        self.send(self.mav.param_set_encode(self.sysid, 1, name.encode(), v, typ))
        r = self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, 2.0, m0)
        if r is None:
            return None
        pv = r[1].param_value
        return struct.unpack("<i", struct.pack("<f", pv))[0] if r[1].param_type == mav.MAV_PARAM_TYPE_INT32 else pv

    def get_param(self, name: str) -> float | None:
        m0 = self.mark()
        self.send(self.mav.param_request_read_encode(self.sysid, 1, name.encode(), -1))
        r = self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, 2.0, m0)
        if r is None:
            return None
        pv = r[1].param_value
        return struct.unpack("<i", struct.pack("<f", pv))[0] if r[1].param_type == mav.MAV_PARAM_TYPE_INT32 else pv

    def interval(self, msg_id: int, hz: float) -> int | None:
        return self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    # -- setpoints ---------------------------------------------------------------------------
    def stream_attitude(self, q=(1.0, 0.0, 0.0, 0.0), thrust: float = 0.0, mask: int = 0b111,
                        rates=(0.0, 0.0, 0.0), hz: float = 50.0) -> _Stream:
        """SET_ATTITUDE_TARGET (PX4 frames: FRD in NED) at ``hz`` of simulated time, until stopped."""
        period = int(round(1e6 / hz))
        state = {"next": 0, "last_t": None}

        def fn() -> None:
            now = self.sim.plant.time_usec
            if now >= state["next"]:
                state["next"] = now + period
                self.send(self.mav.set_attitude_target_encode(
                    int(now // 1000) & 0xFFFFFFFF, self.sysid, 1, mask, list(q), *rates, thrust))
                state["last_t"] = now * 1e-6

        s = _Stream(fn)
        s.state = state  # type: ignore[attr-defined]
        self._streams.append(s)
        return s

    def poll_heartbeat(self, hz: float) -> _Stream:
        """REQUEST_MESSAGE(HEARTBEAT) at ``hz`` (finer mode timing than the 1 Hz stream)."""
        period = int(round(1e6 / hz))
        state = {"next": 0, "last_t": None}

        def fn() -> None:
            now = self.sim.plant.time_usec
            if now >= state["next"]:
                state["next"] = now + period
                self.send(self.mav.command_long_encode(self.sysid, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                       mav.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))

        s = _Stream(fn)
        s.state = state  # type: ignore[attr-defined]
        self._streams.append(s)
        return s

    def stop_streams(self) -> float | None:
        """Stop every setpoint stream; the simulator time of the last setpoint sent."""
        last = None
        for s in self._streams:
            s.active = False
            lt = s.state.get("last_t")  # type: ignore[attr-defined]
            last = lt if last is None or (lt is not None and lt > last) else last
        self._streams.clear()
        return last

    # -- truth ---------------------------------------------------------------------------------
    def height(self) -> float:
        """Plant truth: height of the quadrotor's centre above the ground [m]."""
        return float(self.sim.plant.state().q[2])

    def close(self) -> None:
        self.stop_streams()
        self._stop = True
        self.thread.join(5.0)
        self.detach()
