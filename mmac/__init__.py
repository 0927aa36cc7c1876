"""mmac: adaptive multiple-model switching control of robot manipulators.

The public API is what this module re-exports:

- robots: :func:`load_robot`, :class:`Robot`, :func:`available_robots`
- parameters: :func:`parametrize`, :class:`Parametrization`, :class:`StepRegressors`,
  :func:`certify_inertia_box` (Assumption 3.1)
- control (:mod:`mmac.control`): :class:`Controller` (the interface of every law),
  :class:`AdaptiveController`, :class:`AdaptiveModel`, :class:`NominalController`,
  the selection rules :class:`Switching` (4.17) and :class:`SoftMin`, :class:`Signal`;
  the baselines :class:`ComputedTorque`, :class:`PDPlusGravity`, :class:`SlotineLi`,
  :class:`CompositeAdaptive`
  the comparison schemes :class:`CilizNarendraController` (Ciliz & Narendra 1996) and
  :class:`SecondLevelController` (Han & Narendra 2012); :func:`model_grid` (a grid of
  initial estimates × gains, :class:`ModelGrid`)
- workspaces: :class:`Workspace` (``par.create_workspace()``)
- trajectories: :class:`SetPoint`, :class:`Sinusoid`, :class:`MinimumJerk`
- simulation: :func:`simulate`, :class:`SimulationResult`, :func:`load_result`
- the thesis: :mod:`mmac.thesis` (parametrization, scenarios, claims)
- payloads: :func:`payload_parametrization`, :func:`payload_box` (:mod:`mmac.payload`)
- files and views: :mod:`mmac.config` (TOML runs), :mod:`mmac.compare` (``mmac compare``), :mod:`mmac.plots`,
  :mod:`mmac.replay`
- errors: :class:`MmacError` and its subclasses
"""

from . import compare, config, payload, plots, replay, thesis
from .certificate import InertiaCertificate, certify_inertia_box
from .control import (
    AdaptiveController,
    AdaptiveModel,
    CilizNarendraController,
    CompositeAdaptive,
    ComputedTorque,
    Controller,
    ControllerState,
    NominalController,
    PDPlusGravity,
    SecondLevelController,
    SelectionRule,
    Signal,
    SlotineLi,
    SoftMin,
    Switch,
    Switching,
    TrackingController,
)
from .errors import (
    ConfigurationError,
    Diverged,
    MmacError,
    ParametrizationError,
    RobotDescriptionError,
    ShapeError,
    SimulationError,
    TimingError,
    UnknownRobotError,
    URDFError,
)
from .model_grid import ModelGrid, model_grid
from .parametrization import Parametrization, StepRegressors, parametrize
from .payload import payload_box, payload_parametrization
from .plant import Friction, Noise, Payload, PlantEvent
from .results import SimulationResult, load_result
from .robot import Robot, available_robots, load_robot
from .simulation import simulate
from .sweeps import sweep
from .trajectories import MinimumJerk, SetPoint, Sinusoid
from .workspace import Workspace

__all__ = [
    "AdaptiveController",
    "AdaptiveModel",
    "CompositeAdaptive",
    "ComputedTorque",
    "CilizNarendraController",
    "ConfigurationError",
    "Controller",
    "ControllerState",
    "InertiaCertificate",
    "MinimumJerk",
    "MmacError",
    "ModelGrid",
    "NominalController",
    "PDPlusGravity",
    "SecondLevelController",
    "ParametrizationError",
    "Parametrization",
    "Robot",
    "SetPoint",
    "ShapeError",
    "SimulationError",
    "TimingError",
    "Diverged",
    "Friction",
    "Noise",
    "Payload",
    "PlantEvent",
    "RobotDescriptionError",
    "SelectionRule",
    "Signal",
    "SlotineLi",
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
    "compare",
    "config",
    "load_result",
    "load_robot",
    "model_grid",
    "parametrize",
    "payload",
    "payload_box",
    "payload_parametrization",
    "plots",
    "replay",
    "simulate",
    "sweep",
    "thesis",
]
