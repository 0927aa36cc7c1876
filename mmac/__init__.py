"""mmac: adaptive multiple-model switching control of robot manipulators.

The public API is what this module re-exports:

- robots: :func:`load_robot`, :class:`Robot`, :func:`available_robots`
- parameters: :func:`parametrize`, :class:`Parametrization`, :class:`StepRegressors`,
  :func:`certify_inertia_box` (Assumption 3.1)
- control (:mod:`mmac.control`): :class:`Controller` (the interface of every law),
  :class:`AdaptiveController`, :class:`AdaptiveModel`, :class:`NominalController`,
  the selection rules :class:`Switching` (4.17) and :class:`SoftMin`, :class:`Signal`
- workspaces: :class:`Workspace` (``par.create_workspace()``)
- trajectories: :class:`SetPoint`, :class:`Sinusoid`, :class:`MinimumJerk`
- simulation: :func:`simulate`, :class:`SimulationResult`, :func:`load_result`
- the thesis: :mod:`mmac.thesis` (parametrization, scenarios, claims)
- files and views: :mod:`mmac.config` (TOML runs), :mod:`mmac.plots`, :mod:`mmac.replay`
- errors: :class:`MmacError` and its subclasses
"""

from .certificate import InertiaCertificate, certify_inertia_box
from .control import (
    AdaptiveController,
    AdaptiveModel,
    Controller,
    ControllerState,
    NominalController,
    SelectionRule,
    Signal,
    SoftMin,
    Switch,
    Switching,
    TrackingController,
)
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
from .workspace import Workspace
from . import config, plots, replay, thesis  # noqa: E402  (need the names above)
from .sweep import sweep  # noqa: E402  (mmac.sweep(...): the function; the module is mmac.sweep in sys.modules)

__all__ = [
    "AdaptiveController",
    "AdaptiveModel",
    "ConfigurationError",
    "Controller",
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
    "SelectionRule",
    "Signal",
    "SimulationResult",
    "Sinusoid",
    "SoftMin",
    "StepRegressors",
    "Switch",
    "Switching",
    "TrackingController",
    "UnknownRobotError",
    "URDFError",
    "Workspace",
    "available_robots",
    "certify_inertia_box",
    "config",
    "load_result",
    "load_robot",
    "parametrize",
    "plots",
    "replay",
    "simulate",
    "sweep",
    "thesis",
]
