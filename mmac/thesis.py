"""The thesis's own parametrization and simulation scenarios (Ch. 3.4, 4.5; SPEC §5).

The thesis arm ships as ``robots/thesis_2link.urdf`` (``load_robot("thesis_2link")``).
Its parameter vectors (3.46), (3.48), (3.49) are *declared* here as linear
combinations of Pinocchio's link parameters (inertia about the joint origin
``Izz``, first moment ``mx = m·lc``, mass ``m``); no formula of the dynamics is
written by hand: :func:`mmac.parametrize` derives Y, Y_D, Y_C from Pinocchio and
checks that the declaration parametrizes it exactly.

    θ*   = [m1 lc1² + m2 l1² + m2 lc2² + I1 + I2,  m2 lc2² + I2,  m2 l1 lc2,
            (m1 lc1 + m2 l1) g,  m2 lc2 g]                          (3.46)
         = [Izz1 + l1² m2 + Izz2,  Izz2,  l1 mx2,  g (mx1 + l1 m2),  g mx2]
    θ_D* = θ*[0:3]  (3.49),   θ_C* = [l1 mx2]  (3.48)
"""

from __future__ import annotations

import numpy as np

from .errors import ParametrizationError
from .parametrization import Parametrization, parametrize
from .robot import Robot


def _arm_constants(robot: Robot) -> tuple[str, str, float, float]:
    """(link 1, link 2, l1, g) of a planar 2R arm, read off the Pinocchio model."""
    if robot.nv != 2 or any(j.kind == "prismatic" for j in robot.joints):
        raise ParametrizationError(f"the thesis parametrization needs a 2-link revolute arm, got {robot!r}")
    model = robot.model
    l1 = float(np.linalg.norm(model.jointPlacements[2].translation))
    g = float(np.linalg.norm(model.gravity.linear))
    link1, link2 = robot.link_names
    return link1, link2, l1, g


def parametrization(robot: Robot) -> Parametrization:
    """θ*, θ_D*, θ_C* of (3.46), (3.48), (3.49) and their regressors (3.47)–(3.49).

    Declared: each link's centre of mass lies on its axis (``my``, ``mz`` zero); the
    other link parameters do not enter the planar dynamics. On the shipped URDF this
    gives θ* = [0.3353, 0.0127, 0.0122, 11.5078, 0.4596] (3.50).
    """
    a, b, l1, g = _arm_constants(robot)
    theta_D = {
        "theta1": {f"{a}.Izz": 1.0, f"{b}.m": l1**2, f"{b}.Izz": 1.0},
        "theta2": {f"{b}.Izz": 1.0},
        "theta3": {f"{b}.mx": l1},
    }
    return parametrize(
        robot,
        zero=(f"{a}.my", f"{a}.mz", f"{b}.my", f"{b}.mz"),
        inertial=theta_D,
        gravity={"theta4": {f"{a}.mx": g, f"{b}.m": g * l1}, "theta5": {f"{b}.mx": g}},
        D={f"theta_D{k + 1}": c for k, c in enumerate(theta_D.values())},
        C={"theta_C": {f"{b}.mx": l1}},
    )
