"""The zenoh key space of the FPR (DESIGN.md, "Bus")::

    fpr/<robot>/agent/<i>/info       AgentInfo (ζ_i, eq. 4.36) at control rate
    fpr/<robot>/agent/<i>/telemetry  AgentTelemetry
    fpr/<robot>/agent/<i>/ack        CommandAck (answers to fpr/<robot>/command)
    fpr/<robot>/agent/<i>/alive      liveliness token (agent presence)
    fpr/<robot>/teleop               Teleop (χ^d, χ̇^d, τ_e^d, controller choice)
    fpr/<robot>/command              Command (arm / offboard / land / disarm / kill)
    fpr/<robot>/sim/truth            SimTruth (simulator only, never read by agents)
    fpr/<robot>/sim/**               anything else the simulator publishes

``<i>`` is the 0-based agent (leg) index. Acks live under the agent's own
prefix (the design leaves their key open) so one subscription on
``fpr/<robot>/agent/*/ack`` collects them all.
"""

from __future__ import annotations

import re

from onboard.messages import (
    AgentInfo,
    AgentTelemetry,
    BusMessage,
    Command,
    CommandAck,
    SimTruth,
    Teleop,
)

ROOT = "fpr"
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")

__all__ = [
    "ROOT",
    "KeyError_",
    "check_robot",
    "agent_prefix",
    "agent_info",
    "agent_telemetry",
    "agent_ack",
    "agent_alive",
    "all_agents",
    "teleop",
    "command",
    "sim_truth",
    "sim_all",
    "robot_all",
    "parse_agent_key",
    "message_type",
]


class KeyError_(ValueError):
    """A robot name or key does not fit the FPR key space."""


def check_robot(robot: str) -> str:
    """Validate a robot name (one key chunk: letters, digits, ``_ . -``)."""
    if not isinstance(robot, str) or not _CHUNK.match(robot):
        raise KeyError_(f"robot name {robot!r} must be one key chunk of [A-Za-z0-9_.-]")
    return robot


def _idx(i: int) -> str:
    if not isinstance(i, int) or isinstance(i, bool) or i < 0:
        raise KeyError_(f"agent index {i!r} must be an int >= 0")
    return str(i)


def agent_prefix(robot: str, i: int) -> str:
    return f"{ROOT}/{check_robot(robot)}/agent/{_idx(i)}"


def agent_info(robot: str, i: int) -> str:
    return f"{agent_prefix(robot, i)}/info"


def agent_telemetry(robot: str, i: int) -> str:
    return f"{agent_prefix(robot, i)}/telemetry"


def agent_ack(robot: str, i: int) -> str:
    return f"{agent_prefix(robot, i)}/ack"


def agent_alive(robot: str, i: int) -> str:
    return f"{agent_prefix(robot, i)}/alive"


def all_agents(robot: str, leaf: str) -> str:
    """Wildcard over every agent: ``all_agents(r, "info")`` = fpr/r/agent/*/info."""
    if leaf not in ("info", "telemetry", "ack", "alive"):
        raise KeyError_(f"unknown agent key leaf {leaf!r}")
    return f"{ROOT}/{check_robot(robot)}/agent/*/{leaf}"


def teleop(robot: str) -> str:
    return f"{ROOT}/{check_robot(robot)}/teleop"


def command(robot: str) -> str:
    return f"{ROOT}/{check_robot(robot)}/command"


def sim_truth(robot: str) -> str:
    return f"{ROOT}/{check_robot(robot)}/sim/truth"


def sim_all(robot: str) -> str:
    return f"{ROOT}/{check_robot(robot)}/sim/**"


def robot_all(robot: str) -> str:
    """Everything of one robot (recorder subscription)."""
    return f"{ROOT}/{check_robot(robot)}/**"


_AGENT_RE = re.compile(r"^fpr/(?P<robot>[A-Za-z0-9_.\-]+)/agent/(?P<i>\d+)/(?P<leaf>[a-z]+)$")


def parse_agent_key(key: str) -> tuple[str, int, str] | None:
    """``fpr/r/agent/2/info`` -> ("r", 2, "info"); None if not an agent key."""
    m = _AGENT_RE.match(str(key))
    if m is None:
        return None
    return m.group("robot"), int(m.group("i")), m.group("leaf")


_LEAF_TYPES: dict[str, type[BusMessage]] = {
    "info": AgentInfo,
    "telemetry": AgentTelemetry,
    "ack": CommandAck,
}


def message_type(key: str) -> type[BusMessage] | None:
    """Message type carried on a concrete key (None: liveliness or unknown)."""
    key = str(key)
    parsed = parse_agent_key(key)
    if parsed is not None:
        return _LEAF_TYPES.get(parsed[2])
    parts = key.split("/")
    if len(parts) >= 3 and parts[0] == ROOT:
        if len(parts) == 3 and parts[2] == "teleop":
            return Teleop
        if len(parts) == 3 and parts[2] == "command":
            return Command
        if parts[2:] == ["sim", "truth"]:
            return SimTruth
    return None
