"""YAML scenarios with pass/fail criteria (``config/scenarios/*.yaml``).

Implemented kinds: ``hover`` (take off, climb, hold a flat configuration;
criteria on the RMS errors of roll, pitch, mean leg angle and position after
``after_s``). Flown in lockstep by the centralized ground-truth controller
(the decentralized C/NC controllers of ``onboard/control`` are to be wired
in the same place).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import msgspec

from onboard.configfile import FieldError, check_finite, load
from onboard.model import FPRModel
from sitl.autopilot.autopilot import Autopilot
from sitl.config import SitlConfig
from sitl.lockstep import Simulation
from sitl.plant.plant import Plant
from sitl.scenarios.hover import fly_hover

__all__ = ["Criteria", "Scenario", "CriterionResult", "ScenarioResult", "load_scenario", "run_scenario"]


class Criteria(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Upper limits on RMS errors measured after ``after_s`` (absent: not checked)."""

    after_s: float = 6.0
    roll_rmse_deg: float | None = None
    pitch_rmse_deg: float | None = None
    mean_theta_rmse_deg: float | None = None
    position_rmse_m: float | None = None

    def __post_init__(self) -> None:
        for f in self.__struct_fields__:
            v = getattr(self, f)
            if v is not None:
                check_finite(f, v)
                if v < 0:
                    raise FieldError(f, v, "must be >= 0")


class Scenario(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    name: str
    kind: Literal["hover"] = "hover"
    duration_s: float = 12.0
    theta_deg: float = 45.0  #: leg angle on the ground and in the air
    climb_m: float = 0.6
    climb_time_s: float = 4.0
    joint_offset: bool | None = None  #: override physics.joint_offset
    criteria: Criteria = msgspec.field(default_factory=Criteria)

    def __post_init__(self) -> None:
        check_finite("duration_s", self.duration_s)
        if not self.duration_s > self.criteria.after_s:
            raise FieldError("duration_s", self.duration_s, f"must exceed criteria.after_s = {self.criteria.after_s}")
        if not 5.0 <= self.theta_deg <= 85.0:
            raise FieldError("theta_deg", self.theta_deg, "must be in [5, 85]")


class CriterionResult(msgspec.Struct, frozen=True):
    name: str
    value: float
    limit: float
    passed: bool


class ScenarioResult(msgspec.Struct, frozen=True):
    name: str
    passed: bool
    armed: bool
    criteria: list[CriterionResult]
    rmse: dict[str, float]


def load_scenario(path: str | Path) -> Scenario:
    return load(path, Scenario)


def run_scenario(sc: Scenario, model: FPRModel, cfg: SitlConfig) -> ScenarioResult:
    if sc.joint_offset is not None:
        cfg = msgspec.structs.replace(cfg, physics=msgspec.structs.replace(cfg.physics, joint_offset=sc.joint_offset))
    plant = Plant(model.params, cfg)
    plant.reset_flat(sc.theta_deg)
    aps = [Autopilot(i, model.params, cfg) for i in range(model.n)]
    sim = Simulation(plant, aps, cfg.autopilot.rate_hz)
    res = fly_hover(
        sim, aps, model, duration_s=sc.duration_s, theta_deg=sc.theta_deg, climb_m=sc.climb_m,
        climb_time_s=sc.climb_time_s,
    )
    rmse = res.rmse(sc.criteria.after_s)
    out = []
    for key, lim in (
        ("roll_deg", sc.criteria.roll_rmse_deg),
        ("pitch_deg", sc.criteria.pitch_rmse_deg),
        ("mean_theta_deg", sc.criteria.mean_theta_rmse_deg),
        ("position_m", sc.criteria.position_rmse_m),
    ):
        if lim is not None:
            out.append(CriterionResult(f"{key} rmse", rmse[key], lim, rmse[key] <= lim))
    passed = res.armed_ok and all(c.passed for c in out)
    return ScenarioResult(sc.name, passed, res.armed_ok, out, rmse)
