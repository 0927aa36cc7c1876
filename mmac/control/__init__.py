"""Control laws, one file each, on the public interface :class:`Controller` (base.py).

- base.py: :class:`Controller`, :class:`Signal`, the real-time loop;
- tracking.py: :class:`TrackingController`, a law on a parametrization with the
  signals (3.1);
- nominal.py: :class:`NominalController` (3.5);
- computed_torque.py: :class:`ComputedTorque` (2.7)–(2.8) and :class:`PDPlusGravity`;
- slotine_li.py: :class:`SlotineLi`; composite.py: :class:`CompositeAdaptive` (Slotine & Li
  1989); baselines.py: what these baselines share (docs/baselines.md);
- ciliz_narendra.py: :class:`CilizNarendraController` (Ciliz & Narendra 1996, thesis Ch. 2.4.2);
- second_level.py: :class:`SecondLevelController` (Han & Narendra 2012) over the thesis's models;
- adaptive.py: :class:`AdaptiveController`, the thesis's N-model scheme (Ch. 3, 4);
- switching.py: the selection rules (4.17) that make the applied torque of N models;
- kernels.py, linalg.py, step.py: the compiled equations of the adaptive models and
  the compiled step that evaluates them all at once;
- gains.py: checks of gains and projection boxes.

Adding a controller is one new file here that subclasses :class:`Controller` (or
:class:`TrackingController`); see docs/architecture.md.
"""

from .adaptive import AdaptiveController, AdaptiveModel, ControllerState
from .base import Controller, LoopState, Signal
from .ciliz_narendra import CilizNarendraController
from .composite import CompositeAdaptive
from .computed_torque import ComputedTorque, PDPlusGravity
from .nominal import NominalController
from .second_level import SecondLevelController
from .slotine_li import SlotineLi
from .switching import SelectionRule, SoftMin, Switch, Switching
from .tracking import TrackingController

__all__ = [
    "AdaptiveController",
    "AdaptiveModel",
    "CompositeAdaptive",
    "ComputedTorque",
    "CilizNarendraController",
    "Controller",
    "ControllerState",
    "LoopState",
    "NominalController",
    "PDPlusGravity",
    "SecondLevelController",
    "SelectionRule",
    "Signal",
    "SlotineLi",
    "SoftMin",
    "Switch",
    "Switching",
    "TrackingController",
]
