"""End to end over MAVLink: the shipped agents, each with its own link layer
(``onboard.link.MavLink``, with its NED/FRD conversion), drive the built-in
autopilots (with theirs) over real UDP on 127.0.0.1 in lockstep, and fly the
FPR. If the two conversions disagreed anywhere (attitude, velocity, thrust),
this would crash."""

from __future__ import annotations

import msgspec

from onboard.control import load_gains
from onboard.link.mavlink_link import LinkConfig, MavLink
from sitl.autopilot.autopilot import MainMode
from sitl.config import MavlinkConfig, load_sitl_config
from sitl.loopback import BusHub
from sitl.scenarios.fly import Operator, fly, lockstep_agents
from sitl.scenarios.runner import Scenario, scenario_reference
from tests.sitl.conftest import ROOT, SITL_YAML
from tests.sitl.helpers import free_port_block, make_rig


def test_c_controller_flies_through_onboard_link_and_udp() -> None:
    cfg = msgspec.structs.replace(
        load_sitl_config(SITL_YAML),
        mavlink=MavlinkConfig(remote_port_base=free_port_block(3), local_port_base=free_port_block(3)),
    )
    rig = make_rig(mavlink=True, cfg=cfg)
    links = [MavLink(LinkConfig(url=f"udp://127.0.0.1:{e.remote[1]}", sysid=e.ap.sysid)) for e in rig.endpoints]
    gains = load_gains(ROOT / "config" / "gains.yaml")
    hub = BusHub(rig.params.n, lambda: rig.sim.time_s)
    try:
        agents = lockstep_agents(rig.sim, rig.autopilots, rig.params, gains, hub, rate_hz=50.0, autopilot_ports=links)
        sc = msgspec.convert({"name": "link", "controller": "C", "duration_s": 12.0, "climb_m": 0.75,
                              "climb_time_s": 3.0, "criteria": {"after_s": 8.0}}, Scenario)
        res = fly(rig.sim, agents, Operator(hub, scenario_reference(sc, rig.model, gains, 50.0)), 12.0)
        assert res.armed_ok
        assert all(a.main_mode == MainMode.OFFBOARD and a.armed for a in rig.autopilots)
        assert all(e.stats.setpoints > 100 for e in rig.endpoints)
        err = res.rmse(8.0)
        assert err["roll_deg"] < 4.1 and err["pitch_deg"] < 2.9 and err["mean_theta_deg"] < 2.8, err
        assert rig.plant.state().q[2] > 1.2  # climbed 0.75 m from 0.77 m and stayed up
        assert all(lk.state.battery_v > 10 for lk in links)
    finally:
        for lk in links:
            lk.close()
        rig.close()
