"""The PX4 parameter file for each quadrotor."""

from __future__ import annotations

from sitl.airframe import quad_rotor_layout
from sitl.hil.params import main, px4_params
from onboard.model import load_robot
from sitl.config import load_sitl_config
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML


def test_params_match_the_plant_and_the_agents() -> None:
    robot, cfg = load_robot(ROBOT_YAML), load_sitl_config(SITL_YAML)
    p = px4_params(robot, cfg, 2)
    assert p["MAV_SYS_ID"] == 3 and p["MC_BAT_SCALE_EN"] == 0 and p["COM_OBL_RC_ACT"] == 4
    assert p["COM_OF_LOSS_T"] == cfg.autopilot.offboard_loss_timeout_s
    pos, spin = quad_rotor_layout(robot.arm_length)
    for j in range(4):  # PX4 geometry (FRD) is the plant's rotor layout (FLU), same order
        assert abs(p[f"CA_ROTOR{j}_PX"] - pos[j, 0]) < 1e-4 and abs(p[f"CA_ROTOR{j}_PY"] + pos[j, 1]) < 1e-4
        assert (p[f"CA_ROTOR{j}_KM"] > 0) == (spin[j] < 0)  # KM > 0: CCW
        assert p[f"PWM_MAIN_FUNC{j + 1}"] == 101 + j
    h = px4_params(robot, cfg, 0, hitl=True, vision=True)
    assert h["SYS_HITL"] == 1 and h["SYS_AUTOSTART"] == 1001 and h["HIL_ACT_FUNC1"] == 101
    assert h["EKF2_EV_CTRL"] == 15 and "SIM_BAT_MIN_PCT" not in h and "SIM_BAT_ENABLE" not in h
    # SITL battery: the plant's via BATTERY_STATUS (PX4's simulator off), or PX4's held at 12.24 V
    assert p["SIM_BAT_ENABLE"] == 0 and p["SDLOG_BACKEND"] == 0
    q = px4_params(robot, cfg, 0, battery_from_sim=False)
    assert "SIM_BAT_ENABLE" not in q and q["SIM_BAT_DRAIN"] == 10 and q["SIM_BAT_MIN_PCT"] == 83
    c = cfg.battery
    assert abs(c.cells * (c.cell_empty_v + q["SIM_BAT_MIN_PCT"] / 100 * (c.cell_full_v - c.cell_empty_v)) - 12.24) < 0.01


def test_params_cli(capsys) -> None:
    assert main(["--robot", str(ROBOT_YAML), "--sitl", str(SITL_YAML), "--instance", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "2\t1\tMC_BAT_SCALE_EN\t0\t6" in lines
    assert main(["--robot", str(ROBOT_YAML), "--sitl", str(SITL_YAML), "--instance", "7"]) == 2
    assert "quadrotors 0..2" in capsys.readouterr().err


def test_hover_throttle_is_what_each_quadrotor_of_the_robot_hovers_at() -> None:
    """``MPC_THR_HOVER`` is the throttle each quadrotor of the robot holds it at (what a
    failsafe AUTO.LAND starts from on real PX4): flown, not PX4's 0.5. At 0.5 the real-PX4
    kill fault first climbed 0.2-0.4 m and tipped 61-79° in 2 of ~21 runs."""
    from sitl.scenarios.hover import fly_hover
    from tests.sitl.helpers import make_rig

    rig = make_rig()
    fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=5.0)
    for i, ap in enumerate(rig.autopilots):
        assert abs(px4_params(rig.model.params, rig.cfg, i)["MPC_THR_HOVER"] - ap.thrust_u) < 0.02
