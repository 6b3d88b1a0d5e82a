"""HITL over serial: three Pixhawks played on pseudo-terminals. No lockstep (the
Pixhawk's own clock), the simulator as MAVLink gateway between each Pixhawk's USB
port and the agent's UDP port 14540 + i, and a Pixhawk that goes silent or away."""

from __future__ import annotations

import os
import pty
import select
import socket

import msgspec
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from onboard.model import load_robot
from sitl.config import MavlinkConfig, load_sitl_config
from sitl.hil.config import HilConfig
from sitl.hil.factory import close_clients, make_clients
from sitl.lockstep import Simulation
from sitl.plant.plant import Plant
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML


def _read(fd: int, wait: float = 0.5) -> bytes:
    out = b""
    while select.select([fd], [], [], wait)[0]:
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        out += chunk
        wait = 0.05
    return out


@pytest.fixture
def hitl():
    base = 23000 + (os.getpid() * 13) % 20000
    params = load_robot(ROBOT_YAML)
    cfg = load_sitl_config(SITL_YAML)
    cfg = msgspec.structs.replace(cfg, mavlink=MavlinkConfig(remote_port_base=base, local_port_base=base + 10))
    ptys = [pty.openpty() for _ in range(3)]
    for m, _ in ptys:
        os.set_blocking(m, False)
    agents = []
    for i in range(3):
        a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        a.bind(("127.0.0.1", base + i))
        a.settimeout(2.0)
        agents.append(a)
    spec = "px4-hil:" + ",".join(os.ttyname(s) for _, s in ptys)
    clients = make_clients(spec, params, cfg, HilConfig(answer_timeout_s=0.3))
    plant = Plant(params, cfg)
    plant.reset_flat(45.0)
    sim = Simulation(plant, clients, cfg.autopilot.rate_hz)
    yield sim, clients, ptys, agents, base
    close_clients(clients)
    for a in agents:
        a.close()
    for m, s in ptys:
        for fd in (m, s):
            try:
                os.close(fd)
            except OSError:
                pass


def test_hitl_pixhawks_fly_and_agents_reach_them(hitl) -> None:
    sim, clients, ptys, agents, base = hitl
    px = [mav.MAVLink(None, srcSystem=1 + i, srcComponent=1) for i in range(3)]
    for i, (m, _) in enumerate(ptys):  # each Pixhawk: heartbeat, telemetry, motor outputs (no lockstep flag)
        os.write(m, px[i].heartbeat_encode(mav.MAV_TYPE_QUADROTOR, 12, 129, 0, 4).pack(px[i])
                 + px[i].attitude_encode(1000, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0).pack(px[i])
                 + px[i].hil_actuator_controls_encode(1000, [0.3, 0.3, 0.3, 0.3] + [0.0] * 12, 129, 0).pack(px[i]))
    sim.step()
    for i, c in enumerate(clients):
        assert c.lockstep is False and c.armed and np.allclose(c.controls, 0.3)
        assert np.allclose(sim.plant._u[i], 0.3)
    rx = mav.MAVLink(None)
    for i, a in enumerate(agents):  # telemetry reached the agent's port 14540 + i
        got = []
        while len(got) < 2:
            data, _ = a.recvfrom(65536)
            got += [m.get_type() for m in rx.parse_buffer(data) or []]
        assert got == ["HEARTBEAT", "ATTITUDE"]
        cmd = rx.command_long_encode(1 + i, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(rx)
        a.sendto(cmd, ("127.0.0.1", base + 10 + i))  # the agent commands its Pixhawk
    sim.step()
    parser = mav.MAVLink(None)
    for i, (m, _) in enumerate(ptys):
        msgs = [x.get_type() for x in parser.parse_buffer(_read(m)) or []]
        assert msgs.count("HIL_SENSOR") == 2 and "HIL_GPS" in msgs and "HIL_STATE_QUATERNION" in msgs
        assert "COMMAND_LONG" in msgs  # forwarded from UDP to the USB port


def test_silent_pixhawk_times_out_and_unplugged_pixhawk_is_dropped(hitl, caplog) -> None:
    sim, clients, ptys, agents, base = hitl
    caplog.set_level("WARNING", logger="sitl.lockstep")
    px = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    for m, _ in ptys:
        os.write(m, px.hil_actuator_controls_encode(1000, [0.3] * 16, 129, 0).pack(px))
    sim.step()
    os.close(ptys[0][0])  # Pixhawk 0 unplugged (pty master closed: EIO)

    def silent_but_reading(s: Simulation) -> bool:  # Pixhawks 1, 2 read their USB port but stop answering
        for m, _ in ptys[1:]:
            try:
                while os.read(m, 65536):
                    pass
            except (BlockingIOError, OSError):
                pass
        return len(s.disconnected) == 3

    sim.run(30.0, until=silent_but_reading)  # 1 and 2: answer_timeout_s
    assert sim.disconnected == {0, 1, 2} and sim.time_s < 30.0
    assert np.all(sim.plant._u == 0.0)
    why = {r.args[0]: str(r.args[2]) for r in caplog.records if "disconnected" in r.getMessage()}
    assert why[0].startswith("serial /dev/") and "device" in why[0]  # closed / gone
    assert "no HIL_ACTUATOR_CONTROLS for 0.3 s" in why[1] and "no HIL_ACTUATOR_CONTROLS for 0.3 s" in why[2]
