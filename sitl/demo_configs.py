"""The effective configs of one demo run, written into ``<out>/config/``.

From two templates (``config/demo/agent.yaml``, ``config/demo/gcs.yaml``) and
the robot: one agent config per leg (n from the robot's ``n_legs``), each
with its index, ports, MAVLink system id and battery; the ground station's
with the robot, the ports and the recorder directory (its fleet follows the
robot, :func:`gcs.config.load_gcs_config`). Every file written is loaded back
through its own loader, so a bad template fails here with one line naming the
file, the field and the value.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from gcs.config import load_gcs_config
from onboard.configfile import ConfigError, read_config_text
from onboard.configpaths import resolve
from onboard.runtime.config import load_agent_config
from sitl.config import SitlConfig
from sitl.demo_ports import Ports, endpoint

__all__ = ["AGENT_TEMPLATE", "GCS_TEMPLATE", "write_configs"]

AGENT_TEMPLATE = "config/demo/agent.yaml"
GCS_TEMPLATE = "config/demo/gcs.yaml"


def _template(name: str) -> tuple[Path, dict[str, Any]]:
    path, text = read_config_text(name)
    raw = yaml.safe_load(text)
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: must be a mapping of config fields")
    return path, raw


def _agent(template: dict[str, Any], i: int, ports: Ports, robot_name: str, robot: Path, gains: Path,
           sitl: SitlConfig) -> dict[str, Any]:
    c = copy.deepcopy(template)
    c["agent"] = i
    c["robot_config"] = str(robot)
    c["gains_config"] = str(gains)
    link = c.setdefault("link", {})
    link["url"] = f"udp://127.0.0.1:{ports.agent_mavlink + i}"
    link["sysid"] = sitl.mavlink.sysid_base + i
    bus = c.setdefault("bus", {})
    bus["robot"] = robot_name
    bus["listen"] = [endpoint(ports.agent_bus[i])]
    bus["connect"] = [endpoint(ports.gcs)] + [endpoint(p) for j, p in enumerate(ports.agent_bus) if j != i]
    c["battery"] = {"a_f": sitl.battery.a_f[i], "b_f": sitl.battery.b_f[i]}
    return c


def write_configs(out: Path, ports: Ports, robot_name: str, robot: Path, n: int, sitl: SitlConfig,
                  sitl_path: Path, record_dir: Path) -> tuple[list[Path], Path]:
    """Write ``uav1.yaml`` .. ``uav<n>.yaml`` and ``gcs.yaml`` into ``out/config``; their paths."""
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
    agents = []
    for i in range(n):
        p = cfg_dir / f"uav{i + 1}.yaml"
        p.write_text(yaml.safe_dump(_agent(template, i, ports, robot_name, robot, gains.absolute(), sitl),
                                    sort_keys=False))
        load_agent_config(p)
        agents.append(p)
    _, g = _template(GCS_TEMPLATE)
    g["robot_config"] = str(robot)
    # the GCS starts last: it connects to everyone at once (no wait for the others' connect retries)
    bus = g.setdefault("bus", {})
    bus.update(robot=robot_name, listen=[endpoint(ports.gcs)],
               connect=[endpoint(p) for p in ports.agent_bus] + [endpoint(ports.sim_bus)])
    g.setdefault("recorder", {})["directory"] = str(record_dir)
    gp = cfg_dir / "gcs.yaml"
    gp.write_text(yaml.safe_dump(g, sort_keys=False))
    load_gcs_config(gp)
    return agents, gp
