"""The whole agent (state machine, link, bus) against the simulator's PX4-like
autopilots (sitl.autopilot over real UDP), in lockstep on the simulator clock.

The placeholder controller only commands the static hover share without
feedback, so the robot is not flown here (tests/sitl flies it with the real
controller); this pins the command/ack semantics against the autopilot that
the integration tests use: arm, OFFBOARD after the stream, land, touchdown,
disarm, kill."""

from __future__ import annotations

import math
import time

import pytest

from onboard.agent import Agent
from onboard.bus import keys
from onboard.bus.codec import Codec
from onboard.messages import Command, CommandAck
from onboard.bus.session import Bus, BusConfig
from onboard.configfile import convert
from onboard.runtime.config import AgentConfig
from onboard.runtime.control_law import HoverHoldControl
from onboard.runtime.sensing import PlaceholderEstimator
from onboard.runtime.loop import ManualClock
from onboard.auth import Signer
from tests.agent.harness import free_tcp_port, write_command_key

sitl_helpers = pytest.importorskip("tests.sitl.helpers")


def test_agents_command_the_sitl_autopilots_in_lockstep():
    rig = sitl_helpers.make_rig(mavlink=True)
    sim, mcfg = rig.sim, rig.cfg.mavlink
    robot = f"sitl{free_tcp_port()}"
    clock = ManualClock(sim.time_s)
    ports = [free_tcp_port() for _ in range(rig.params.n)]
    agents: list[Agent] = []
    gcs = None
    key_file, key = write_command_key()
    signer = Signer(key)
    try:
        for i in range(rig.params.n):
            cfg = convert(
                {
                    "agent": i, "gains_config": None, "rate_hz": 50.0, "command_key": str(key_file),
                    "link": {"url": f"udp://127.0.0.1:{mcfg.remote_port_base + i}", "sysid": mcfg.sysid_base + i},
                    "bus": {"robot": robot, "listen": [f"tcp/127.0.0.1:{ports[i]}"],
                            "connect": [f"tcp/127.0.0.1:{p}" for p in ports[:i]]},
                },
                AgentConfig, f"sitl-agent-{i}",
            )
            ctrl = HoverHoldControl(rig.model, i, 8.02, -61.66)
            agents.append(Agent(cfg, PlaceholderEstimator(i, math.radians(45)), ctrl, n_agents=rig.params.n, clock=clock))
        gcs = Bus(BusConfig(robot=robot, listen=[f"tcp/127.0.0.1:{free_tcp_port()}"], connect=[f"tcp/127.0.0.1:{ports[0]}"])).open()
        acks = gcs.inbox(keys.all_agents(robot, "ack"), CommandAck, restart_after_s=0.0)
        seen: list[CommandAck] = []
        time.sleep(0.5)  # let the sessions meet

        def step(pred, wall_timeout=20.0):
            end = time.monotonic() + wall_timeout
            while time.monotonic() < end:
                sim.run(0.02)
                clock.t = sim.time_s
                for a in agents:
                    a.tick(clock.t)
                seen.extend(r.msg for r in acks.drain())
                if pred():
                    return True
                time.sleep(0.001)  # zenoh delivers on its own threads
            return pred()

        def command(cid, action):
            gcs.session.put(keys.command(robot), Codec(Command).encode(signer.sign(Command(id=cid, action=action))))
            assert step(lambda: len([x for x in seen if x.id == cid]) == len(agents)), [x for x in seen if x.id == cid]
            return [x for x in seen if x.id == cid]

        assert step(lambda: all(a.state == "ready" for a in agents))
        assert all(a.link.state.autopilot == 12 for a in agents)  # MAV_AUTOPILOT_PX4
        assert all(ap.params.get("MC_BAT_SCALE_EN") is not None for ap in rig.autopilots)
        assert all(r.result == "accepted" and r.state == "armed" for r in command(1, "arm"))
        assert all(ap.armed for ap in rig.autopilots)
        res = command(2, "offboard")
        assert all(r.result == "accepted" and r.state == "offboard" for r in res), res
        assert all(ap.main_mode.name == "OFFBOARD" for ap in rig.autopilots)
        assert all(e.stats.setpoints > 20 for e in rig.endpoints)
        assert all(r.result == "accepted" and r.state == "landing" for r in command(3, "land"))
        # the placeholder does not fly (no feedback), so the touchdown and the disarm
        # that follows are flown by the scenarios with the real controller
        # (tests/sitl/test_scenarios.py); here: kill ends it from any state
        assert all(r.result == "accepted" and r.state == "disarmed" for r in command(4, "kill"))
        assert not any(ap.armed for ap in rig.autopilots)
        assert all(r.result == "accepted" for r in command(5, "arm"))
        assert all(r.result == "accepted" and r.state == "disarmed" for r in command(6, "kill"))
        assert not any(ap.armed for ap in rig.autopilots)
        assert all(sum(a.link.drops.values()) == a.link.drops["unhandled"] for a in agents)
    finally:
        for a in agents:
            a.close()
        if gcs is not None:
            gcs.close()
        rig.close()
