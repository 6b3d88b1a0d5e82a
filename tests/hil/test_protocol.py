"""Every field the plant sends to PX4, decoded as PX4's SimulatorMavlink parses it
(handle_message_hil_sensor / update_sensors, handle_message_hil_gps,
handle_message_hil_state_quaternion, handle_message_odometry) and checked against
the plant's ground truth with frame matrices written out here, independently of
sitl.hil.frames: world NED = T_w ENU, body FRD = T_b FLU."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from onboard.model.rotations import quat_to_rot
from sitl.airframe import quad_rotor_layout
from sitl.hil.client import Px4Client
from sitl.hil.config import HilConfig
from sitl.hil.link import TcpServerLink
from sitl.hil.sensors import BOOT_USEC

T_W = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU -> NED
T_B = np.diag([1.0, -1.0, -1.0])  # FLU -> FRD
G = 9.80665
R_EARTH = 6371000.0
STEPS = 100


def _local(lat, lon, alt, hil: HilConfig) -> np.ndarray:
    """Small-offset equirectangular (independent of the projection code) -> ENU."""
    n = math.radians(lat - hil.home_lat_deg) * R_EARTH
    e = math.radians(lon - hil.home_lon_deg) * R_EARTH * math.cos(math.radians(hil.home_lat_deg))
    return np.array([e, n, alt - hil.home_alt_m])


@pytest.fixture
def recorded(hil_rig):
    hil = HilConfig(gps_noise_m=0.01, gps_vel_noise_m_s=0.005, vision_odometry=True, connect_timeout_s=10.0,
                    startup_timeout_s=10.0, answer_timeout_s=5.0)
    rig = hil_rig(builtin=False, keep=True, hil=hil, state_interval_us=5000.0)
    truth: dict[int, list] = {}
    rig.sim.every(0.004, lambda s: truth.__setitem__(s.plant.time_usec, [s.plant.hil_state(i) for i in range(3)]))
    rig.sim.run(STEPS * 0.004)
    return rig, truth, hil


def test_handshake_and_lockstep(recorded) -> None:
    rig, _, _ = recorded
    for c, side in zip(rig.clients, rig.sides):
        assert c.heartbeats >= 1  # SimulatorMavlink::send_heartbeat
        assert c.sensors._state.period_us == 5000  # request_hil_state_quaternion honoured
        d = side.decoded.sensors
        assert len(d) == STEPS
        assert [s.time_usec for s in d] == [BOOT_USEC + 4000 * k for k in range(STEPS)]  # 250 Hz, monotonic
        assert [s.answers_before for s in d] == list(range(STEPS))  # never a sample ahead of PX4's answer
        assert all(s.sensor_id == 0 for s in d)  # the lockstep IMU
        assert c.lockstep is True and c.answers == STEPS and not c.armed


def test_hil_sensor_fields(recorded) -> None:
    rig, truth, hil = recorded
    F, D, I = hil.mag_strength_gauss, math.radians(hil.mag_declination_deg), math.radians(hil.mag_inclination_deg)
    field_ned = np.array([F * math.cos(I) * math.cos(D), F * math.cos(I) * math.sin(D), F * math.sin(I)])
    for i, side in enumerate(rig.sides):
        d = side.decoded.sensors
        accs, n_mag, n_baro = [], 0, 0
        for k, s in enumerate(d):
            x = truth[s.time_usec - BOOT_USEC][i]
            R = quat_to_rot(x.quat)  # FLU -> ENU
            R_px4 = T_W @ R @ T_B  # FRD -> NED
            # fields_updated: PX4 SensorSource masks, IMU every sample, mag 125 Hz, baro 50 Hz, no diff pressure
            assert s.fields_updated & ~0b1101111111111 == 0
            assert s.accel is not None and s.gyro is not None
            # HilState.accel_m_s2 is MuJoCo framelinacc = specific force a − g in the world frame
            f_frd = T_B @ R.T @ x.accel_m_s2
            assert np.allclose(s.accel, f_frd, atol=0.4)
            if s.time_usec - BOOT_USEC > 0.1e6:  # settled on the ground (placed 2 mm above it)
                accs.append(s.accel)
            assert np.allclose(s.gyro, T_B @ x.omega_rad_s, atol=0.03)
            if k % 2 == 0:
                n_mag += 1
                assert s.mag_gauss is not None
                assert np.allclose(s.mag_gauss, R_px4.T @ field_ned, atol=0.01)  # gauss, body FRD
            else:
                assert s.mag_gauss is None
            if k % 5 == 0:
                n_baro += 1
                h = hil.home_alt_m + x.position_m[2]
                p_pa = 101325.0 * (1.0 - 2.25577e-5 * h) ** 5.25588
                assert abs(s.baro_pa - p_pa) < 8.0  # hPa on the wire -> Pa in PX4
                assert abs(s.temperature_c - (15.0 - 0.0065 * h)) < 0.01
                assert abs(s.pressure_alt_m - h) < 1.0
            else:
                assert s.baro_pa is None and s.temperature_c is None
        assert n_mag == STEPS // 2 and n_baro == STEPS // 5
        # on the ground, level: PX4's accelerometer reads -g on z (FRD)
        a = np.mean(accs, axis=0)
        assert -10.1 < a[2] < -9.5 and abs(a[0]) < 0.3 and abs(a[1]) < 0.3


def test_hil_gps_and_ground_truth(recorded) -> None:
    rig, truth, hil = recorded
    for i, side in enumerate(rig.sides):
        gps = side.decoded.gps
        assert len(gps) == 4  # 10 Hz over 0.4 s
        utc0 = rig.clients[i].sensors.utc0_usec
        assert abs(utc0 * 1e-6 - time.time()) < 60.0  # HIL_GPS time is UTC (PX4 reads it as such), not 1970
        for g in gps:
            x = truth[g.time_usec - utc0][i]
            assert g.fix_type == 3 and g.satellites == hil.gps_satellites
            assert np.allclose(_local(g.lat_deg, g.lon_deg, g.alt_m, hil), x.position_m, atol=0.06)
            assert np.allclose(g.vel_px4, T_W @ x.velocity_m_s, atol=0.03)
            assert g.eph_m == pytest.approx(hil.gps().eph_m) and g.epv_m == pytest.approx(hil.gps().epv_m)
        states = side.decoded.states
        assert len(states) == 80  # 200 Hz asked by PX4 (5000 us), 0.4 s
        for st in states:
            x = truth[st.time_usec - BOOT_USEC][i]
            R_px4 = T_W @ quat_to_rot(x.quat) @ T_B
            assert np.allclose(quat_to_rot(st.q), R_px4, atol=1e-6)  # FRD -> NED, w first
            assert st.q[0] >= 0
            assert np.allclose(st.rates, T_B @ x.omega_rad_s, atol=1e-6)
            assert np.allclose(_local(st.lat_deg, st.lon_deg, st.alt_m, hil), x.position_m, atol=0.02)
            assert np.allclose(st.vel_px4, T_W @ x.velocity_m_s, atol=0.01)  # cm/s on the wire
            assert np.allclose(st.acc_mg, T_W @ (x.accel_m_s2 - [0.0, 0.0, G]) / G * 1000.0, atol=1.0)  # mG, kinematic
        odo = side.decoded.odometry
        assert len(odo) >= 11
        for m in odo:
            x = truth[m.time_usec - BOOT_USEC][i]
            assert (m.frame_id, m.child_frame_id) == (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD)
            assert np.allclose([m.x, m.y, m.z], T_W @ x.position_m, atol=0.1)
            assert np.allclose(quat_to_rot(np.array(m.q)), T_W @ quat_to_rot(x.quat) @ T_B, atol=1e-6)
            assert m.pose_covariance[0] == pytest.approx(hil.vision_noise_m ** 2)
            assert m.estimator_type == mav.MAV_ESTIMATOR_TYPE_VISION  # -> vehicle_visual_odometry (EKF2)
            assert math.isnan(m.vx) and math.isnan(m.rollspeed)  # skipped by PX4's parser


def test_actuator_controls_as_px4_sends_them() -> None:
    """controls[0:4] 0..1 drive the rotors, NaN (disarmed outputs) -> 0, mode bit 128 = armed, flags bit 0 = lockstep."""
    link = TcpServerLink("127.0.0.1", 0)
    try:
        c = Px4Client(0, link)
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        buf = enc.hil_actuator_controls_encode(4000, [0.2, 1.3, float("nan"), -0.1] + [0.0] * 12, 1 | 128, 1).pack(enc)
        for m in c._parser.parse_buffer(buf):
            c._handle(m)
        assert np.allclose(c.controls, [0.2, 1.0, 0.0, 0.0]) and c.armed and c.lockstep
        buf = enc.hil_actuator_controls_encode(8000, [0.5] * 16, 1, 0).pack(enc)
        for m in c._parser.parse_buffer(buf + b"\xfd\x09garbage"):
            c._handle(m)
        assert not c.armed and c.lockstep is False and c.answers == 2
    finally:
        link.close()


def test_motor_order_is_px4_quad_x() -> None:
    """PX4 quad_x / none_iris: motor 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW
    (CA_ROTOR0 PX>0 PY>0 FRD, KM>0 = CCW)."""
    pos, spin = quad_rotor_layout(0.2)
    frd = pos @ T_B.T
    assert [tuple(np.sign(p[:2])) for p in frd] == [(1, 1), (-1, -1), (1, -1), (-1, 1)]
    assert list(spin) == [-1, -1, 1, 1]  # CCW seen from above pushes the body about -z (FLU)
