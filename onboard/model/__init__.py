"""Pure-numpy model of the Flying Parallel Robot (thesis chapter 2)."""

from onboard.model.model import FPRModel, ModelTerms
from onboard.model.params import RobotConfig, RobotParams, load_robot, load_robot_config
from onboard.model.state import StateError, make_nu, make_q

__all__ = [
    "FPRModel",
    "ModelTerms",
    "RobotConfig",
    "RobotParams",
    "StateError",
    "load_robot",
    "load_robot_config",
    "make_nu",
    "make_q",
]
