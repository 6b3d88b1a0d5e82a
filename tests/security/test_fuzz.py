"""The issue's fuzzers, kept as property tests (hypothesis) with a bounded
budget (``FPR_FUZZ_EXAMPLES``, default 150 per property; raise it for a
campaign): bus decodes, MAVLink inputs to the link, config mutations.
Properties: nothing raises (a bad input is dropped and counted) and nothing
implausible is accepted."""

from __future__ import annotations

import copy
import math
import os
import socket
import struct
import time
from pathlib import Path

import msgspec
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from onboard.bus.codec import Codec, DropCounter
from onboard.bus.session import Inbox
from onboard.configfile import ConfigError, convert
from onboard.link.mavlink_link import LinkConfig, MavLink, PARAM_RANGES
from onboard.messages import (
    MESSAGE_TYPES, ZETA_MAX_SPEED_MPS, ZETA_MAX_THRUST_N, AgentInfo, AgentTelemetry, Command, CommandAck,
    SimTruth, Teleop,
)
from tests.link.px4_peer import free_udp_port

EXAMPLES = int(os.environ.get("FPR_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                             HealthCheck.function_scoped_fixture])
ROOT = Path(__file__).resolve().parents[2]

# --------------------------------------------------------------------------- bus

SAMPLES = {
    AgentInfo: AgentInfo(agent=2, theta_rad=0.7, v_fp_mps=(0.1, -0.2, 0.0), thrust_n=12.0, seq=5),
    AgentTelemetry: AgentTelemetry(agent=1, state="armed", px4_mode="OFFBOARD", armed=True, alerts=["x"]),
    Teleop: Teleop(theta_rad=[0.8, 0.8, 0.8], theta_rate_rps=[0.0, 0.1, 0.0], controller="impedance"),
    Command: Command(id=7, action="arm", targets=[0, 2]),
    CommandAck: CommandAck(id=7, agent=0, action="arm", result="accepted", state="armed"),
    SimTruth: SimTruth(t_s=1.0, q=[0, 0, 1, 1, 0, 0, 0, 0.7, 0.7, 0.7], nu=[0.0] * 9),
}
assert set(SAMPLES) == set(MESSAGE_TYPES)

weird = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2**63), 2**64), st.booleans(), st.none(),
    st.text(max_size=20), st.binary(max_size=20), st.lists(st.floats(), max_size=12),
    st.lists(st.integers(-5, 5), max_size=12),
)


@st.composite
def mutated(draw, typ):
    """A valid message of ``typ`` as a dict with a few fields replaced by anything."""
    raw = msgspec.to_builtins(SAMPLES[typ])
    keys = sorted(raw)
    for k in draw(st.lists(st.sampled_from(keys + ["extra"]), min_size=1, max_size=4)):
        raw[k] = draw(weird)
    return raw


def plausible(msg) -> None:
    """What a decoded message may never hold."""
    for name in msg.__struct_fields__:
        stack = [getattr(msg, name)]
        while stack:
            x = stack.pop()
            if isinstance(x, float):
                assert math.isfinite(x), (name, x)
            elif isinstance(x, (list, tuple)):
                stack.extend(x)
    if isinstance(msg, AgentInfo):
        assert math.sqrt(sum(v * v for v in msg.v_fp_mps)) <= ZETA_MAX_SPEED_MPS
        assert 0 <= msg.thrust_n <= ZETA_MAX_THRUST_N and 0 <= msg.theta_rad <= math.pi
        assert abs(math.sqrt(sum(c * c for c in msg.q_fp)) - 1) <= 1e-3
    if isinstance(msg, Teleop):
        assert all(0 < t < math.pi / 2 for t in msg.theta_rad) and abs(msg.roll_rad) <= math.pi / 2
    if isinstance(msg, Command):
        assert all(0 <= t < 64 for t in msg.targets) and msg.id >= 0


@FUZZ
@given(st.sampled_from(sorted(MESSAGE_TYPES, key=lambda t: t.__name__)), st.data(),
       st.sampled_from(["msgpack", "json"]))
def test_bus_decode_of_mutated_messages_never_raises_nor_accepts_the_implausible(typ, data, fmt):
    raw = data.draw(mutated(typ))
    enc = msgspec.msgpack.encode if fmt == "msgpack" else msgspec.json.encode
    try:
        payload = enc(raw)
    except (TypeError, OverflowError, msgspec.EncodeError):
        payload = repr(raw).encode()  # not encodable as such: garbage, then
    drops = DropCounter()
    msg = Codec(typ, fmt).try_decode(payload, drops)
    if msg is None:
        assert drops.total == 1
    else:
        plausible(msg)


@FUZZ
@given(st.binary(max_size=2048), st.sampled_from(sorted(MESSAGE_TYPES, key=lambda t: t.__name__)))
def test_bus_decode_of_random_bytes_never_raises(data, typ):
    drops = DropCounter()
    msg = Codec(typ).try_decode(data, drops)
    assert msg is None and drops.total == 1 or msg is not None and plausible(msg) is None


@FUZZ
@given(st.lists(st.tuples(st.sampled_from([None, 1, 2, 3]), st.integers(0, 2**63), st.floats(0, 5)),
                min_size=1, max_size=40), st.booleans())
def test_inbox_never_silences_an_identified_sender(events, anonymous_strangers):
    """The real sender (zenoh source id 0, as TypedPublisher attaches) counts 1, 2,
    3, ...; strangers send whatever seq they like, under their own ids or none:
    every real message is accepted."""
    box = Inbox(Teleop, clock=time.monotonic, restart_after_s=1.0)
    codec = Codec(Teleop)
    t = 0.0
    for k, (who, seq, dt) in enumerate(events):
        t += dt / 100
        box.feed("k", codec.encode(Teleop(seq=seq)), t, None if anonymous_strangers else who)
        assert box.feed("k", codec.encode(Teleop(seq=k + 1)), t, 0) is not None


@FUZZ
@given(st.lists(st.tuples(st.booleans(), st.integers(10**6, 2**63), st.floats(0, 5)), min_size=1, max_size=60))
def test_inbox_never_silences_an_anonymous_sender_by_a_far_seq(events):
    """No sender ids at all (a raw zenoh publisher, e.g. the GCS's): a stranger's
    seq far from the real one (the 2**62 attack) never silences the real sender.
    (A stranger who reads the real seq and sends it first can, on a bus without
    access control: there, only TLS + the ACL keep strangers off.)"""
    box = Inbox(Teleop, clock=time.monotonic, restart_after_s=1.0)
    codec = Codec(Teleop)
    t, real = 0.0, 0
    for stranger, seq, dt in events:
        t += dt / 100
        if stranger:
            box.feed("k", codec.encode(Teleop(seq=seq)), t)
        else:
            real += 1
            assert box.feed("k", codec.encode(Teleop(seq=real)), t) is not None


# ----------------------------------------------------------------------- MAVLink

_INT = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
        "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-(2**63), 2**63 - 1),
        "uint64_t": (0, 2**64 - 1), "uint8_t_mavlink_version": (0, 255)}
_HANDLED = ["HEARTBEAT", "ATTITUDE_QUATERNION", "HIGHRES_IMU", "ODOMETRY", "LOCAL_POSITION_NED",
            "BATTERY_STATUS", "SYS_STATUS", "EXTENDED_SYS_STATE", "COMMAND_ACK", "PARAM_VALUE", "STATUSTEXT"]
_f32 = st.one_of(st.floats(width=32, allow_nan=True, allow_infinity=True),
                 st.sampled_from([0.0, 1.0, -1.0, 16.0, 1e30, -1e30]))


def _field(ftype: str, n: int):
    if ftype == "char":
        return st.binary(max_size=n)
    one = _f32 if ftype == "float" else st.floats(allow_nan=True) if ftype == "double" else st.integers(*_INT[ftype])
    return st.lists(one, min_size=n, max_size=n) if n else one


@st.composite
def autopilot_messages(draw):
    name = draw(st.sampled_from(_HANDLED))
    cls = getattr(mav, f"MAVLink_{name.lower()}_message")
    args = [draw(_field(t, n)) for t, n in zip(cls.fieldtypes, cls.array_lengths)]
    return cls(*args)


@pytest.fixture(scope="module")
def fuzz_link():
    port = free_udp_port()
    link = MavLink(LinkConfig(url=f"udp://127.0.0.1:{port}", sysid=1, timeout_s=1e6,
                              params=["MC_BAT_SCALE_EN", "MPC_LAND_SPEED", "COM_OF_LOSS_T"]))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))

    class _W:
        def write(self, b):
            sock.sendto(bytes(b), ("127.0.0.1", port))

    px4 = mav.MAVLink(_W(), srcSystem=1, srcComponent=1)
    px4.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 4)
    end = time.monotonic() + 5
    while not link.state.detected and time.monotonic() < end:
        link.poll(time.monotonic())
        time.sleep(0.002)
    assert link.state.detected
    yield link, px4, sock
    sock.close()
    link.close()


def _state_is_plausible(st_) -> None:
    for v in (*st_.q_enu_flu, *st_.omega_flu, *st_.gyro_flu, *st_.accel_flu, *st_.p_enu, *st_.v_enu,
              *st_.v_body_flu, st_.battery_v, st_.battery_remaining, st_.battery_current_a):
        assert math.isfinite(v)
    assert abs(math.sqrt(sum(c * c for c in st_.q_enu_flu)) - 1) < 1e-6
    assert all(abs(w) <= 50 for w in (*st_.omega_flu, *st_.gyro_flu))
    assert 0 <= st_.battery_v <= 60 and (st_.battery_remaining == -1 or 0 <= st_.battery_remaining <= 1)
    assert st_.landed_state in range(5)
    for name, value in st_.params.items():
        lo, hi = PARAM_RANGES.get(name, (-math.inf, math.inf))
        assert math.isfinite(value) and lo <= value <= hi, (name, value)
    assert set(st_.params) <= {"MC_BAT_SCALE_EN", "MPC_LAND_SPEED", "COM_OF_LOSS_T"}


def _deliver(link, n_before: int, timeout: float = 2.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        link.poll(time.monotonic())
        if link.mav.total_packets_received + sum(link.drops.values()) > n_before:
            return
        time.sleep(0.0005)


@FUZZ
@given(st.lists(autopilot_messages(), min_size=1, max_size=4))
def test_mavlink_inputs_never_raise_nor_store_the_implausible(fuzz_link, msgs):
    link, px4, _sock = fuzz_link
    for m in msgs:
        before = link.mav.total_packets_received + sum(link.drops.values())
        try:
            px4.send(m)
        except (struct.error, TypeError, ValueError, OverflowError):
            continue  # not encodable on the wire (e.g. a char field too long): nobody can send it
        _deliver(link, before)
        _state_is_plausible(link.state)


@FUZZ
@given(st.binary(min_size=1, max_size=300))
def test_mavlink_garbage_never_raises(fuzz_link, data):
    link, _px4, sock = fuzz_link
    sock.sendto(data, ("127.0.0.1", link.transport.local_port))  # type: ignore[attr-defined]
    time.sleep(0.0005)
    link.poll(time.monotonic())
    _state_is_plausible(link.state)


# ------------------------------------------------------------------------ configs

def _loaders():
    from gcs.config import GcsConfig
    from onboard.control.config import ControlGains
    from onboard.model.params import RobotConfig
    from onboard.runtime.config import AgentConfig
    from sitl.config import SitlConfig
    from sitl.scenarios.runner import Scenario
    from tools.deploy.config import DeployConfig

    out = {"config/gcs.yaml": GcsConfig, "config/demo/gcs.yaml": GcsConfig, "config/gains.yaml": ControlGains,
           "config/robot.yaml": RobotConfig, "config/agents/uav1.yaml": AgentConfig, "config/sitl.yaml": SitlConfig,
           "tools/deploy/deploy.example.yaml": DeployConfig}
    for p in sorted((ROOT / "config" / "scenarios").glob("*.yaml")):
        out[str(p.relative_to(ROOT))] = Scenario
    return out


#: numeric fields that can legitimately be negative (positions, offsets, signed
#: angles, an intercept, wind): a negative is data there, not a mistake
NEGATIVE_OK = ("b_f", ".com.", "offset", "center_m", "target_m", "waypoints", "wind.", "roll.", "pitch.",
               "yaw_constant_deg", "mean_m_s")
#: not ours to fix (reported to the owners of these files, see docs/security.md)
#: fields of other owners' configs that still accept an impossible value (none left)
KNOWN: dict[tuple[str, str], str] = {}


def _leaves(d, path=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _leaves(v, (*path, i))
    elif isinstance(d, (int, float)) and not isinstance(d, bool):
        yield path, d


def _cases():
    out = []
    for f, typ in _loaders().items():
        raw = yaml.safe_load((ROOT / f).read_text())
        out += [(f, typ, raw, path) for path, _v in _leaves(raw)]
    return out


CASES = _cases()


def _known(f: str, dotted: str) -> bool:
    generic = ".".join("*" if p.isdigit() else p for p in dotted.split("."))
    return (f, dotted) in KNOWN or (f, generic) in KNOWN or (
        f.startswith("config/scenarios/") and ("scenario", generic) in KNOWN)


def _mutate_and_load(case, bad):
    """None if refused with one line, else the accepted value's description."""
    f, typ, raw, path = case
    r = copy.deepcopy(raw)
    node = r
    for k in path[:-1]:
        node = node[k]
    old = node[path[-1]]
    node[path[-1]] = int(bad) if isinstance(old, int) and math.isfinite(bad) and bad == int(bad) else bad
    try:
        convert(r, typ, f)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(f), str(exc)
        return None
    return f"{f}: {'.'.join(map(str, path))} accepted {bad!r}"


def _allowed(case, bad) -> bool:
    f, _typ, _raw, path = case
    dotted = ".".join(map(str, path))
    if not math.isfinite(bad):
        return False
    return _known(f, dotted) or any(tag in f".{dotted}." for tag in NEGATIVE_OK)


def test_config_sweep_no_nan_inf_or_impossible_negative_is_accepted():
    """Every numeric field of every shipped config, set to NaN, +inf, -inf, -1:
    refused with one line unless the field can take it (before issue 17: 186
    NaN/inf and 189 negatives accepted)."""
    accepted = [msg for case in CASES for bad in (math.nan, math.inf, -math.inf, -1.0)
                if (msg := _mutate_and_load(case, bad)) is not None and not _allowed(case, bad)]
    assert accepted == []


@FUZZ
@given(st.sampled_from(CASES), st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, -1e9]),
                                         st.floats(max_value=-1e-6, allow_nan=False, allow_infinity=False)))
def test_config_mutations_are_refused_with_one_line_unless_the_field_can_take_them(case, bad):
    msg = _mutate_and_load(case, bad)
    assert msg is None or _allowed(case, bad), msg
