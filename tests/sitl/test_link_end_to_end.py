"""End to end over MAVLink: the agents' own link layer (onboard.link, with its
NED/FRD conversion) drives the built-in autopilots (with theirs) over real UDP
on 127.0.0.1, and the decentralized C-controller flies the FPR. If the two
conversions disagreed anywhere (attitude, velocity, thrust), this would crash."""

from __future__ import annotations

import msgspec

from onboard.control import Mode, load_gains
from sitl.autopilot.autopilot import MainMode
from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint
from sitl.config import MavlinkConfig, load_sitl_config
from sitl.scenarios.decentralized import fly_decentralized
from sitl.scenarios.link_io import LinkIO
from tests.sitl.conftest import ROOT, SITL_YAML
from tests.sitl.helpers import free_port_block, make_rig


def test_c_controller_flies_through_onboard_link_and_udp() -> None:
    cfg = msgspec.structs.replace(
        load_sitl_config(SITL_YAML),
        mavlink=MavlinkConfig(remote_port_base=free_port_block(3), local_port_base=free_port_block(3)),
    )
    rig = make_rig(cfg=cfg)
    eps = [MavlinkEndpoint(a) for a in rig.autopilots]
    io = LinkIO(rig.sim, eps)
    try:
        res = fly_decentralized(
            rig.sim, rig.autopilots, rig.params, load_gains(ROOT / "config" / "gains.yaml"), mode=Mode.C,
            duration_s=12.0, io=io,
        )
        assert res.armed_ok
        assert all(a.main_mode == MainMode.OFFBOARD and a.armed for a in rig.autopilots)
        assert all(e.stats.setpoints > 100 for e in eps)
        err = res.rmse(8.0)
        assert err["roll_deg"] < 4.1 and err["pitch_deg"] < 2.9 and err["mean_theta_deg"] < 2.8, err
        assert rig.plant.state().q[2] > 1.2  # climbed 0.75 m from 0.77 m and stayed up
        assert all(lk.state.battery_v > 10 for lk in io.links)
    finally:
        io.close()
        for e in eps:
            e.close()
