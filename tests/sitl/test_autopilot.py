"""Built-in autopilot: attitude law (3.39), mixer (3.41), commander, failsafe, battery truth (C.2)."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from onboard.model.rotations import euler_zyx_to_quat, quat_from_axis_angle
from sitl.autopilot.attitude import rate_setpoint
from sitl.autopilot.autopilot import MainMode, MavResult, SubMode
from sitl.autopilot.mixer import QuadMixer
from sitl.config import BatteryConfig, SitlConfig
from sitl.airframe import quad_rotor_layout
from sitl.scenarios.hover import fly_hover
from sitl.simapi import HilActuatorControls
from tests.sitl.helpers import make_rig

unit = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=40, deadline=None)
@given(unit, unit)
def test_rate_setpoint_is_antipode_invariant(a: list[float], b: list[float]) -> None:
    """ω^d(q) = ω^d(−q) (3.39: no unwinding)."""
    q, qd = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    tau, big = [0.2, 0.2, 0.3], [100.0] * 3
    np.testing.assert_allclose(rate_setpoint(q, qd, tau, big), rate_setpoint(-q, qd, tau, big), atol=1e-12)
    np.testing.assert_allclose(rate_setpoint(q, qd, tau, big), rate_setpoint(q, -qd, tau, big), atol=1e-12)


def test_rate_setpoint_small_error_is_error_over_tau() -> None:
    q_d = quat_from_axis_angle([1.0, 0, 0], 0.01)
    w = rate_setpoint([1.0, 0, 0, 0], q_d, [0.2, 0.2, 0.2], [10.0] * 3)
    np.testing.assert_allclose(w, [0.01 / 0.2, 0, 0], rtol=1e-4)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.2, 0.8), st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3))
def test_mixer_reproduces_thrust_and_torque(t: float, tq: list[float]) -> None:
    pos, spin = quad_rotor_layout(0.17)
    mx = QuadMixer(pos, spin, 0.016, 25.0)
    torque = np.array(tq) * np.array([1.0, 1.0, 0.05])
    u, sat = mx.mix(t, torque)
    if not sat:
        np.testing.assert_allclose(mx.wrench(u), np.r_[t * 25.0, torque], atol=1e-9)
    assert np.all((u >= 0) & (u <= 1))


def test_px4_quad_x_motor_order_signs() -> None:
    """Positive roll (FLU x) raises the left motors 2, 3; positive yaw (FLU z) the CW motors 3, 4."""
    pos, spin = quad_rotor_layout(0.17)
    mx = QuadMixer(pos, spin, 0.016, 25.0)
    u, _ = mx.mix(0.5, np.array([0.05, 0.0, 0.0]))
    assert u[1] > 0.5 and u[2] > 0.5 and u[0] < 0.5 and u[3] < 0.5
    u, _ = mx.mix(0.5, np.array([0.0, 0.0, 0.01]))
    assert u[2] > 0.5 and u[3] > 0.5 and u[0] < 0.5 and u[1] < 0.5


def test_true_max_thrust_follows_battery_law() -> None:
    """Full outputs give f_max = a_f V + b_f (C.2) once the motor lag has settled."""
    rig = make_rig()
    pl = rig.plant
    pl.set_fpr_state(np.r_[0, 0, 5.0, 1, 0, 0, 0, np.full(3, 0.8)])
    for i in range(3):
        pl.set_actuators(i, HilActuatorControls(0, np.ones(4), True))
    for _ in range(100):  # 10 motor time constants, voltage updated every 4 ms as in a run
        pl.step(4)
    for i in range(3):
        b = pl.batteries[i]
        expect = b.a_f * b.voltage_v + b.b_f
        assert pl.rotor_thrusts(i).sum() == pytest.approx(expect, rel=1e-2)
        assert b.voltage_v < b.open_circuit_v()  # sag under load


def test_battery_sags_with_time_and_load() -> None:
    cfg = msgspec.structs.replace(SitlConfig(), battery=BatteryConfig(capacity_mah=100.0))
    rig = make_rig(cfg=cfg)
    v0 = rig.plant.batteries[0].open_circuit_v()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=6.0)
    b = rig.plant.batteries[0]
    assert b.soc < 0.9
    assert b.open_circuit_v() < v0 - 0.2
    assert b.f_max() < b.a_f * v0 + b.b_f - 1.0


def test_arming_checks_and_offboard_needs_setpoints() -> None:
    rig = make_rig()
    ap = rig.autopilots[0]
    assert ap.arm() == MavResult.TEMPORARILY_REJECTED  # no estimate yet (PX4's code for a refused arm)
    rig.sim.run(0.05)
    assert ap.set_mode(MainMode.OFFBOARD) == MavResult.ACCEPTED  # disarmed: PX4 accepts any mode ...
    assert ap.arm() == MavResult.TEMPORARILY_REJECTED  # ... but does not arm without its setpoints
    assert ap.set_mode(MainMode.AUTO, SubMode.LOITER) == MavResult.ACCEPTED
    assert ap.arm() == MavResult.ACCEPTED and ap.armed
    assert ap.set_mode(MainMode.OFFBOARD) == MavResult.TEMPORARILY_REJECTED  # armed: needs the stream
    assert ap.main_mode == MainMode.AUTO and ap.sub_mode == SubMode.LOITER
    ap.offboard_attitude([1.0, 0, 0, 0], 0.1)
    assert ap.set_mode(MainMode.OFFBOARD) == MavResult.ACCEPTED
    assert ap.custom_mode() == 6 << 16
    assert ap.disarm() == MavResult.ACCEPTED  # on the ground
    # a tilted vehicle does not arm
    rig2 = make_rig()
    q = euler_zyx_to_quat(math.radians(80), 0, 0)
    rig2.plant.set_fpr_state(np.r_[0, 0, 3.0, 1, 0, 0, 0, np.full(3, 0.8)], quad_quats=np.tile(q, (3, 1)))
    rig2.sim.run(0.02)
    assert rig2.autopilots[0].arm() == MavResult.TEMPORARILY_REJECTED
    assert any("tilted" in t for _, t in rig2.autopilots[0].status_texts)


def test_disarm_in_air_is_denied_unless_forced() -> None:
    rig = make_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=5.0)
    ap = rig.autopilots[1]
    assert not ap.landed
    assert ap.disarm() == MavResult.TEMPORARILY_REJECTED and ap.armed  # PX4: "Disarming denied: not landed"
    assert ap.disarm(force=True) == MavResult.ACCEPTED and not ap.armed


def test_offboard_loss_failsafe_lands_then_disarms() -> None:
    """COM_OF_LOSS_T after the last setpoint: LAND at MPC_LAND_SPEED, disarmed once landed."""
    rig = make_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=5.0)  # then the stream stops
    aps = rig.autopilots
    t_stop = rig.sim.time_s
    rig.sim.run(rig.cfg.autopilot.offboard_loss_timeout_s - 0.1)
    assert all(a.main_mode == MainMode.OFFBOARD for a in aps)
    rig.sim.run(0.2)
    assert all(a.main_mode == MainMode.AUTO and a.sub_mode == SubMode.LAND and a.failsafe for a in aps)
    assert any("offboard" in t for _, t in aps[0].status_texts)
    # the platform at ~1.4 m: the descent at MPC_LAND_SPEED (three position controllers
    # on one coupled robot: measured 11-12 s at 0.5 m/s), the land detector
    # (LNDMC_TRIG_TIME) and COM_DISARM_LAND, with margin
    budget = 1.4 / rig.cfg.autopilot.land_speed_mps + 12.0
    rig.sim.run(budget, until=lambda _: not any(a.armed for a in aps))
    assert not any(a.armed for a in aps)
    assert rig.plant.state().q[2] < 1.0  # came down
    assert rig.sim.time_s - t_stop < rig.cfg.autopilot.offboard_loss_timeout_s + budget


def test_a_dead_autopilot_stops_its_rotors_and_the_world_goes_on() -> None:
    """HIL-style bad input: an autopilot that fails mid-flight (exception, e.g. a
    link timeout) or answers garbage; its quadrotor's rotors stop, no hang."""
    rig = make_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=4.0)
    ap = rig.autopilots[2]

    def dead(*_):
        raise TimeoutError("no HIL_ACTUATOR_CONTROLS within 1 s")

    ap.handle_sensors = dead  # type: ignore[method-assign]
    rig.autopilots[1].handle_sensors = lambda *_: "garbage"  # type: ignore[method-assign]
    rig.sim.run(0.5)
    assert rig.sim.disconnected == {2}
    assert rig.sim.bad_outputs > 0
    assert rig.plant.rotor_thrusts(2).sum() < 0.5  # motor lag 30 ms: spun down
    assert rig.plant.rotor_thrusts(1).sum() < 0.5
    assert rig.plant.rotor_thrusts(0).sum() > 5.0


def test_auto_land_after_offboard_starts_from_the_hover_thrust_it_flew() -> None:
    """The offboard-loss AUTO.LAND takes over at the thrust the quadrotor hovered at in
    OFFBOARD (learned while it flew), not at ``MPC_THR_HOVER`` 0.5: before, the robot first
    climbed (+5.5 cm in the first 0.3 s here; ~0.2 m and 17-26° tilt in the real-time kill)."""
    rig = make_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=5.0)  # then the stream stops
    aps = rig.autopilots
    assert all(abs(a.thrust_u - 0.5) > 0.1 for a in aps)  # the robot's hover share (0.30-0.31) is not PX4's default
    z0 = rig.plant.state().q[2]
    rig.sim.run(rig.cfg.autopilot.offboard_loss_timeout_s + 0.02)
    assert all(a.main_mode == MainMode.AUTO and a.sub_mode == SubMode.LAND for a in aps)
    rig.sim.run(0.3)
    assert rig.plant.state().q[2] < z0  # it descends at once (measured -8.7 cm)
