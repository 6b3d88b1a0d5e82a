"""Attacks on the agent's MAVLink link, over real UDP on 127.0.0.1, against
the PX4-like peer of the link tests (tests/link/px4_peer.py).

The attacker is another socket (another process's, as far as the link can
tell) that speaks valid MAVLink 2 as the vehicle's own autopilot (sysid 1,
component 1). Before issue 17 the bound link answered whoever spoke last and
believed any well-formed frame: a forged ATTITUDE_QUATERNION flipped the
robot 179°, a flood diverted 30-43 % of the setpoints, NaN rates and a NaN
parameter were stored.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mav

from onboard.link.mavlink_link import LinkConfig, MavLink
from onboard.link.signing import SigningKeyError, format_key, load_key
from onboard.model.rotations import euler_zyx_to_quat
from tests.link.px4_peer import Px4Peer, free_udp_port

LEVEL = (1.0, 0.0, 0.0, 0.0)


class Attacker:
    """A stranger's socket speaking MAVLink 2 as sysid 1 / component 1 (the autopilot)."""

    def __init__(self, port: int, key: bytes | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target = ("127.0.0.1", port)

        class _W:
            def write(w, b):  # noqa: N805
                try:
                    self.sock.sendto(bytes(b), self.target)
                except OSError:
                    pass

        self.mav = mav.MAVLink(_W(), srcSystem=1, srcComponent=1)
        if key is not None:
            self.mav.signing.secret_key, self.mav.signing.sign_outgoing = key, True
        self.received = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def forge(self) -> None:
        """A PX4 heartbeat, OFFBOARD armed, and an attitude flipped 179° about x."""
        self.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                                mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED, 6 << 16, 4)
        q = euler_zyx_to_quat(math.radians(179), 0.0, 0.0)
        self.mav.attitude_quaternion_send(0, *[float(c) for c in q], 0.0, 0.0, 0.0)

    def flood(self, hz: float = 500.0) -> "Attacker":
        def run() -> None:
            while not self._stop.is_set():
                self.forge()
                self.drain()
                time.sleep(1.0 / hz)

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()
        return self

    def drain(self) -> None:
        try:
            while True:
                self.sock.recvfrom(65535)
                self.received += 1
        except (BlockingIOError, OSError):
            pass

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        self.drain()
        self.sock.close()


def run_until(link, pred, timeout=10.0, setpoint=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        now = time.monotonic()
        link.poll(now)
        if setpoint is not None:
            link.send_attitude_target(now, *setpoint)
        if pred():
            return True
        time.sleep(0.004)
    return pred()


def tilt_deg(q) -> float:
    """Angle between the body z axis and the world z axis (w-first quaternion)."""
    w, x, y, z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y)))))


def key_file(tmp_path, key: bytes, name: str = "uav1.mavkey") -> str:
    p = tmp_path / name
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    os.write(fd, format_key(key).encode())
    os.close(fd)
    return str(p)


def make(tmp_path=None, key: bytes | None = None, peer_key: bytes | None = None, **cfg):
    port = free_udp_port()
    kf = key_file(tmp_path, key) if key is not None else None
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=1, heartbeat_hz=5.0, timeout_s=0.5,
                              signing_key=kf, **cfg))
    return link, port


def test_a_strangers_flood_neither_diverts_setpoints_nor_flips_the_attitude():
    link, port = make()
    peer = Px4Peer(remote_port=port, sysid=1).start()
    atk = Attacker(port)
    try:
        assert run_until(link, lambda: link.autopilot_endpoint == ("127.0.0.1", peer.local_port))
        atk.flood()
        t_end = time.monotonic() + 2.0
        worst = 0.0
        while time.monotonic() < t_end:
            now = time.monotonic()
            link.poll(now)
            link.send_attitude_target(now, LEVEL, 0.5)
            worst = max(worst, tilt_deg(link.state.q_enu_flu))
            time.sleep(0.01)
        sent = link.tx_setpoints
        time.sleep(0.2)
        atk.close()
        assert sent > 100
        assert atk.received == 0                                     # 0 % of our datagrams diverted
        assert len(peer.rx.setpoints) >= sent - 2                    # every setpoint reached PX4
        assert worst < 1.0                                           # never believed the 179° flip
        assert link.drops["foreign_source"] > 100                    # the flood: dropped and counted
        assert link.state.mode == "POSCTL" and not link.state.armed  # not the forged OFFBOARD/armed
    finally:
        atk.close()
        peer.stop()
        link.close()


def test_a_stranger_claiming_the_autopilot_before_the_lock_gets_nothing_and_px4_is_locked_once_alone():
    """No autopilot_address: the first source is provisional for autopilot_pin_s;
    a second source claiming the autopilot meanwhile and the link talks to
    neither (whoever spoke first) until one of them is alone for a window."""
    link, port = make(autopilot_pin_s=1.0)
    atk = Attacker(port).flood(200.0)                                 # the stranger speaks first
    peer = None
    try:
        run_until(link, lambda: False, timeout=0.3)
        peer = Px4Peer(remote_port=port, sysid=1).start()
        assert run_until(link, lambda: link.autopilot_ambiguous, timeout=3)
        assert any("two UDP sources claim to be autopilot sysid 1" in e for e in link.take_events())
        run_until(link, lambda: False, timeout=2.0)
        assert link.autopilot_ambiguous and not link.state.detected and not link.state.armed
        before = atk.received
        run_until(link, lambda: False, timeout=1.0)
        atk.drain()
        assert atk.received == before                                 # nothing more to the stranger
        n_sp = len(peer.rx.setpoints)
        assert not link.send_attitude_target(time.monotonic(), LEVEL, 0.5) and len(peer.rx.setpoints) == n_sp
        atk.close()                                                   # the stranger stops: PX4 alone
        assert run_until(link, lambda: link.autopilot_endpoint == ("127.0.0.1", peer.local_port), timeout=5)
        assert run_until(link, lambda: link.state.alive and link.state.mode == "POSCTL")
        assert run_until(link, lambda: len(peer.rx.setpoints) > 10, setpoint=(LEVEL, 0.5))
    finally:
        atk.close()
        if peer is not None:
            peer.stop()
        link.close()


def test_a_configured_autopilot_address_cannot_be_taken_by_whoever_speaks_first():
    """Without a configured address the first valid HEARTBEAT's source is pinned;
    with one, a stranger speaking before PX4 gets nowhere."""
    port, px4_port = free_udp_port(), free_udp_port()
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=1, heartbeat_hz=5.0, timeout_s=0.5,
                              autopilot_address=f"127.0.0.1:{px4_port}"))
    atk = Attacker(port)
    peer = None
    try:
        for _ in range(20):
            atk.forge()
            link.poll(time.monotonic())
            time.sleep(0.01)
        assert not link.state.detected and link.drops["foreign_source"] >= 20
        peer = Px4Peer(remote_port=port, sysid=1, local_port=px4_port).start()
        assert run_until(link, lambda: link.state.alive and len(peer.rx.heartbeats) > 0)
        atk.drain()
        assert atk.received == 0
    finally:
        atk.close()
        if peer is not None:
            peer.stop()
        link.close()


def test_signed_link_works_with_a_signing_px4(tmp_path):
    key = os.urandom(32)
    link, port = make(tmp_path, key)
    peer = Px4Peer(remote_port=port, sysid=1, signing_key=key).start()
    try:
        assert link.signed
        assert run_until(link, lambda: link.state.alive and "MC_BAT_SCALE_EN" in link.state.params)
        arm = link.arm(time.monotonic())
        assert run_until(link, lambda: arm.done) and arm.accepted
        assert run_until(link, lambda: len(peer.rx.setpoints) > 20, setpoint=(LEVEL, 0.5))
        assert peer.rx.rejected == 0 and peer.rx.signed_ok > 20       # PX4 verified every frame of ours
        assert link.mav.signing.goodsig_count > 20 and link.drops["bad_signature"] == 0
    finally:
        peer.stop()
        link.close()


def test_signed_link_drops_unsigned_forged_and_replayed_frames_even_from_the_autopilots_address(tmp_path):
    """Signing is what protects when the source address can be spoofed (or the
    stranger sits on the autopilot's side): the frames come from PX4's own socket."""
    key = os.urandom(32)
    link, port = make(tmp_path, key)
    peer = Px4Peer(remote_port=port, sysid=1, signing_key=key, record_raw=True).start()
    try:
        assert run_until(link, lambda: link.state.alive and link.state.t_attitude > -math.inf)
        forger = mav.MAVLink(None, srcSystem=1, srcComponent=1)       # no key
        q = euler_zyx_to_quat(math.radians(179), 0.0, 0.0)
        flip = forger.attitude_quaternion_encode(0, *[float(c) for c in q], 0.0, 0.0, 0.0).pack(forger)
        wrong = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        wrong.signing.secret_key, wrong.signing.sign_outgoing = os.urandom(32), True
        wrong.signing.timestamp = 2**40
        flip_wrong_key = wrong.attitude_quaternion_encode(0, *[float(c) for c in q], 0, 0, 0).pack(wrong)
        replay = list(peer.sent_raw[:50])                              # PX4's own signed frames, again
        for _ in range(20):
            peer.send_raw(flip)
            peer.send_raw(flip_wrong_key)
        for d in replay:
            peer.send_raw(d)
        worst = 0.0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            link.poll(time.monotonic())
            worst = max(worst, tilt_deg(link.state.q_enu_flu))
            time.sleep(0.005)
        assert worst < 1.0
        assert link.drops["bad_signature"] >= 40 + len(replay) - 5  # unsigned, wrong key, replayed
        assert link.state.alive
    finally:
        peer.stop()
        link.close()


def test_a_wrong_key_never_detects_the_autopilot_and_px4_ignores_an_unsigned_agent(tmp_path):
    key = os.urandom(32)
    link, port = make(tmp_path, os.urandom(32))
    peer = Px4Peer(remote_port=port, sysid=1, signing_key=key).start()
    try:
        assert run_until(link, lambda: link.drops["bad_signature"] > 20, timeout=5)
        assert not link.state.detected
    finally:
        peer.stop()
        link.close()
    link, port = make()                                            # an agent without the key
    peer = Px4Peer(remote_port=port, sysid=1, signing_key=key).start()
    try:
        assert run_until(link, lambda: link.state.alive)          # it can read PX4 (signing is no encryption)
        arm = link.arm(time.monotonic())
        assert run_until(link, lambda: arm.done)
        assert arm.failed == "timeout" and not peer.armed           # but PX4 obeys nothing it sends
        assert peer.rx.rejected > 0 and peer.rx.commands == []
    finally:
        peer.stop()
        link.close()


def test_key_files(tmp_path):
    key = os.urandom(32)
    assert load_key(key_file(tmp_path, key)) == key
    raw = tmp_path / "px4.bin"          # PX4's mavlink-signing-key.bin: key + timestamp
    fd = os.open(raw, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, key + struct.pack("<Q", 123))
    os.close(fd)
    assert load_key(raw) == key
    loose = tmp_path / "loose.key"
    loose.write_text(format_key(key))
    loose.chmod(0o644)
    with pytest.raises(SigningKeyError, match=r"loose.key: mode 0644: .*chmod 600"):
        load_key(loose)
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_key(tmp_path / "missing")
    zero = key_file(tmp_path, bytes(32), "zero.key")
    with pytest.raises(SigningKeyError, match="all-zero"):
        load_key(zero)
    with pytest.raises(SigningKeyError, match=r"missing: cannot read"):
        MavLink(LinkConfig(url=f"udp://127.0.0.1:{free_udp_port()}", signing_key=str(tmp_path / "missing")))


def _send(peer, msg):
    peer.send_as(1, 1, msg)


@pytest.mark.parametrize("name, forge, field", [
    ("NaN body rates", lambda p: p.mav.attitude_quaternion_encode(0, 1.0, 0, 0, 0, math.nan, 0.0, 0.0), "omega_flu"),
    ("1e6 rad/s", lambda p: p.mav.attitude_quaternion_encode(0, 1.0, 0, 0, 0, 1e6, 0.0, 0.0), "omega_flu"),
    ("NaN gyro", lambda p: p.mav.highres_imu_encode(0, 0, 0, -9.81, math.nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), "gyro_flu"),
    ("500 g", lambda p: p.mav.highres_imu_encode(0, 0, 0, -5000.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), "accel_flu"),
    ("1e30 m/s", lambda p: p.mav.local_position_ned_encode(0, 0, 0, 0, 1e30, 0, 0), "v_enu"),
    ("655 V battery", lambda p: p.mav.battery_status_encode(0, 0, 0, 2500, [65534] * 10, 100, -1, -1, 80), "battery_v"),
    ("273 V battery, 10 cells", lambda p: p.mav.battery_status_encode(0, 0, 0, 2500, [27300] * 10, 100, -1, -1, 80),
     "battery_v"),
    ("remaining 120 %", lambda p: p.mav.battery_status_encode(0, 0, 0, 2500, [16000] + [65535] * 9, 100, -1, -1, 120),
     "battery_remaining"),
    ("landed_state 208", lambda p: p.mav.extended_sys_state_encode(0, 208), "landed_state"),
])
def test_implausible_autopilot_values_are_dropped_counted_never_stored(name, forge, field):
    port = free_udp_port()
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=1, heartbeat_hz=5.0, timeout_s=0.5))
    peer = Px4Peer(remote_port=port, sysid=1).start()
    try:
        assert run_until(link, lambda: link.state.alive and link.state.battery_v > 0
                         and link.state.t_imu > -math.inf and link.state.landed_state == 1)
        peer.pause()   # the peer's own stream would overwrite the field again
        time.sleep(0.05)
        link.poll(time.monotonic())
        before = getattr(link.state, field)
        n0 = link.drops["invalid"]
        for _ in range(5):
            _send(peer, forge(peer))
        assert run_until(link, lambda: link.drops["invalid"] >= n0 + 5, timeout=3), name
        assert getattr(link.state, field) == before, name
        assert all(math.isfinite(v) for v in (*link.state.omega_flu, *link.state.gyro_flu, link.state.battery_v))
    finally:
        peer.stop()
        link.close()


def test_a_nan_or_garbage_parameter_is_never_stored():
    """Before: a NaN MC_BAT_SCALE_EN was stored and made int() raise in the
    agent's telemetry every tick (telemetry dead for the flight)."""
    port = free_udp_port()
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=1, heartbeat_hz=5.0, timeout_s=0.5,
                              params=["MC_BAT_SCALE_EN", "MPC_LAND_SPEED"]))
    peer = Px4Peer(remote_port=port, sysid=1, params={"MC_BAT_SCALE_EN": math.nan, "MPC_LAND_SPEED": 0.7}).start()
    try:
        assert run_until(link, lambda: "MPC_LAND_SPEED" in link.state.params and link.drops["invalid"] >= 1)
        assert "MC_BAT_SCALE_EN" not in link.state.params
        assert link.invalid_by_type["PARAM_VALUE"] >= 1
        # an INT32 parameter whose bytes are not 0/1, and a parameter nobody asked for
        bits = struct.unpack("<f", struct.pack("<i", 208))[0]
        _send(peer, peer.mav.param_value_encode(b"MC_BAT_SCALE_EN", bits, mav.MAV_PARAM_TYPE_INT32, 3, 0))
        _send(peer, peer.mav.param_value_encode(b"SYS_AUTOSTART", 1.0, mav.MAV_PARAM_TYPE_REAL32, 3, 1))
        assert run_until(link, lambda: link.drops["unrequested_param"] >= 1 and link.invalid_by_type["PARAM_VALUE"] >= 2)
        assert set(link.state.params) == {"MPC_LAND_SPEED"}
    finally:
        peer.stop()
        link.close()
