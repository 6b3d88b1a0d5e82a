"""Bus messages: round trips, validation on decode, schemas, keys."""

from __future__ import annotations

import json
import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.bus import keys
from onboard.bus.codec import Codec, DecodeError, DropCounter
from onboard.messages import (
    MESSAGE_TYPES,
    SCHEMA_VERSION,
    AgentInfo,
    AgentTelemetry,
    Command,
    CommandAck,
    SimTruth,
    Teleop,
    json_schema,
)

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
speed = st.floats(min_value=-11.0, max_value=11.0, allow_nan=False)   # |v| <= 20 m/s
leg = st.floats(min_value=0.0, max_value=math.pi)


@st.composite
def unit_quats(draw):
    q = draw(st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4))
    n = math.sqrt(sum(c * c for c in q))
    if n < 1e-3:
        return (1.0, 0.0, 0.0, 0.0)
    return tuple(c / n for c in q)


@st.composite
def infos(draw):
    return AgentInfo(
        agent=draw(st.integers(0, 15)),
        theta_rad=draw(leg),
        v_fp_mps=draw(st.tuples(speed, speed, speed)),
        q_fp=draw(unit_quats()),
        thrust_n=draw(st.floats(0, 100)),
        stamp_s=draw(finite),
        seq=draw(st.integers(0, 2**40)),
        valid=draw(st.booleans()),
    )


@settings(max_examples=40, deadline=None)
@given(infos(), st.sampled_from(["msgpack", "json"]))
def test_agent_info_round_trip(msg, fmt):
    codec = Codec(AgentInfo, fmt)
    assert codec.decode(codec.encode(msg)) == msg


def sample_messages():
    return [
        AgentInfo(agent=2, theta_rad=0.7, v_fp_mps=(0.1, -0.2, 0.0), thrust_n=12.0, seq=5),
        AgentTelemetry(agent=1, state="armed", px4_mode="OFFBOARD", armed=True, alerts=["x"]),
        Teleop(theta_rad=[0.8, 0.8, 0.8], theta_rate_rps=[0.0, 0.1, 0.0], controller="impedance"),
        Command(id=7, action="arm", targets=[0, 2]),
        CommandAck(id=7, agent=0, action="arm", result="accepted", state="armed"),
        SimTruth(t_s=1.0, q=[0, 0, 1, 1, 0, 0, 0, 0.7, 0.7, 0.7], nu=[0.0] * 9),
    ]


@pytest.mark.parametrize("msg", sample_messages(), ids=lambda m: type(m).__name__)
def test_every_type_round_trips_and_has_version(msg):
    for fmt in ("msgpack", "json"):
        codec = Codec(type(msg), fmt)
        out = codec.decode(codec.encode(msg))
        assert out == msg and out.v == SCHEMA_VERSION


@pytest.mark.parametrize("msg", sample_messages(), ids=lambda m: type(m).__name__)
def test_wrong_type_on_a_key_is_refused(msg):
    data = Codec(type(msg)).encode(msg)
    for other in MESSAGE_TYPES:
        if other is type(msg):
            continue
        drops = DropCounter()
        assert Codec(other).try_decode(data, drops) is None
        assert drops.total == 1


def _raw(msg):
    return msgspec.msgpack.decode(Codec(type(msg)).encode(msg))


@pytest.mark.parametrize(
    "patch, reason",
    [
        ({"v": SCHEMA_VERSION + 1}, "version"),
        ({"theta_rad": float("nan")}, "invalid"),
        ({"v_fp_mps": [0.0, 1.0]}, "invalid"),
        ({"q_fp": [2.0, 0.0, 0.0, 0.0]}, "invalid"),
        ({"thrust_n": -1.0}, "invalid"),
        ({"agent": "one"}, "invalid"),
        ({"unknown_field": 1}, "invalid"),
        ({"msg": "fpr.Teleop"}, "type"),
    ],
)
def test_bad_payloads_dropped_with_reason(patch, reason):
    raw = _raw(sample_messages()[0])
    raw.update(patch)
    codec, drops = Codec(AgentInfo), DropCounter()
    assert codec.try_decode(msgspec.msgpack.encode(raw), drops) is None
    assert drops == {reason: 1}
    with pytest.raises(DecodeError, match=reason):
        codec.decode(msgspec.msgpack.encode(raw))


def test_missing_field_dropped():
    raw = _raw(sample_messages()[0])
    del raw["theta_rad"]
    drops = DropCounter()
    assert Codec(AgentInfo).try_decode(msgspec.msgpack.encode(raw), drops) is None
    assert drops["invalid"] == 1


@settings(max_examples=50, deadline=None)
@given(st.binary(max_size=200))
def test_garbage_bytes_never_raise(data):
    drops = DropCounter()
    for typ in MESSAGE_TYPES:
        out = Codec(typ).try_decode(data, drops)
        assert out is None or isinstance(out, typ)


def test_sender_cannot_build_invalid_message():
    with pytest.raises(ValueError, match="finite"):
        AgentInfo(agent=0, theta_rad=math.inf, v_fp_mps=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="theta_rate_rps"):
        Teleop(theta_rad=[0.1, 0.2, 0.3], theta_rate_rps=[0.0])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_number_anywhere_in_a_message_is_refused_on_decode(bad):
    # flat tuple, list, nested list of tuples, dict: every shape the messages use
    ok = SimTruth(t_s=0.0, q=[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5], nu=[0.0] * 9,
                  quad_pos_m=[(0.0, 0.0, 1.0)], extra={"wind": 1.0})
    raw = msgspec.to_builtins(ok)
    cases = [("external_wrench", (0.0, 0.0, bad, 0.0, 0.0, 0.0)), ("nu", [0.0] * 8 + [bad]),
             ("quad_pos_m", [(0.0, 0.0, 1.0), (bad, 0.0, 1.0)]), ("extra", {"wind": bad}), ("t_s", bad)]
    codec = Codec(SimTruth)  # msgpack carries NaN and inf (JSON cannot)
    for field, value in cases:
        data = msgspec.msgpack.encode({**raw, field: value})
        drops = DropCounter()
        assert codec.try_decode(data, drops) is None, field
        assert drops["invalid"] == 1, (field, dict(drops))
    assert codec.try_decode(msgspec.msgpack.encode(raw), DropCounter()) == ok
    with pytest.raises(ValueError, match="v_fp_mps must be finite"):
        AgentInfo(agent=0, theta_rad=0.5, v_fp_mps=(0.0, bad, 0.0))


def test_teleop_chi_order_eq_4_25():
    t = Teleop(v_p_mps=(0.1, 0.2, 0.3), yaw_rate_rps=0.4, pitch_rad=0.5, roll_rad=0.6, theta_rad=[0.7, 0.8, 0.9])
    assert t.chi() == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
    assert t.chi_dot() == [0.0] * 9


@pytest.mark.parametrize(
    "fields, match",
    [
        ({"v_p_mps": (1e308, 0.0, 0.0)}, r"v_p_mps must be within ±20"),
        ({"roll_rad": 2.0}, r"roll_rad must be within ±1.5708"),
        ({"theta_rad": [0.8, 0.0, 0.8]}, r"theta_rad must be in \(0, pi/2\)"),
        ({"theta_rad": [0.8, 1.6, 0.8]}, r"theta_rad must be in \(0, pi/2\)"),
        ({"wrench_d": (0.0, 0.0, 5e3, 0.0, 0.0, 0.0)}, r"wrench_d must be within ±1000"),
        ({"contact_force_n": -1.0}, r"contact_force_n must be >= 0"),
    ],
)
def test_teleop_beyond_any_robot_is_refused(fields, match):
    with pytest.raises(ValueError, match=match):
        Teleop(**fields)
    # and on the wire: decoded as invalid, dropped and counted (never reaches the controller)
    raw = msgspec.msgpack.decode(Codec(Teleop).encode(Teleop()))
    raw.update({k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()})
    drops = DropCounter()
    assert Codec(Teleop).try_decode(msgspec.msgpack.encode(raw), drops) is None
    assert drops.total == 1


@pytest.mark.parametrize("typ", MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_json_schema_is_self_contained(typ):
    schema = json_schema(typ)
    text = json.dumps(schema)
    assert schema["title"] == typ.__name__
    assert schema["properties"]["msg"] == {"enum": [f"fpr.{typ.__name__}"]}
    assert "v" in schema["properties"]
    for ref in [p for p in text.split('"') if p.startswith("#/$defs/")]:
        assert ref.split("/")[-1] in schema["$defs"]


def test_keys():
    assert keys.agent_info("fpr1", 2) == "fpr/fpr1/agent/2/info"
    assert keys.all_agents("fpr1", "alive") == "fpr/fpr1/agent/*/alive"
    assert keys.parse_agent_key("fpr/fpr1/agent/12/telemetry") == ("fpr1", 12, "telemetry")
    assert keys.parse_agent_key("fpr/fpr1/teleop") is None
    assert keys.message_type(keys.agent_info("a", 0)) is AgentInfo
    assert keys.message_type(keys.agent_ack("a", 0)) is CommandAck
    assert keys.message_type(keys.teleop("a")) is Teleop
    assert keys.message_type(keys.command("a")) is Command
    assert keys.message_type(keys.sim_truth("a")) is SimTruth
    assert keys.message_type(keys.agent_alive("a", 0)) is None
    for bad in ("a/b", "a*", "", "$x"):
        with pytest.raises(keys.KeyError_, match="robot name"):
            keys.agent_info(bad, 0)
    with pytest.raises(keys.KeyError_, match="agent index"):
        keys.agent_info("a", -1)
