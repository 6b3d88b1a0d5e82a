"""The agent's MAVLink link on real PX4 SITL (the shared build, ``FPR_PX4``;
skips without it), in lockstep with the single-quadrotor plant, while a
stranger floods the link's UDP port with forged PX4 frames (sysid 1,
component 1: a HEARTBEAT saying OFFBOARD + armed, an ATTITUDE_QUATERNION
flipped 179°).

Real PX4's own data must pass every plausibility check (no false positive:
``invalid`` stays 0) and the link must talk only to PX4's endpoint: with
``autopilot_address`` none of its datagrams reach the stranger, PX4 flies the
setpoints (OFFBOARD, height held), the forged frames are dropped and counted.
Without it, the stranger flooding from the start makes two sources claim the
autopilot: the link talks to neither (PX4 is not armed, nothing is streamed)
until the flood stops, then locks onto PX4 and flies.

Signing is not tried here: this PX4 build (main of early 2026, 1.17.0-dev)
predates PX4's MAVLink signing support (no SETUP_SIGNING handling, no
MAV_SIGN_CFG); see tests/security/test_mavlink_attacks.py against the
PX4-like peer, and docs/security.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.link.mavlink_link import LinkConfig, MavLink
from tests.px4.conftest import no_px4_left, ports, px4_build  # noqa: F401 - fixtures
from tests.px4.rig import single_quad_px4

from .test_mavlink_attacks import Attacker, tilt_deg

PARAMS = ["MC_BAT_SCALE_EN", "COM_OF_LOSS_T", "MPC_LAND_SPEED"]


@pytest.mark.parametrize("configured", [False, True], ids=["first-heartbeat", "autopilot_address"])
def test_real_px4_flies_while_a_stranger_floods_the_link(px4_build, ports, no_px4_left, configured):  # noqa: F811
    with single_quad_px4(px4_build, ports) as rig:
        inst = rig.px4.instances[0]
        link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{inst.mavlink_remote_port}", sysid=1, params=PARAMS,
                                  autopilot_address=f"127.0.0.1:{inst.mavlink_local_port}" if configured else None))
        atk = Attacker(inst.mavlink_remote_port)
        worst = [0.0]
        stream = {"on": False, "flood": True}
        try:
            def tick(sim) -> None:
                t = sim.time_s
                st = link.poll(t)
                if stream["flood"]:
                    atk.forge()
                    atk.forge()
                if st.alive:  # what the agent's core may use
                    worst[0] = max(worst[0], tilt_deg(st.q_enu_flu))
                if stream["on"]:
                    z, vz = st.p_enu[2], st.v_enu[2]
                    m, g = rig.plant.mass, 9.80665
                    f = m * (g + 4.0 * (1.0 - z) - 3.0 * vz)
                    a_f, b_f = rig.cfg.battery.a_f[0], rig.cfg.battery.b_f[0]
                    link.send_attitude_target(t, (1.0, 0.0, 0.0, 0.0), float(np.clip(f / (a_f * st.battery_v + b_f),
                                                                                      0.05, 0.9)))

            rig.sim.every(0.02, tick)

            def run_until(cond, timeout_s: float) -> bool:
                end = rig.sim.time_s + timeout_s
                while not cond():
                    if rig.sim.time_s >= end:
                        return False
                    rig.sim.run(0.02)
                return True

            st = link.state
            if not configured:
                assert run_until(lambda: link.autopilot_ambiguous, 5.0), (dict(link.drops), link.take_events())
                rig.sim.run(4.0)
                assert link.autopilot_ambiguous and not st.detected and not rig.client.armed
                atk.drain()
                n_atk = atk.received
                rig.sim.run(1.0)
                atk.drain()
                assert atk.received == n_atk                       # the stranger gets nothing either
                stream["flood"] = False                            # it gives up: PX4 alone
                atk.drain()
                n_atk = atk.received
            assert run_until(lambda: link.autopilot_endpoint == ("127.0.0.1", inst.mavlink_local_port), 10.0), \
                (dict(link.drops), link.take_events())
            stream["flood"] = True                                 # the flood again, once locked
            assert run_until(lambda: st.alive and all(p in st.params for p in PARAMS) and st.battery_v > 0, 15.0), \
                (dict(link.drops), link.take_events())
            stream["on"] = True
            arm = link.arm(rig.sim.time_s)
            assert run_until(lambda: arm.done, 3.0) and arm.accepted, arm.describe()
            assert run_until(lambda: link.setpoint_stream_running(rig.sim.time_s), 2.0)
            off = link.set_offboard(rig.sim.time_s)
            assert run_until(lambda: off.done, 3.0) and off.accepted, off.describe()
            rig.sim.run(6.0)
            atk.drain()
            assert st.mode == "OFFBOARD" and st.armed                       # PX4 flew our setpoints
            assert abs(rig.plant.state().q[2] - 1.0) < 0.3                  # and held the height
            assert atk.received == (0 if configured else n_atk)             # none of ours went astray
            assert link.drops["foreign_source"] > 200                         # the flood: dropped, counted
            assert link.drops["invalid"] == 0, dict(link.invalid_by_type)    # real PX4: no false positive
            assert worst[0] < 30.0                                            # never the forged 179°
            assert all(math.isfinite(v) for v in (*st.omega_flu, *st.gyro_flu, st.battery_v))
        finally:
            stream["on"] = False
            atk.close()
            link.close()
