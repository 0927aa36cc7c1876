"""mmac: adaptive multiple-model switching control of robot manipulators.

The public API is what this module re-exports:

- robots: :func:`load_robot`, :class:`Robot`, :func:`available_robots`
- parameters: :func:`parametrize`, :class:`Parametrization`, :class:`StepRegressors`,
  :func:`certify_inertia_box` (Assumption 3.1)
- control: :class:`AdaptiveController`, :class:`AdaptiveModel`, :class:`NominalController`
- trajectories: :class:`SetPoint`, :class:`Sinusoid`, :class:`MinimumJerk`
- simulation: :func:`simulate`, :class:`SimulationResult`, :func:`load_result`
- the thesis: :mod:`mmac.thesis` (parametrization, scenarios, claims)
- errors: :class:`MmacError` and its subclasses
"""

from .certificate import InertiaCertificate, certify_inertia_box
from .controller import AdaptiveController, AdaptiveModel, ControllerState, NominalController
from .errors import (
    ConfigurationError,
    MmacError,
    ParametrizationError,
    ShapeError,
    SimulationError,
    Diverged,
    RobotDescriptionError,
    UnknownRobotError,
    URDFError,
)
from .parametrization import Parametrization, StepRegressors, parametrize
from .results import SimulationResult, load_result
from .robot import Robot, available_robots, load_robot
from .simulation import simulate
from .trajectories import MinimumJerk, SetPoint, Sinusoid
from . import thesis  # noqa: E402  (needs the names above)

__all__ = [
    "AdaptiveController",
    "AdaptiveModel",
    "ConfigurationError",
    "ControllerState",
    "InertiaCertificate",
    "MinimumJerk",
    "MmacError",
    "NominalController",
    "ParametrizationError",
    "Parametrization",
    "Robot",
    "SetPoint",
    "ShapeError",
    "SimulationError",
    "Diverged",
    "RobotDescriptionError",
    "SimulationResult",
    "Sinusoid",
    "StepRegressors",
    "UnknownRobotError",
    "URDFError",
    "available_robots",
    "certify_inertia_box",
    "load_result",
    "load_robot",
    "parametrize",
    "simulate",
    "thesis",
]
