"""The built-in autopilot flies the FPR through PX4's simulator MAVLink API
(HIL_SENSOR / HIL_STATE_QUATERNION over TCP, HIL_ACTUATOR_CONTROLS back, lockstep):
the path a real PX4 SITL instance uses."""

from __future__ import annotations

import numpy as np

from sitl.scenarios.hover import fly_hover


def test_hover_through_the_wire(hil_rig) -> None:
    rig = hil_rig()
    res = fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=8.0)
    assert res.armed_ok
    err = res.rmse(t0=5.0)
    # thesis Table 4.2 (C-controller, real flight): roll 4.1°, pitch 2.9°, mean leg angle 2.8°
    assert err["roll_deg"] < 4.1 and err["pitch_deg"] < 2.9 and err["mean_theta_deg"] < 2.8
    z = rig.plant.state().q[2]
    assert abs(z - res.target_z) < 0.1
    assert not rig.sim.disconnected
    steps = int(round(8.0 / 0.004))
    for c in rig.clients:
        assert c.lockstep is True  # PX4's flags bit 0 seen
        assert c.answers == steps  # one answer per HIL_SENSOR
        assert c.armed


def test_disconnect_mid_flight_stops_only_that_quadrotor(hil_rig) -> None:
    rig = hil_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=3.0)
    before = [c.answers for c in rig.clients]
    rig.sides[1].disconnect()  # PX4 instance 1 dies mid-flight
    rig.sim.run(0.5)
    assert rig.sim.disconnected == {1}
    assert np.max(rig.plant.rotor_thrusts(1)) < 0.05  # its rotors stopped (motor lag 30 ms)
    for i in (0, 2):  # the others are still in the loop and flying their rotors
        assert rig.clients[i].answers == before[i] + int(round(0.5 / 0.004))
        assert np.min(rig.plant.rotor_thrusts(i)) > 0.1
