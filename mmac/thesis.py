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

from .errors import ConfigurationError, ParametrizationError
from .parametrization import Parametrization, parametrize
from .robot import Robot, load_robot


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


# ============================================================================ scenarios
#: Gains of every thesis run (Ch. 3.4; "K_d" in the text is K0, SPEC §6).
GAINS = dict(K0=1.0, Lambda1=0.8, Gamma=10.0, Gamma_D=0.1, Gamma_C=0.1)
LAMBDA = 1.0
#: Projection box (3.51) on θ_D.
THETA_D_BOUNDS = (np.array([0.28, 0.0125, 0.0085]), np.array([0.55, 0.0410, 0.0125]))
Q0 = np.array([np.pi / 6, np.pi / 3])
DQ0 = np.array([np.pi / 4, np.pi / 4])
S_HAT0 = np.array([1.0, 1.0])  # "ṡ1(0) = 1" in Ch. 3.4 is ŝ1(0) = 1 (SPEC §6)
LAM = 0.5  # λ of the cost (4.16), Ch. 4.5
T_MIN = 0.5  # dwell time, Ch. 4.5

#: Initial estimates (θ(0), θ_D(0), θ_C(0)) of the models (SPEC §5 table; the text's
#: model 2 of Cases I/II is garbled and model 3's "θ_D3(0) = 0.012" in the θ list is θ3(0)).
MODELS = {
    1: ([0.3, 0.01, 0.01, 10.0, 1.0], [0.01, 0.01, 0.01], [0.01]),
    2: ([0.1, 1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0]),
    "2-III": ([1.0, 1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0]),
    3: ([0.35, 0.013, 0.012, 11.0, 0.5], [0.35, 0.013, 0.012], [0.012]),
}
CASES = ("I", "II", "III")
SCHEMES = ("single", "multiple")


def trajectory(case: str):
    """Case I: set point q_d = [π, π/2]; Cases II and III: q_d = [π/3 + sin t, π/6 + cos t]."""
    from .trajectories import SetPoint, Sinusoid

    if case == "I":
        return SetPoint([np.pi, np.pi / 2])
    if case in ("II", "III"):
        return Sinusoid([np.pi / 3, np.pi / 6], [1.0, 1.0], 1.0, [0.0, np.pi / 2])
    raise ConfigurationError(f"case must be one of {CASES}, got {case!r}")


def models(case: str, scheme: str):
    """The AdaptiveModel list of a scenario: model 1 alone (single), or models 1, 2, 3."""
    from .controller import AdaptiveModel

    if scheme not in SCHEMES:
        raise ConfigurationError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    keys = [1] if scheme == "single" else [1, "2-III" if case == "III" else 2, 3]
    return [AdaptiveModel(*MODELS[k], s_hat=S_HAT0, **GAINS) for k in keys]


def controller(case: str = "I", scheme: str = "multiple", *, robot: Robot | None = None, dt: float = 1e-3,
               lam: float = LAM, T_min: float = T_MIN, eps0: float = 0.0):
    """The thesis controller of a scenario (SPEC §5), bound to its trajectory."""
    import warnings

    from .controller import AdaptiveController

    robot = load_robot("thesis_2link") if robot is None else robot
    with warnings.catch_warnings():
        # θ_D(0) of models 1 and 2 lie outside (3.51): clipped by convention (SPEC §5)
        warnings.filterwarnings("ignore", message="model .* outside its projection box")
        return AdaptiveController(
            parametrization(robot), models(case, scheme), Lambda=LAMBDA, theta_D_bounds=THETA_D_BOUNDS,
            lam=lam, T_min=T_min, eps0=eps0, dt=dt, trajectory=trajectory(case),
        )


def run(case: str = "I", scheme: str = "multiple", *, t_final: float = 20.0, dt: float = 1e-3, method: str = "rk4",
        lam: float = LAM, T_min: float = T_MIN, eps0: float = 0.0, plant: Robot | None = None, save_path=None):
    """Simulate a thesis scenario: Case "I", "II" or "III" with the "single" or "multiple" scheme.

    Every setting is the thesis's (SPEC §5) unless overridden: the plant (default the
    shipped arm itself), the control period/RK4 step ``dt``, the horizon ``t_final``,
    the integration ``method``, and the switching settings ``lam``, ``T_min``, ``eps0``.
    """
    from .simulate import simulate

    if case not in CASES:
        raise ConfigurationError(f"case must be one of {CASES}, got {case!r}")
    robot = load_robot("thesis_2link")
    ctrl = controller(case, scheme, robot=robot, dt=dt, lam=lam, T_min=T_min, eps0=eps0)
    result = simulate(plant or robot, ctrl, ctrl.trajectory, Q0, DQ0, t_final=t_final, dt=dt, method=method, save_path=save_path)
    result.info.update(case=case, scheme=scheme)
    return result
