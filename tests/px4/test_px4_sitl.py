"""The PX4 SITL launcher (sitl/hil/px4_sitl.py) against the real PX4 build.

Bad input and failures are one line and leave nothing running: a missing or
invalid build, a PX4 that never becomes ready (no simulator), one that
crashes, an instance number another PX4 holds.
"""

from __future__ import annotations

import os
import signal
import socket
import time

import pytest

from sitl.hil.px4_sitl import Px4Build, Px4Error, Px4Sitl
from tests.px4.conftest import px4_processes
from tests.px4.rig import single_quad_px4


def _one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert msg and "\n" not in msg, repr(msg)
    return msg


def test_missing_or_invalid_build_is_one_line(tmp_path, monkeypatch) -> None:
    with pytest.raises(Px4Error) as e:
        Px4Build.resolve(tmp_path / "nowhere")
    assert "no such file or directory" in _one_line(e.value) and "nowhere" in str(e.value)
    with pytest.raises(Px4Error) as e:
        Px4Build.resolve(tmp_path)
    assert "no bin/px4 and etc/" in _one_line(e.value)
    bad = tmp_path / "px4.tar.gz"
    bad.write_bytes(b"not a tarball")
    with pytest.raises(Px4Error) as e:
        Px4Build.resolve(bad)
    assert "cannot unpack" in _one_line(e.value)
    txt = tmp_path / "px4.txt"
    txt.write_text("x")
    with pytest.raises(Px4Error) as e:
        Px4Build.resolve(txt)
    assert "not a directory or a .tar.gz" in _one_line(e.value)
    monkeypatch.delenv("FPR_PX4", raising=False)
    with pytest.raises(Px4Error) as e:
        Px4Build.resolve(None)
    assert "FPR_PX4" in _one_line(e.value)
    (tmp_path / "b" / "bin").mkdir(parents=True)
    (tmp_path / "b" / "etc").mkdir()
    (tmp_path / "b" / "bin" / "px4").write_text("")
    with pytest.raises(Px4Error) as e:
        Px4Build.resolve(tmp_path / "b")
    assert "is not executable" in _one_line(e.value)
    assert not list(tmp_path.glob("fpr-px4-build-*"))


def test_build_layouts(px4_build, tmp_path, monkeypatch) -> None:
    """An unpacked px4_sitl/, its parent, a checkout's build/px4_sitl_default, $FPR_PX4."""
    assert Px4Build.resolve(px4_build.root).root == px4_build.root
    assert Px4Build.resolve(px4_build.root.parent).root == px4_build.root
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "px4_sitl_default").symlink_to(px4_build.root)
    assert (Px4Build.resolve(tmp_path).root / "bin" / "px4").is_file()
    monkeypatch.setenv("FPR_PX4", str(px4_build.root))
    assert Px4Build.resolve(None).root == px4_build.root
    assert px4_build.airframe("none_iris").name == "10016_none_iris"
    with pytest.raises(Px4Error, match="no airframe 'nonesuch'"):
        px4_build.airframe("nonesuch")


def test_bad_parameters_are_one_line(px4_build) -> None:
    with pytest.raises(Px4Error, match="parameter name 'bad name'"):
        Px4Sitl(px4_build, 1, params={"bad name": 1})
    with pytest.raises(Px4Error, match="not finite"):
        Px4Sitl(px4_build, 1, params={"COM_OF_LOSS_T": float("nan")})
    with pytest.raises(Px4Error, match="2 parameter sets for 3 instances"):
        Px4Sitl(px4_build, 3, params=[{}, {}])


def test_never_ready_without_simulator(px4_build, ports, no_px4_left) -> None:
    """Nobody listens on the TCP port: a one-line reason within the timeout, PX4 killed at once."""
    px4 = Px4Sitl(px4_build, 2, tcp_port_base=ports[0], mavlink_local_base=ports[1], mavlink_remote_base=ports[2])
    with px4:
        assert px4.alive() and len({x.px4_instance for x in px4.instances}) == 2
        t0 = time.monotonic()
        with pytest.raises(Px4Error) as e:
            px4.wait_ready(2.0)
        waited = time.monotonic() - t0
        pids = [x.pid for x in px4.instances]
    msg = _one_line(e.value)
    assert 2.0 <= waited < 4.0
    assert msg.startswith("PX4 SITL quadrotors 0, 1 not ready within 2 s")
    assert f"never connected to the simulator on tcp 127.0.0.1:{ports[0]}" in msg
    for pid in pids:
        assert not os.path.exists(f"/proc/{pid}")


def test_crash_is_detected_and_reported(px4_build, ports, no_px4_left) -> None:
    with single_quad_px4(px4_build, ports) as rig:
        inst = rig.px4.instances[0]
        assert inst.boot_to_ready_s is not None and inst.connected_at is not None
        assert not rig.px4.check()
        os.kill(inst.pid, signal.SIGKILL)
        rig.sim.run(0.2)  # the simulator sees the link close: that quadrotor's rotors stop
        assert rig.sim.disconnected == {0}
        assert not rig.px4.alive()
        with pytest.raises(Px4Error) as e:
            rig.px4.check()
        msg = _one_line(e.value)
        assert f"PX4 SITL quadrotor 0 (px4 -i {inst.px4_instance}, pid {inst.pid}) killed by SIGKILL: " in msg
        assert "Ready for takeoff" in msg or "INFO" in msg  # the tail of px4.log
        with pytest.raises(Px4Error):
            rig.px4.wait_ready(1.0)


def test_instance_numbers_do_not_collide(px4_build, ports, no_px4_left) -> None:
    tcp, local, remote = ports
    with Px4Sitl(px4_build, 1, tcp_port_base=tcp, mavlink_local_base=local, mavlink_remote_base=remote) as a:
        n = a.instances[0].px4_instance
        with pytest.raises(Px4Error) as e:
            Px4Sitl(px4_build, 1, first_instance=n, tcp_port_base=tcp + 1, mavlink_local_base=local + 1,
                    mavlink_remote_base=remote + 1).start()
        assert f"PX4 instance {n} is already running" in _one_line(e.value)
        with Px4Sitl(px4_build, 1, tcp_port_base=tcp + 1, mavlink_local_base=local + 1,
                     mavlink_remote_base=remote + 1) as b:
            assert b.instances[0].px4_instance != n and b.alive()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # someone holds the offboard port
        s.bind(("127.0.0.1", local + 2))
        with pytest.raises(Px4Error, match=f"udp 127.0.0.1:{local + 2} is in use"):
            Px4Sitl(px4_build, 1, tcp_port_base=tcp + 2, mavlink_local_base=local + 2,
                    mavlink_remote_base=remote + 2).start()
    assert not px4_processes(px4_build)


def test_px4_exits_cleanly_on_sigterm_while_the_simulator_link_is_open(px4_build, ports, no_px4_left) -> None:
    """Stopped first (its link still open): PX4 shuts down on SIGTERM, exit code 0, no SIGKILL needed."""
    with single_quad_px4(px4_build, ports) as rig:
        rig.sim.run(0.5)
        inst = rig.px4.instances[0]
        t0 = time.monotonic()
        rig.px4.stop()
        assert time.monotonic() - t0 < rig.px4.term_timeout_s
        assert inst.proc.returncode == 0
        assert rig.client.link._sock is not None  # the simulator's socket was still open meanwhile


def test_fleet_stops_px4_before_closing_the_simulator_sockets() -> None:
    """Px4Fleet.close: PX4 first (its sim_rcv threads spin at ~97 % CPU if the simulator closes TCP first)."""
    from sitl.hil.fleet import Px4Fleet

    order: list[str] = []

    class FakePx4:
        def stop(self) -> None:
            order.append("px4")

    class FakeClient:
        def __init__(self, i: int) -> None:
            self.i = i

        def close(self) -> None:
            order.append(f"client{self.i}")

    Px4Fleet(FakePx4(), [FakeClient(0), FakeClient(1)]).close()  # type: ignore[arg-type]
    assert order == ["px4", "client0", "client1"]
