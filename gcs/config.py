"""Ground-station configuration: ``config/gcs.yaml`` as one typed Struct.

The robot config (``robot_config``) says how many legs the robot has: the
fleet's agents and the teleop's θ^d follow it (:func:`load_gcs_config` fills
them in, or refuses a file that says otherwise, naming file, field, value).
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import yaml

from onboard.bus.session import BusConfig
from onboard.configfile import ConfigError, FieldError, check_finite, check_nonneg, load, read_config_text
from onboard.configpaths import resolve

from .health import HealthBounds
from .recorder import RecorderConfig
from .teleop.config import GamepadMapping, KeyboardMapping, TeleopConfig

__all__ = ["EnvelopeSettings", "FleetSettings", "LiveSettings", "GcsConfig", "load_gcs_config", "follow_robot"]


class _S(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    pass


class EnvelopeSettings(_S):
    enabled: bool = True
    #: capacity margin ζ threshold [N] (onboard.wrench.capacity_margin; paper 5.1: crash at 0).
    #: 6 N: in SITL the thesis robot loses control at ζ = 3.4–4 N already
    #: (tests/gcs/test_envelope_sitl.py), so 1.5x that.
    threshold: float = 6.0
    margin: str = "zeta"  # zeta | zeta_f | zeta_tau

    def __post_init__(self) -> None:
        check_nonneg("threshold", self.threshold)  # below 0 N the robot has already lost control
        if self.margin not in ("zeta", "zeta_f", "zeta_tau"):
            raise FieldError("margin", self.margin, "must be zeta, zeta_f or zeta_tau")


class FleetSettings(_S):
    timeout_s: float = 2.0
    resend_s: float = 0.25

    def __post_init__(self) -> None:
        for f in ("timeout_s", "resend_s"):
            v = getattr(self, f)
            check_finite(f, v)
            if v <= 0:
                raise FieldError(f, v, "must be > 0")


class LiveSettings(_S):
    """The live 3D view: a Foxglove WebSocket server (gcs.live.server; docs/foxglove.md).

    Read-only (clients cannot publish or call services) but unauthenticated: it
    binds to the loopback by default; another address shows the robot to anyone
    who can reach it.
    """

    enabled: bool = True
    host: str = "127.0.0.1"
    #: TCP port of ws://host:port (Foxglove's default 8765); 0: any free port (logged)
    port: int = 8765
    #: rate of the 3D scene, frames and plot topics [Hz]; the bus messages go at full rate
    scene_hz: float = 20.0

    def __post_init__(self) -> None:
        import ipaddress

        if isinstance(self.port, bool) or not 0 <= self.port <= 65535:
            raise FieldError("port", self.port, "must be a TCP port in 1..65535 (0: any free port)")
        if self.host != "localhost":
            try:
                ipaddress.ip_address(self.host)
            except ValueError:
                raise FieldError("host", self.host, "must be an IP address (127.0.0.1: this machine only) or localhost") from None
        check_finite("scene_hz", self.scene_hz)
        if not 0.0 < self.scene_hz <= 100.0:
            raise FieldError("scene_hz", self.scene_hz, "must be in (0, 100] Hz")


class GcsConfig(_S):
    #: the robot (geometry, masses, n legs): the fleet size and the envelope's model
    robot_config: str = "config/robot.yaml"
    #: the zenoh bus, same Struct as the agents' ``bus:`` (onboard.bus.session.BusConfig);
    #: the GCS listens on the endpoint the agents' configs connect to
    bus: BusConfig = msgspec.field(default_factory=lambda: BusConfig(listen=["tcp/127.0.0.1:7447"]))
    #: agent indices expected in the fleet (0-based leg index); default: 0..n-1 of the robot
    agents: list[int] = msgspec.field(default_factory=lambda: [0, 1, 2])
    teleop: TeleopConfig = TeleopConfig()
    gamepad: GamepadMapping = msgspec.field(default_factory=GamepadMapping)
    keyboard: KeyboardMapping = msgspec.field(default_factory=KeyboardMapping)
    recorder: RecorderConfig = RecorderConfig()
    record: bool = True
    health: HealthBounds = HealthBounds()
    envelope: EnvelopeSettings = EnvelopeSettings()
    fleet: FleetSettings = FleetSettings()
    #: the live 3D view (Foxglove WebSocket), on by default on the loopback
    live: LiveSettings = LiveSettings()
    #: the robot's command key (``fpr-certs command-key``; the agents' ``command_key``):
    #: commands and teleop are signed with it (onboard.auth). None: they go unsigned,
    #: and every agent refuses them (a warning at start)
    command_key: str | None = None

    @property
    def robot(self) -> str:
        return self.bus.robot

    def __post_init__(self) -> None:
        if len(set(self.agents)) != len(self.agents) or any(a < 0 for a in self.agents):
            raise FieldError("agents", self.agents, "must be distinct indices >= 0")
        # the recording draws this robot in 3D, ζ coloured against the envelope's threshold
        rec = self.recorder
        if rec.robot_config != self.robot_config or rec.zeta_threshold_n != self.envelope.threshold:
            msgspec.structs.force_setattr(self, "recorder", msgspec.structs.replace(
                rec, robot_config=self.robot_config, zeta_threshold_n=self.envelope.threshold))


def load_gcs_config(path: str | Path) -> GcsConfig:
    """Load and validate; ``agents`` and ``teleop.n_legs`` follow the robot's ``n_legs``."""
    cfg = load(path, GcsConfig)
    src, text = read_config_text(path)
    if cfg.command_key is not None:
        from onboard.auth import key_problem

        why = key_problem(cfg.command_key)
        if why is not None:
            raise ConfigError(f"{src}: field 'command_key' = {cfg.command_key!r}: {why}")
    raw = yaml.safe_load(text)
    given = {"agents": "agents" in raw, "teleop.n_legs": "n_legs" in (raw.get("teleop") or {})}
    return follow_robot(cfg, str(src), given)


def follow_robot(cfg: GcsConfig, source: str, given: dict[str, bool] | None = None) -> GcsConfig:
    """``cfg`` with the fleet sized by its robot config; a field ``given`` in the file
    that disagrees with the robot is refused (one line: file, field, value, the robot's n)."""
    from onboard.model.params import load_robot_config

    given = given or {}
    robot = resolve(cfg.robot_config)
    n = load_robot_config(robot).n_legs

    def refuse(field: str, value: object) -> ConfigError:
        return ConfigError(f"{source}: field '{field}' = {value!r}: the robot ({robot}) has n_legs = {n}")

    agents = list(cfg.agents) if given.get("agents") else list(range(n))
    if len(agents) != n or any(a >= n for a in agents):
        raise refuse("agents", cfg.agents)
    if given.get("teleop.n_legs") and cfg.teleop.n_legs != n:
        raise refuse("teleop.n_legs", cfg.teleop.n_legs)
    return msgspec.structs.replace(cfg, agents=agents, teleop=msgspec.structs.replace(cfg.teleop, n_legs=n))
