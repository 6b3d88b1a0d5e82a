"""The conformance fixture: every case runs against ``px4`` (real PX4 SITL through the HIL
bridge, ``sitl/hil``) and ``builtin`` (our autopilot in process with its MAVLink endpoint over
real UDP), each flying the single-quadrotor plant. One vehicle per target is kept for the
session and put back on the ground, disarmed, in Hold, with its parameters restored, before
every case. PX4 cases skip (saying why) only when no PX4 build exists.
"""

from __future__ import annotations

import contextlib
import os
import time

import msgspec
import pytest
from pymavlink.dialects.v20 import common as mav

from onboard.model import load_robot
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.mavlink_endpoint import MavlinkEndpoint
from sitl.config import MavlinkConfig, load_sitl_config
from sitl.lockstep import Simulation
from sitl.plant.single_quad import SingleQuadPlant
from tests.conformance.harness import Vehicle
from tests.ports import port_free, random_base
from tests.sitl.conftest import ROBOT_YAML, SITL_YAML
from tests.sitl.helpers import free_port_block

TARGETS = ("builtin", "px4")
_cache: dict[str, tuple[Vehicle, contextlib.ExitStack]] = {}
_timing: dict[str, float] = {}


def _builtin(stack: contextlib.ExitStack) -> Vehicle:
    robot = load_robot(ROBOT_YAML)
    cfg = load_sitl_config(SITL_YAML)
    cfg = msgspec.structs.replace(cfg, mavlink=MavlinkConfig(remote_port_base=free_port_block(1),
                                                             local_port_base=free_port_block(1)))
    plant = SingleQuadPlant(robot, cfg)
    ap = Autopilot(0, robot, cfg)
    ep = MavlinkEndpoint(ap)
    stack.callback(ep.close)
    sim = Simulation(plant, [ap], cfg.autopilot.rate_hz)
    sim.every(1.0 / cfg.autopilot.rate_hz, lambda s: ep.poll(s.plant.time_usec))
    v = Vehicle("builtin", sim, plant, cfg.mavlink.remote_port_base, cfg.mavlink.local_port_base)
    v.autopilot = ap  # type: ignore[attr-defined]
    v.endpoint = ep  # type: ignore[attr-defined]
    return v


def _px4_ports() -> tuple[int, int, int]:
    for _ in range(50):
        b = random_base(4, step=4)
        c = random_base(8, step=8)
        if port_free(b) and all(port_free(c + i) for i in range(8)):
            return b, c, c + 4
    raise RuntimeError("no free ports for PX4")


def _px4(stack: contextlib.ExitStack) -> Vehicle:
    from sitl.hil.px4_sitl import Px4Build, Px4Error, default_build_spec
    from tests.px4.rig import single_quad_px4

    spec = default_build_spec()
    if spec is None:
        pytest.skip("no PX4 SITL build: set FPR_PX4=DIR|TAR.GZ or provide ../shared/px4/px4_sitl.tar.gz")
    try:
        build = stack.enter_context(Px4Build.resolve(spec))
    except Px4Error as exc:
        pytest.fail(f"the PX4 build exists but is unusable: {exc}")
    ports = _px4_ports()
    rig = stack.enter_context(single_quad_px4(build, ports))
    v = Vehicle("px4", rig.sim, rig.plant, ports[2], ports[1])
    v.rig = rig  # type: ignore[attr-defined]
    return v


def _get(kind: str) -> Vehicle:
    got = _cache.get(kind)
    if got is not None and not got[0].dead:
        return got[0]
    if got is not None:
        _drop(kind)
    stack = contextlib.ExitStack()
    try:
        v = (_px4 if kind == "px4" else _builtin)(stack)
    except BaseException:
        stack.close()
        raise
    stack.callback(v.close)
    _cache[kind] = (v, stack)
    return v


def _drop(kind: str) -> None:
    v, stack = _cache.pop(kind)
    v.close()
    stack.close()


def reset(v: Vehicle) -> None:
    """Back on the ground, disarmed, Hold, default parameters, default stream rates."""
    v.stop_streams()
    v.attach()
    if v.armed():
        if v.height() > 0.15:
            v.command(mav.MAV_CMD_NAV_LAND)
            v.wait_until(lambda: not v.armed(), 30.0)
        if v.armed():
            v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    for name, (value, integer) in list(getattr(v, "changed", {}).items()):
        v.set_param(name, value, integer)
    v.changed = {}  # type: ignore[attr-defined]
    v.wait_until(lambda: v.height() < 0.1, 10.0)
    v.set_mode(4, 3)
    v.clear()


@pytest.fixture(params=TARGETS)
def vehicle(request):
    """The autopilot under test, reset; ``vehicle.kind`` is "px4" or "builtin"."""
    kind = request.param
    t0 = time.monotonic()
    v = _get(kind)
    reset(v)
    yield v
    _timing[kind] = _timing.get(kind, 0.0) + time.monotonic() - t0


@pytest.fixture(scope="package", autouse=True)
def _vehicles_stopped_after_this_package():
    """The cached vehicles (a real PX4 SITL, ~0.2 core) stop once this package's tests are done,
    not at the end of the session: they loaded the machine under the later real-time tests."""
    yield
    for kind in list(_cache):
        _drop(kind)


def pytest_sessionfinish(session, exitstatus):
    for kind in list(_cache):
        _drop(kind)
    if _timing and os.environ.get("FPR_CONFORMANCE_TIMES"):
        with open(os.environ["FPR_CONFORMANCE_TIMES"], "a") as f:
            for k, s in _timing.items():
                f.write(f"{k} {s:.1f}\n")


def set_param(v: Vehicle, name: str, value: float, integer: bool) -> None:
    """Set a parameter for this case (restored by the next reset)."""
    changed = getattr(v, "changed", None)
    if changed is None:
        changed = v.changed = {}  # type: ignore[attr-defined]
    if name not in changed:
        old = v.get_param(name)
        assert old is not None, f"{v.kind}: no parameter {name}"
        changed[name] = (old, integer)
    got = v.set_param(name, value, integer)
    assert got == pytest.approx(value), f"{v.kind}: {name} = {got}, wanted {value}"


def wait_armable(v: Vehicle, sim_s: float = 60.0) -> None:
    r = v.wait(lambda m: m.get_type() == "SYS_STATUS"
               and m.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK, sim_s)
    assert r is not None, f"{v.kind}: never ready to arm (no pre-arm bit in SYS_STATUS)"
