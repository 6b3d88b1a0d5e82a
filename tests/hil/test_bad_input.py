"""Bad input: no PX4, a PX4 that never answers, lockstep lost, missing serial ports,
bad --autopilot values, a busy port. Each gives a one-line error; nothing hangs."""

from __future__ import annotations

import os
import socket

import pytest

from onboard.model import load_robot
from sitl.config import load_sitl_config
from sitl.hil.client import Px4Client
from sitl.hil.config import HilConfig
from sitl.hil.factory import make_clients, parse_autopilot
from sitl.hil.link import HilError, SerialLink, TcpServerLink
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML


def _one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert "\n" not in msg and msg
    return msg


def test_no_px4_connects_times_out() -> None:
    link = TcpServerLink("127.0.0.1", 0)
    try:
        c = Px4Client(0, link, HilConfig(connect_timeout_s=0.2))
        from sitl.plant.plant import Plant

        plant = Plant(load_robot(ROBOT_YAML), load_sitl_config(SITL_YAML))
        with pytest.raises(HilError) as ei:
            c.handle_sensors(plant.hil_sensor(0), plant.hil_state(0), plant.hil_battery(0))
        msg = _one_line(ei.value)
        assert "no PX4 connected" in msg and f"127.0.0.1:{link.port}" in msg and msg.startswith("autopilot 0: ") and "px4 -i 0" in msg
    finally:
        link.close()


def test_px4_that_never_answers_is_dropped_not_waited_for(hil_rig) -> None:
    rig = hil_rig(builtin=False, answer=False,
                  hil=HilConfig(connect_timeout_s=10.0, startup_timeout_s=0.3, answer_timeout_s=0.3))
    rig.sim.run(60.0, until=lambda s: len(s.disconnected) == 3)
    assert rig.sim.disconnected == {0, 1, 2}
    assert rig.sim.time_s < 60.0
    c = rig.clients[0]
    with pytest.raises(HilError) as ei:  # the same check, seen directly
        c.handle_sensors(rig.plant.hil_sensor(0), rig.plant.hil_state(0), rig.plant.hil_battery(0))
    assert "sent no HIL_ACTUATOR_CONTROLS within 0.3 s" in _one_line(ei.value)


def test_lockstep_lost(hil_rig) -> None:
    rig = hil_rig(builtin=False, answer_limit=20,
                  hil=HilConfig(connect_timeout_s=10.0, startup_timeout_s=10.0, answer_timeout_s=0.2))
    rig.sim.run(10.0, until=lambda s: len(s.disconnected) == 3)
    assert rig.sim.disconnected == {0, 1, 2}
    assert all(c.answers == 20 for c in rig.clients)
    assert rig.plant.time_usec == 21 * 4000  # stopped waiting at the 21st sample, then rotors off


def test_serial_port_that_does_not_exist() -> None:
    with pytest.raises(HilError) as ei:
        SerialLink("/dev/ttyFPR-does-not-exist")
    assert _one_line(ei.value) == "serial port /dev/ttyFPR-does-not-exist does not exist (is the Pixhawk plugged in?)"
    params, cfg = load_robot(ROBOT_YAML), load_sitl_config(SITL_YAML)
    spec = "px4-hil:/dev/ttyFPRx0,/dev/ttyFPRx1,/dev/ttyFPRx2"
    with pytest.raises(HilError, match="serial port /dev/ttyFPRx0 does not exist"):
        make_clients(spec, params, cfg)
    with pytest.raises(HilError, match="1 serial port"):
        make_clients("px4-hil:/dev/ttyFPRx0", params, cfg)
    with pytest.raises(HilError, match="baud"):
        make_clients("px4-hil:/dev/null@fast,/dev/null,/dev/null", params, cfg)


def test_serial_link_moves_bytes_through_a_pty() -> None:
    import os
    import pty

    master, slave = pty.openpty()
    try:
        link = SerialLink(os.ttyname(slave), 921600)
        link.send(b"\xfd hello")
        assert os.read(master, 100) == b"\xfd hello"
        os.write(master, b"px4")
        assert link.recv(1.0) == b"px4"
        link.close()
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("text", ["px5", "px4-hil:", "px4-hil: , ", "BUILTIN", ""])
def test_bad_autopilot_values(text: str) -> None:
    with pytest.raises(HilError) as ei:
        parse_autopilot(text)
    _one_line(ei.value)


def test_good_autopilot_values() -> None:
    assert parse_autopilot("builtin").builtin
    assert parse_autopilot("px4-sitl").kind == "px4-sitl"
    s = parse_autopilot("px4-hil:/dev/ttyACM0, /dev/ttyACM1,/dev/ttyACM2@57600")
    assert s.ports == ("/dev/ttyACM0", "/dev/ttyACM1", "/dev/ttyACM2@57600")


def test_busy_tcp_port() -> None:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        with pytest.raises(HilError, match="cannot listen for PX4 on tcp 127.0.0.1"):
            TcpServerLink("127.0.0.1", s.getsockname()[1])
    finally:
        s.close()


def test_px4_sitl_clients_listen_on_4560_plus_i() -> None:
    params, cfg = load_robot(ROBOT_YAML), load_sitl_config(SITL_YAML)
    base = 20000 + (os.getpid() % 20000)
    clients = make_clients("px4-sitl", params, cfg, HilConfig(tcp_port_base=base))
    try:
        assert [c.link.port for c in clients] == [base, base + 1, base + 2]
        for i in range(3):  # PX4 SITL instance i would connect here
            with socket.create_connection(("127.0.0.1", base + i), timeout=2.0):
                pass
    finally:
        for c in clients:
            c.close()

