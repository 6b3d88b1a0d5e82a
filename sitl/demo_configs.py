"""The effective configs of one demo run, written into ``<out>/config/``.

From two templates (``config/demo/agent.yaml``, ``config/demo/gcs.yaml``) and
the robot: one agent config per leg (n from the robot's ``n_legs``), each
with its index, ports, MAVLink system id and battery; the ground station's
with the robot, the ports and the recorder directory (its fleet follows the
robot, :func:`gcs.config.load_gcs_config`). Every file written is loaded back
through its own loader, so a bad template fails here with one line naming the
file, the field and the value.

**The bus is a full mesh, each link dialled from one end** (docs/failsafes.md,
"Bus"): the ground station (started last) dials every agent and the
simulator; agent i dials the simulator and the agents before it (j < i). So
every pair has one direct link and a dead link costs only that pair. Never
both ends: with zenoh 1.10, a link both ends dial that dies silently makes
its nodes deaf to *every* peer until it is back. Gossip is off (the lists are
complete; gossip's autoconnect adds links of its own); a lost link is redialled
every ``connect_retry_s`` (0.2 s), so a restarted agent is linked again at once. Each agent is told where its autopilot
talks from (``link.autopilot_address``, as on the field): the link is certain
at the first datagram, without waiting for a HEARTBEAT and the pinning window,
so a restarted agent commands again at once.

The run has a command key of its own (``<out>/config/command.key``, mode
0600, :mod:`onboard.auth`): the ground station signs its commands and teleop
with it, every agent verifies them (``command_key`` in each config).

With :class:`Hosts` the processes live at their own addresses (``fpr-sitl demo
--netns``: one network namespace each); such a bus is beyond loopback, on a
private bridge with no uplink, and is written ``insecure: true``.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from gcs.config import load_gcs_config
from onboard.configfile import ConfigError, read_config_text
from onboard.configpaths import resolve
from onboard.runtime.config import load_agent_config
from sitl.config import SitlConfig
from sitl.demo_ports import Ports

__all__ = ["AGENT_TEMPLATE", "GCS_TEMPLATE", "Hosts", "RETRY_S", "agent_lock", "write_configs"]

#: a lost (or not yet reachable) link is dialled again this often [s]
RETRY_S = 0.2

AGENT_TEMPLATE = "config/demo/agent.yaml"
GCS_TEMPLATE = "config/demo/gcs.yaml"


@dataclass(frozen=True)
class Hosts:
    """Where each process is on the bus, and where each agent's autopilot talks from.

    The default: everything on 127.0.0.1, agent i's autopilot at
    ``127.0.0.1:ports.autopilot_mavlink + i``."""

    gcs: str = "127.0.0.1"
    sim: str = "127.0.0.1"
    agents: tuple[str, ...] = ()                 #: agent i's address (empty: all 127.0.0.1)
    autopilot_ports: tuple[int, ...] = ()        #: agent i's autopilot port (empty: ports.autopilot_mavlink + i)

    def agent(self, i: int) -> str:
        return self.agents[i] if self.agents else "127.0.0.1"

    def autopilot_port(self, ports: Ports, i: int) -> int:
        return self.autopilot_ports[i] if self.autopilot_ports else ports.autopilot_mavlink + i

    @property
    def local(self) -> bool:
        return all(h.startswith("127.") for h in (self.gcs, self.sim, *self.agents))

    def bus(self, connect: list[str], listen: list[str]) -> dict[str, Any]:
        """The mesh settings of one node's ``bus`` section."""
        out: dict[str, Any] = {"listen": listen, "connect": connect, "gossip": False, "connect_retry_s": RETRY_S}
        if not self.local:
            out["insecure"] = True  # a private bridge in namespaces of its own, no uplink
        return out


def _ep(host: str, port: int) -> str:
    return f"tcp/{host}:{port}"


def _command_key(cfg_dir: Path) -> Path:
    """A fresh command key for this run (mode 0600, written under a temporary name, then renamed)."""
    from onboard.auth import format_key, new_key

    p = cfg_dir / "command.key"
    tmp = cfg_dir / ".command.key.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(format_key(new_key()))
    os.replace(tmp, p)
    return p.absolute()


def _template(name: str) -> tuple[Path, dict[str, Any]]:
    path, text = read_config_text(name)
    raw = yaml.safe_load(text)
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: must be a mapping of config fields")
    return path, raw


def _agent(out: Path, template: dict[str, Any], i: int, ports: Ports, robot_name: str, robot: Path, gains: Path,
           sitl: SitlConfig, hosts: Hosts, key: Path) -> dict[str, Any]:
    c = copy.deepcopy(template)
    c["agent"] = i
    c["command_key"] = str(key)
    c["robot_config"] = str(robot)
    c["gains_config"] = str(gains)
    link = c.setdefault("link", {})
    link["url"] = f"udp://127.0.0.1:{ports.agent_mavlink + i}"
    link["sysid"] = sitl.mavlink.sysid_base + i
    link["autopilot_address"] = f"127.0.0.1:{hosts.autopilot_port(ports, i)}"
    bus = c.setdefault("bus", {})
    bus["robot"] = robot_name
    # one dialler per link: the simulator and the agents before this one (the ground station dials us)
    bus.update(hosts.bus(listen=[_ep(hosts.agent(i), ports.agent_bus[i])],
                         connect=[_ep(hosts.sim, ports.sim_bus)] + [_ep(hosts.agent(j), ports.agent_bus[j])
                                                                    for j in range(i)]))
    c["battery"] = {"a_f": sitl.battery.a_f[i], "b_f": sitl.battery.b_f[i]}
    c["lock_file"] = str(agent_lock(out, i))
    return c


def agent_lock(out: Path, i: int) -> Path:
    """Agent ``i``'s lock file (onboard.runtime.standby): the one process commanding its PX4 holds it."""
    return (out / "run" / f"agent{i}.lock").absolute()


def write_configs(out: Path, ports: Ports, robot_name: str, robot: Path, n: int, sitl: SitlConfig,
                  sitl_path: Path, record_dir: Path, hosts: Hosts | None = None) -> tuple[list[Path], Path]:
    """Write ``uav1.yaml`` .. ``uav<n>.yaml`` and ``gcs.yaml`` into ``out/config``; their paths."""
    hosts = hosts or Hosts()
    if len(sitl.battery.a_f) < n:
        raise ConfigError(f"{sitl_path}: field 'battery.a_f' = {sitl.battery.a_f}: needs one true battery per "
                          f"quadrotor, the robot ({robot}) has n_legs = {n}")
    cfg_dir = out / "config"
    cfg_dir.mkdir(parents=True, exist_ok=True)
    src, template = _template(AGENT_TEMPLATE)
    gains_name = template.get("gains_config", "config/gains.yaml")
    gains = resolve(gains_name)
    if not gains.is_file():
        raise ConfigError(f"{src}: field 'gains_config' = {gains_name!r}: file not found")
    key = _command_key(cfg_dir)
    agents = []
    for i in range(n):
        p = cfg_dir / f"uav{i + 1}.yaml"
        p.write_text(yaml.safe_dump(_agent(out, template, i, ports, robot_name, robot, gains.absolute(), sitl, hosts, key),
                                    sort_keys=False))
        load_agent_config(p)
        agents.append(p)
    _, g = _template(GCS_TEMPLATE)
    g["robot_config"] = str(robot)
    g["command_key"] = str(key)
    # the GCS starts last: it dials everyone at once (no wait for the others' connect retries)
    bus = g.setdefault("bus", {})
    bus["robot"] = robot_name
    bus.update(hosts.bus(listen=[_ep(hosts.gcs, ports.gcs)],
                         connect=[_ep(hosts.agent(i), p) for i, p in enumerate(ports.agent_bus)] + [_ep(hosts.sim, ports.sim_bus)]))
    rec = g.setdefault("recorder", {})
    rec["directory"] = str(record_dir)
    rec["attach"] = [*rec.get("attach", []), *(str(p) for p in agents)]   # the agents' effective configs in every recording
    gp = cfg_dir / "gcs.yaml"
    gp.write_text(yaml.safe_dump(g, sort_keys=False))
    load_gcs_config(gp)
    return agents, gp
