"""Ground-station configuration: ``config/gcs.yaml`` as one typed Struct."""

from __future__ import annotations

from pathlib import Path

import msgspec

from onboard.bus.session import BusConfig
from onboard.configfile import FieldError, check_finite, load

from .health import HealthBounds
from .recorder import RecorderConfig
from .teleop.config import GamepadMapping, KeyboardMapping, TeleopConfig

__all__ = ["EnvelopeSettings", "FleetSettings", "GcsConfig", "load_gcs_config"]


class _S(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    pass


class EnvelopeSettings(_S):
    enabled: bool = True
    #: capacity margin ζ threshold [N] (onboard.wrench.capacity_margin; paper 5.1: crash at 0).
    #: 6 N: in SITL the thesis robot loses control at ζ = 3.4–4 N already
    #: (tests/gcs/test_envelope_sitl.py), so 1.5x that.
    threshold: float = 6.0
    margin: str = "zeta"  # zeta | zeta_f | zeta_tau
    robot: str = "config/robot.yaml"

    def __post_init__(self) -> None:
        check_finite("threshold", self.threshold)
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


class GcsConfig(_S):
    #: the zenoh bus, same Struct as the agents' ``bus:`` (onboard.bus.session.BusConfig);
    #: the GCS listens on the endpoint the agents' configs connect to
    bus: BusConfig = msgspec.field(default_factory=lambda: BusConfig(listen=["tcp/127.0.0.1:7447"]))
    #: agent indices expected in the fleet (0-based leg index)
    agents: list[int] = msgspec.field(default_factory=lambda: [0, 1, 2])
    teleop: TeleopConfig = TeleopConfig()
    gamepad: GamepadMapping = msgspec.field(default_factory=GamepadMapping)
    keyboard: KeyboardMapping = msgspec.field(default_factory=KeyboardMapping)
    recorder: RecorderConfig = RecorderConfig()
    record: bool = True
    health: HealthBounds = HealthBounds()
    envelope: EnvelopeSettings = EnvelopeSettings()
    fleet: FleetSettings = FleetSettings()

    @property
    def robot(self) -> str:
        return self.bus.robot

    def __post_init__(self) -> None:
        if len(set(self.agents)) != len(self.agents) or any(a < 0 for a in self.agents):
            raise FieldError("agents", self.agents, "must be distinct indices >= 0")
        if len(self.agents) != self.teleop.n_legs:
            raise FieldError("teleop.n_legs", self.teleop.n_legs, f"must equal the number of agents ({len(self.agents)})")


def load_gcs_config(path: str | Path) -> GcsConfig:
    return load(path, GcsConfig)
