"""mmac: adaptive multiple-model switching control of robot manipulators.

The public API is what this module re-exports.
"""

from .errors import (
    ConfigurationError,
    MmacError,
    ParametrizationError,
    ShapeError,
    SimulationError,
    UnknownRobotError,
    URDFError,
)
from .parametrization import Parametrization, StepRegressors, parametrize
from .robot import Robot, available_robots, load_robot

__all__ = [
    "ConfigurationError",
    "MmacError",
    "ParametrizationError",
    "Parametrization",
    "Robot",
    "ShapeError",
    "SimulationError",
    "StepRegressors",
    "UnknownRobotError",
    "URDFError",
    "available_robots",
    "load_robot",
    "parametrize",
]
