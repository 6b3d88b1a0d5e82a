"""The plant + autopilot loop flies: hover of the 3-quadrotor FPR at θ = 45°."""

from __future__ import annotations

import numpy as np
import msgspec

from sitl.scenarios.hover import fly_hover
from tests.sitl.helpers import make_rig


def test_hover_at_45_degrees_through_the_autopilots() -> None:
    rig = make_rig()
    res = fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=10.0)
    assert res.armed_ok
    err = res.rmse(t0=6.0)
    # well below the thesis' decentralized real-flight results (Table 4.2)
    assert err["roll_deg"] < 2.0, err
    assert err["pitch_deg"] < 2.0, err
    assert err["mean_theta_deg"] < 1.5, err
    assert err["position_m"] < 0.05, err
    assert res.window(6.0)[:, 2].min() > res.target_z - 0.1  # it really left the ground


def test_lockstep_is_deterministic() -> None:
    runs = []
    for _ in range(2):
        rig = make_rig()
        res = fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=2.0)
        runs.append(np.asarray(res.rows))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_hover_with_spherical_joint_offset() -> None:
    """With d, β of Table B.1 (2.3.3) the offset is a disturbance the autopilot rejects (2.5.5)."""
    base = make_rig().cfg
    cfg = msgspec.structs.replace(base, physics=msgspec.structs.replace(base.physics, joint_offset=True))
    rig = make_rig(cfg=cfg)
    res = fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=8.0)
    err = res.rmse(t0=6.0)
    assert err["roll_deg"] < 3.0 and err["pitch_deg"] < 3.0 and err["mean_theta_deg"] < 3.0, err
    assert err["position_m"] < 0.15, err


def test_four_legged_robot_hovers() -> None:
    """Nothing in the simulator assumes n = 3 (thesis: any n >= 3)."""
    from sitl.config import BatteryConfig
    from tests.sitl.conftest import skewed_params

    params = skewed_params(4)
    base = make_rig().cfg
    cfg = msgspec.structs.replace(
        base, battery=BatteryConfig(a_f=[8.02, 8.22, 8.15, 8.1], b_f=[-61.66, -64.01, -62.28, -62.0])
    )
    rig = make_rig(cfg=cfg, params=params)
    res = fly_hover(rig.sim, rig.autopilots, rig.model, duration_s=9.0)
    assert res.armed_ok and len(rig.autopilots) == 4
    err = res.rmse(t0=6.0)
    assert err["roll_deg"] < 2.0 and err["pitch_deg"] < 2.0 and err["mean_theta_deg"] < 1.5, err
    assert err["position_m"] < 0.05, err
