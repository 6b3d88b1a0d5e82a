"""The calibration flight (thesis App. C) in SITL, over the real interface.

One quadrotor (the single-quadrotor MuJoCo plant with the simulator's battery)
hovers on the PD hold without integral term, commanded through the agent's
own MAVLink link over UDP on 127.0.0.1 to the built-in PX4-like autopilot in
OFFBOARD (SET_ATTITUDE_TARGET thrust), in lockstep; the calibration on the
resulting log must recover the simulator's true a_f, b_f within 3 %.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from onboard.model import load_robot
from sitl.autopilot.autopilot import MainMode, SubMode
from sitl.config import load_sitl_config
from sitl.plant.single_quad import SingleQuadPlant, build_single_quad_mjcf
from tools.battery_calibration import calibrate, read_log
from tools.battery_calibration.calibrate import CalibrationOptions
from tools.battery_calibration.cli import main
from tools.battery_calibration.flight import FlightProfile
from tools.battery_calibration.mavlink_vehicle import FlightAborted, fly_over_mavlink
from tools.battery_calibration.sitl_flight import SitlQuad, fly_sitl, free_port_pair

ROOT = Path(__file__).resolve().parents[2]
ROBOT = ROOT / "config" / "robot.yaml"
SITL = ROOT / "config" / "sitl.yaml"
# True battery law differing from the controller's prior (Table C.1 quadrotor 1:
# 8.02, -61.66), so the result cannot be an echo of it; a 1 Ah pack so that 90 s
# of hover sag ~0.5 V (config/sitl.yaml's 4 Ah pack sags 0.16 V in 120 s).
TRUE_A_F, TRUE_B_F = 7.6, -55.0


def _cfg(capacity_mah: float = 1000.0):
    c = load_sitl_config(SITL)
    return msgspec.structs.replace(c, battery=msgspec.structs.replace(
        c.battery, a_f=[TRUE_A_F, 8.22, 8.15], b_f=[TRUE_B_F, -64.01, -62.28], capacity_mah=capacity_mah))


@pytest.fixture(scope="module")
def params():
    return load_robot(ROBOT)


@pytest.fixture(scope="module")
def flight(params):
    return fly_sitl(params, _cfg(), profile=FlightProfile(hover_s=90.0, land_s=6.0), port_base=free_port_pair())


def test_single_quad_plant_is_the_robots_quadrotor(params):
    pl = SingleQuadPlant(params, _cfg(), index=0)
    assert pl.n == 1 and pl.mass == pytest.approx(params.m_b[0])
    assert float(pl.model.body_mass.sum()) == pytest.approx(params.m_b[0])
    assert (pl.true_a_f, pl.true_b_f) == (TRUE_A_F, TRUE_B_F)
    pl.step(200)  # resting on the ground: the accelerometer reads +g on body z
    acc = pl.hil_sensor(0).acc_m_s2
    assert acc[2] == pytest.approx(params.g, abs=0.3) and abs(acc[0]) < 0.3
    assert pl.state().q[2] == pytest.approx(0.032, abs=0.005)
    with pytest.raises(ValueError, match="index 3"):
        build_single_quad_mjcf(params, index=3)


def test_sitl_flight_recovers_true_af_bf_within_3_percent(flight):
    hl = flight.log
    assert (flight.true_a_f, flight.true_b_f) == (TRUE_A_F, TRUE_B_F)
    assert flight.setpoints > 9000          # every setpoint went through MAVLink/UDP
    assert not flight.final_armed           # landed and disarmed
    hover = (hl.t > 10.0) & (hl.t < 95.0)
    assert np.all(hl.z[hover] > 0.8)        # it really hovered (PD, sagging with the battery)
    # no integral term: the hold sags as the battery does (the thesis' reason to calibrate)
    assert np.mean(hl.z[(hl.t > 10) & (hl.t < 20)]) - np.mean(hl.z[(hl.t > 85) & (hl.t < 95)]) > 0.05
    assert hl.voltage[hover].max() - hl.voltage[hover].min() > 0.4
    for method in ("velocity", "acceleration"):
        res = calibrate(hl, options=CalibrationOptions(method=method))
        assert res.a_f == pytest.approx(TRUE_A_F, rel=0.03), res.summary()
        assert res.b_f == pytest.approx(TRUE_B_F, rel=0.03), res.summary()
        assert res.fit.r2 > 0.99
        assert res.used_s > 80.0


def test_cli_flies_sitl_and_calibrates(tmp_path, capsys):
    out = tmp_path / "hover.npz"
    agent = tmp_path / "uav1.yaml"
    agent.write_text((ROOT / "config" / "agents" / "uav1.yaml").read_text())
    before = agent.read_text()
    rc = main(["fly", "--sitl", "--robot", str(ROBOT), "--sitl-config", str(SITL), "--hover", "40",
               "--sitl-capacity-mah", "600", "--sitl-truth", "8.3", "-65", "--out", str(out),
               "--calibrate", "--config", str(agent), "--dry-run"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "simulator truth: a_f = 8.3000 N/V, b_f = -65.0000 N" in text
    assert "dry run: would change" in text and agent.read_text() == before
    res = calibrate(read_log(out))            # the written log calibrates on its own
    assert res.a_f == pytest.approx(8.3, rel=0.03) and res.b_f == pytest.approx(-65.0, rel=0.03)


def test_refuses_when_px4_scales_thrust_with_battery(params):
    with SitlQuad(params, _cfg(), port_base=free_port_pair()) as q:
        q.autopilot.params.set("MC_BAT_SCALE_EN", 1)
        with pytest.raises(FlightAborted, match="MC_BAT_SCALE_EN=1"):
            fly_over_mavlink(q.vehicle, q.mass)
        assert not q.autopilot.armed


def test_aborts_and_lands_when_pushed_out_of_the_box(params):
    with SitlQuad(params, _cfg(), port_base=free_port_pair()) as q:
        q.sim.every(0.1, lambda s: q.plant.apply_external_wrench("quad0", [4.0, 0.0, 0.0])
                    if s.time_s > 12.0 else None)
        with pytest.raises(FlightAborted, match=r"left the 1.5 m box.*AUTO.LAND"):
            fly_over_mavlink(q.vehicle, q.mass, FlightProfile(hover_s=30.0))
        q.sim.run(0.2)  # the autopilot handles the land command
        assert q.autopilot.main_mode == MainMode.AUTO and q.autopilot.sub_mode == SubMode.LAND
        assert q.autopilot.armed  # in the air, landing: thrust was never cut


def test_stops_commanding_when_the_pilot_takes_over(params):
    """The pilot switches to Hold (PX4 refuses POSCTL without an RC link, as this SITL has none)."""
    with SitlQuad(params, _cfg(), port_base=free_port_pair()) as q:
        q.sim.every(0.1, lambda s: q.autopilot.set_mode(int(MainMode.AUTO), int(SubMode.LOITER))
                    if s.time_s > 10.0 else None)
        with pytest.raises(FlightAborted, match="left OFFBOARD.*pilot has control; nothing commanded"):
            fly_over_mavlink(q.vehicle, q.mass, FlightProfile(hover_s=30.0))
        assert (q.autopilot.main_mode, q.autopilot.sub_mode) == (MainMode.AUTO, SubMode.LOITER)


def test_robot_flight_needs_confirmation_and_an_autopilot(capsys):
    port = free_port_pair()
    rc = main(["fly", "--url", f"udp://127.0.0.1:{port}", "--mass", "1.0"])
    assert rc == 2 and "--confirm-flight" in capsys.readouterr().err
    rc = main(["fly", "--url", f"udp://127.0.0.1:{port}", "--confirm-flight"])
    assert rc == 2 and "--mass" in capsys.readouterr().err
    # nobody at the other end (a real UDP socket, wall clock): one-line refusal
    rc = main(["fly", "--url", f"udp://127.0.0.1:{port}", "--mass", "1.0", "--confirm-flight",
               "--connect-timeout", "0.5"])
    err = capsys.readouterr().err
    assert rc == 2 and "autopilot not ready after 0.5 s: no heartbeat" in err and err.count("\n") == 1


def test_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["fly"])
    assert "one of the arguments --sitl --url is required" in capsys.readouterr().err
    for argv, msg in ((["fly", "--sitl", "--hover", "-1"], "--hover = -1.0: must be > 0"),
                      (["fly", "--sitl", "--out", "x.txt"], "--out x.txt: must end in .npz or .csv"),
                      (["fly", "--sitl", "--robot", str(ROBOT), "--sitl-config", str(SITL), "--sitl-truth", "1", "-100"],
                       "f_max <= 0"),
                      (["fly", "--url", "bogus://x", "--mass", "1", "--confirm-flight"], "bogus://x")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, (argv, err)


def test_robot_code_path_wall_clock_against_realtime_sitl(params):
    """The robot's variant (WallClock, no lockstep) against the simulator paced to real time."""
    import threading

    from sitl.lockstep import run_realtime
    from tools.battery_calibration.mavlink_vehicle import MavlinkVehicle, WallClock

    with SitlQuad(params, _cfg(), port_base=free_port_pair()) as q:
        done = threading.Event()
        th = threading.Thread(target=run_realtime, args=(q.sim, 60.0, done.is_set), daemon=True)
        th.start()
        try:
            v = MavlinkVehicle(q.link, WallClock())
            hl = fly_over_mavlink(v, q.mass, FlightProfile(idle_s=1.0, takeoff_s=2.0, hover_s=4.0, land_s=4.0,
                                                           altitude=1.0))
        finally:
            done.set()
            th.join(5.0)
        assert hl.duration == pytest.approx(12.0, abs=0.5)
        assert np.max(hl.z) > 0.7 and hl.z[-1] < 0.2
        assert not q.autopilot.armed and q.endpoint.stats.setpoints > 800
