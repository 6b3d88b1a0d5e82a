"""Cost of the issue-17 checks on the agent's hot paths (per message, median).

    .venv/bin/python -m pytest tests/bench/test_bench_security.py --benchmark-enable

- ζ decode with the plausibility checks, and the inbox's per-sender seq
  streams (one feed = cap check + decode + streams + latest);
- an oversize payload (the 200k-element array that took 296 ms to decode) is
  refused by the size cap; the uncapped decode is timed beside it;
- one MAVLink ATTITUDE_QUATERNION through the link's parser and handler,
  unsigned and signed (SHA-256 verification), plus the signing of one
  setpoint;
- the agent core's checks of what the ground station sends (onboard.auth):
  one signed teleop / command verified (HMAC-SHA256 + replay guard), the
  core's whole acceptance of a new teleop (verify, fits n, the envelope's
  fast path) and of the same latest teleop seen again on the next tick, a
  teleop clamped to the envelope, and the ground station's signing.

No timing is asserted (shared machine); figures go to docs/performance.md by hand.
"""

from __future__ import annotations

import os
import time

import msgspec
import pytest
from pymavlink.dialects.v20 import common as mav

from onboard.bus.codec import Codec, DropCounter
from onboard.bus.session import Inbox
from onboard.link.mavlink_link import LinkConfig, MavLink
from onboard.link.signing import format_key
from onboard.messages import AgentInfo, Teleop
from tests.link.px4_peer import free_udp_port

ZETA = AgentInfo(agent=1, theta_rad=0.78, v_fp_mps=(0.1, 0.0, -0.2), q_fp=(1.0, 0.0, 0.0, 0.0), thrust_n=11.4,
                 stamp_s=1.0, seq=7)


def test_bench_zeta_decode_with_plausibility(benchmark):
    codec = Codec(AgentInfo)
    data = codec.encode(ZETA)
    assert benchmark(codec.decode, data) == ZETA


def test_bench_inbox_feed_per_sender_streams(benchmark):
    box = Inbox(AgentInfo, clock=time.monotonic, queue=8)
    codec = Codec(AgentInfo)
    payloads = [codec.encode(msgspec.structs.replace(ZETA, seq=s)) for s in range(1, 200_001)]
    sender = (b"zid", 7)
    it = iter(range(200_000))

    def feed():
        k = next(it)
        return box.feed("fpr/r/agent/1/info", payloads[k], 1.0 + k * 0.004, sender)

    assert benchmark.pedantic(feed, rounds=20_000, iterations=1) is not None
    assert box.drops.total == 0


@pytest.fixture(scope="module")
def huge():
    raw = msgspec.msgpack.decode(Codec(Teleop).encode(Teleop(seq=1)))
    return msgspec.msgpack.encode(dict(raw, theta_rad=[0.5] * 200_000))


def test_bench_oversize_refused(benchmark, huge):
    codec, drops = Codec(Teleop), DropCounter()
    assert benchmark(codec.try_decode, huge, drops) is None
    assert drops["oversize"] > 0


def test_bench_oversize_uncapped_decode(benchmark, huge):
    codec, drops = Codec(Teleop, max_bytes=1 << 30), DropCounter()
    assert benchmark.pedantic(codec.try_decode, (huge, drops), rounds=5, iterations=1) is None  # invalid, late


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_bench_mavlink_attitude_handled(benchmark, tmp_path, signed):
    key = os.urandom(32)
    kf = None
    if signed:
        kf = tmp_path / "k"
        fd = os.open(kf, os.O_WRONLY | os.O_CREAT, 0o600)
        os.write(fd, format_key(key).encode())
        os.close(fd)
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{free_udp_port()}", sysid=1, timeout_s=1e9,
                              signing_key=str(kf) if kf else None))
    px4 = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        px4.signing.secret_key, px4.signing.sign_outgoing = key, True
        px4.signing.timestamp = link.mav.signing.timestamp + 1
    hb = px4.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 4).pack(px4)
    for m in link.mav.parse_buffer(hb) or []:
        link._handle(m, 0.0)
    assert link.state.detected
    frames = [px4.attitude_quaternion_encode(k, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03).pack(px4)
              for k in range(60_000)]
    it = iter(frames)

    def one():
        for m in link.mav.parse_buffer(next(it)) or []:
            link._handle(m, 1.0)

    benchmark.pedantic(one, rounds=20_000, iterations=1)
    assert sum(link.drops.values()) == 0 and link.state.t_attitude == 1.0
    link.close()


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_bench_mavlink_setpoint_encode(benchmark, signed):
    m = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    if signed:
        m.signing.secret_key, m.signing.sign_outgoing, m.signing.link_id = os.urandom(32), True, 1
    msg = m.set_attitude_target_encode(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
    benchmark(msg.pack, m)


# -- signed commands and teleop (issue 17, the core's checks) -------------------------
TELEOP = Teleop(v_p_mps=(0.1, 0.0, 0.05), roll_rad=0.05, theta_rad=[0.8, 0.8, 0.8], theta_rate_rps=[0.0, 0.0, 0.0],
                a_p_mps2=(0.01, 0.0, 0.0), stamp_s=1.0)


def _signed(msg, n=20_001):
    from onboard.auth import Signer, new_key

    key = new_key()
    signer = Signer(key)
    codec = Codec(type(msg))  # what the agent gets: decoded from the wire
    return key, [codec.decode(codec.encode(signer.sign(msg))) for _ in range(n)]


@pytest.mark.parametrize("kind", ["teleop", "command"])
def test_bench_signed_message_verified(benchmark, kind):
    from onboard.auth import CommandAuth
    from onboard.messages import Command

    key, msgs = _signed(TELEOP if kind == "teleop" else Command(id=7, action="land", targets=[0, 1, 2]))
    guard = CommandAuth(key)
    it = iter(msgs)
    assert benchmark.pedantic(lambda: guard.check(next(it), kind), rounds=20_000, iterations=1) is None


def _core(key):
    import math as _m

    from onboard.auth import CommandAuth
    from onboard.model import FPRModel, load_robot
    from onboard.runtime.config import AgentConfig
    from onboard.runtime.control_law import HoverHoldControl
    from onboard.runtime.core import AgentCore
    from onboard.runtime.sensing import PlaceholderEstimator

    params = load_robot("config/robot.yaml")
    return AgentCore(AgentConfig(agent=0), params.n, PlaceholderEstimator(0, _m.radians(45)),
                     HoverHoldControl(FPRModel(params), 0, 8.02, -61.66), auth=CommandAuth(key))


@pytest.mark.parametrize("case", ["new", "same-again"])
def test_bench_core_teleop_accepted(benchmark, case):
    """The core's _accept_teleop: a newly arrived teleop, or the port's latest seen again."""
    from onboard.runtime.types import Received

    key, msgs = _signed(TELEOP)
    core = _core(key)
    recs = [Received(m, "fpr/r/teleop", 1.0 + k * 0.02) for k, m in enumerate(msgs)]
    if case == "new":
        it = iter(recs)
        out = benchmark.pedantic(lambda: core._accept_teleop(1.0, next(it)), rounds=20_000, iterations=1)
    else:
        core._accept_teleop(1.0, recs[0])
        out = benchmark(core._accept_teleop, 1.0, recs[0])
    assert out is not None and not core.refused and core.teleop_clamped == 0


def test_bench_teleop_clamped_to_the_envelope(benchmark):
    import math as _m

    from onboard.runtime.config import TeleopLimits
    from onboard.runtime.core import _Envelope

    env = _Envelope(TeleopLimits())
    beyond = msgspec.structs.replace(TELEOP, roll_rad=_m.radians(80.0))
    out, what = benchmark(env.clamp, beyond)
    assert what and out.roll_rad == pytest.approx(_m.radians(20.0))


def test_bench_ground_station_signs_a_teleop(benchmark):
    from onboard.auth import Signer, new_key

    signer = Signer(new_key())
    assert benchmark(signer.sign, TELEOP).sig
