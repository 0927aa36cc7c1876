"""Physically consistent inertial estimates: pseudo-inertia maps and their projection (docs/physical.md).

A body's ten link parameters π_b = [m, m c_x, m c_y, m c_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]
(Pinocchio's ``toDynamicParameters`` order, Ī about the body frame's origin) are
physically consistent (some non-negative mass density realizes them) exactly when the
pseudo-inertia

    P(π_b) = [[½ tr(Ī) 1₃ − Ī,  h], [hᵀ, m]],   h = m c,

is positive definite (Wensing, Kim & Slotine, RA-L 2018, Thm. 1). P is linear in π_b and
a bijection between R¹⁰ and the symmetric 4×4 matrices, so with the metric
Q = MᵀM of its matrix M (π_b ↦ vec P), ‖π_b‖_Q = ‖P(π_b)‖_F, the Q-metric projection
onto {P ⪰ ε 1₄} is the Frobenius projection of P, in closed form: clip P's eigenvalues at ε.
An adaptation gain Γ_b = γ_b Q⁻¹ makes that metric the one of the Lyapunov functions
(3.22)/(4.18), so the projection cannot increase them (docs/physical.md).

This module holds the maps (:func:`pseudo_inertia`, :func:`parameters_of`,
:func:`metric`, :func:`body_gain`) and the compiled projection over every body of every
model of a flat controller state (:func:`project_bodies`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .errors import ConfigurationError, check_scalar

#: The default margin ε of {P ⪰ ε 1₄}: below the smallest pseudo-inertia eigenvalue of every
#: shipped and example-robot-data arm tried (the Panda's link 2: 8.6e-7).
EPS = 1e-8


def pseudo_inertia(pi) -> np.ndarray:
    """P(π_b) (…, 4, 4) of link parameters π_b (…, 10) (module doc; Wensing et al. 2018, eq. 9)."""
    pi = np.asarray(pi, dtype=float)
    if pi.shape[-1:] != (10,):
        raise ConfigurationError(f"pi: expected (..., 10) link parameters of a body, got shape {pi.shape}")
    m, h = pi[..., 0], pi[..., 1:4]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = (pi[..., k] for k in range(4, 10))
    half = 0.5 * (Ixx + Iyy + Izz)
    P = np.empty(pi.shape[:-1] + (4, 4))
    P[..., 0, 0], P[..., 1, 1], P[..., 2, 2], P[..., 3, 3] = half - Ixx, half - Iyy, half - Izz, m
    P[..., 0, 1] = P[..., 1, 0] = -Ixy
    P[..., 0, 2] = P[..., 2, 0] = -Ixz
    P[..., 1, 2] = P[..., 2, 1] = -Iyz
    P[..., :3, 3] = h
    P[..., 3, :3] = h
    return P


def parameters_of(P) -> np.ndarray:
    """π_b (…, 10) of a symmetric pseudo-inertia P (…, 4, 4): the inverse of :func:`pseudo_inertia`
    (Σ = P[:3, :3] gives Ī = tr(Σ) 1₃ − Σ, as tr Σ = ½ tr Ī)."""
    P = np.asarray(P, dtype=float)
    if P.shape[-2:] != (4, 4):
        raise ConfigurationError(f"P: expected (..., 4, 4) pseudo-inertias, got shape {P.shape}")
    S = 0.5 * (P + np.swapaxes(P, -1, -2))
    tr = S[..., 0, 0] + S[..., 1, 1] + S[..., 2, 2]
    out = np.empty(P.shape[:-2] + (10,))
    out[..., 0], out[..., 1:4] = S[..., 3, 3], S[..., :3, 3]
    out[..., 4], out[..., 6], out[..., 9] = tr - S[..., 0, 0], tr - S[..., 1, 1], tr - S[..., 2, 2]
    out[..., 5], out[..., 7], out[..., 8] = -S[..., 0, 1], -S[..., 0, 2], -S[..., 1, 2]
    return out


def metric() -> np.ndarray:
    """Q = MᵀM (10, 10): ‖P(π_b)‖_F² = π_bᵀ Q π_b for every π_b (module doc). Positive
    definite (P is a bijection); it couples only Ixx, Iyy, Izz (Σ's diagonal)."""
    M = pseudo_inertia(np.eye(10)).reshape(10, 16)  # row k: vec P(e_k)
    return M @ M.T


def body_gain(gamma: float) -> np.ndarray:
    """Γ_b = γ Q⁻¹ (10, 10): the gain of one body's θ_D entries whose metric Γ_b⁻¹ is the
    Frobenius one of its pseudo-inertia, scaled by 1/γ (docs/physical.md)."""
    gamma = check_scalar(gamma, "gamma (adaptation gain of a body)", positive=True)
    return gamma * np.linalg.inv(metric())


def margin(value, name: str) -> float | None:
    """ε of a ``physical`` option: None for False/None (off), :data:`EPS` for True, else a
    checked ε > 0 (``name`` says which option is wrong)."""
    if value is False or value is None:
        return None
    return EPS if value is True else check_scalar(value, f"{name} (ε of P ⪰ ε·1)", positive=True)


def link_gain(G, bodies: int, where: str) -> np.ndarray:
    """A gain on link parameters (10 per body) as blockdiag(γ_b Q⁻¹) over the bodies: the
    form whose metric Γ⁻¹ makes :func:`project_bodies` the projection in the metric of the
    Lyapunov functions (docs/physical.md). A block that is a constant diagonal γ_b 1₁₀ is
    read as γ_b Q⁻¹; one that is already :func:`body_gain` (γ_b) is kept; anything else
    (another diagonal, a coupling between bodies) is refused, naming ``where``."""
    G = np.asarray(G, dtype=float)
    if G.shape != (10 * bodies, 10 * bodies):
        raise ConfigurationError(f"{where}: expected a ({10 * bodies}, {10 * bodies}) gain on the link parameters of "
                                 f"{bodies} bodies, got shape {G.shape}")
    out = np.zeros_like(G)
    unit = body_gain(1.0)
    for b in range(bodies):
        sl = slice(10 * b, 10 * b + 10)
        block, d = G[sl, sl], np.diag(G[sl, sl])
        off = G[sl].copy()
        off[:, sl] = 0.0
        if np.any(off != 0.0):
            raise ConfigurationError(f"{where}: couples body {b + 1} with another body; physically consistent "
                                     "adaptation takes a gain per body, γ_b Q⁻¹ (docs/physical.md)")
        if np.all(block == np.diag(d)) and np.all(d == d[0]):
            out[sl, sl] = body_gain(d[0])
        else:
            gamma = block[0, 0] / unit[0, 0]
            if not (gamma > 0 and np.allclose(block, gamma * unit, rtol=1e-12, atol=0.0)):
                raise ConfigurationError(
                    f"{where}: body {b + 1}: physically consistent adaptation expects a scalar γ_b times identity "
                    "(applied as γ_b Q⁻¹) or mmac.physical.body_gain(γ_b) itself (docs/physical.md)")
            out[sl, sl] = block
    return out


def lambda_min(theta_D, bodies: int | None = None) -> np.ndarray:
    """λ_min of each body's pseudo-inertia for θ_D (…, 10 b) laid out body by body (a
    parametrization with ``D="links"``): (…, b)."""
    theta_D = np.asarray(theta_D, dtype=float)
    b = theta_D.shape[-1] // 10 if bodies is None else bodies
    if theta_D.shape[-1] != 10 * b:
        raise ConfigurationError(f"theta_D: expected 10 link parameters per body ({10 * b}), got {theta_D.shape[-1]}")
    P = pseudo_inertia(theta_D.reshape(theta_D.shape[:-1] + (b, 10)))
    return np.linalg.eigvalsh(P)[..., 0]


def link_estimate(par, theta_D, combinations) -> np.ndarray:
    """θ_D in link parameters (``par`` built with ``D="links"``) for an estimate ``theta_D`` given
    in the D combinations of ``combinations`` (another parametrization of the same arm): the
    URDF's link parameters changed least (Euclidean) so that the combinations take the
    given values, π = π_URDF + B⁺ (θ_D − B π_URDF). Not necessarily consistent: the
    controller projects it (docs/physical.md)."""
    if par.theta_D_bodies is None:
        raise ConfigurationError("link_estimate: par must have θ_D in link parameters (parametrize(robot, D=\"links\"))")
    cols = par.blocks["D"].cols
    B = combinations.blocks["D"].beta[:, cols]
    theta_D = np.asarray(theta_D, dtype=float)
    if theta_D.shape != (B.shape[0],):
        raise ConfigurationError(f"theta_D: expected {B.shape[0]} combinations, got shape {theta_D.shape}")
    pi = par.theta_D
    return pi + np.linalg.pinv(B) @ (theta_D - B @ pi)


def thesis_controller(case: str = "I", scheme: str = "multiple", *, robot=None, dt: float = 1e-3, eps: float = EPS):
    """The thesis scenario's controller (:func:`mmac.thesis.controller`) with physically
    consistent θ_D instead of the box (3.51): θ_D in link parameters, each model's θ_D(0)
    from its thesis combinations by :func:`link_estimate` (then projected), Γ_D = 0.1 Q⁻¹ per
    body (the thesis's Γ_D = 0.1 as γ_b); everything else the thesis's."""
    import warnings

    from . import thesis as th
    from .control import AdaptiveController, AdaptiveModel
    from .robot import load_robot

    robot = load_robot("thesis_2link") if robot is None else robot
    par, combos = th.parametrization(robot, D="links"), th.parametrization(robot)
    models = [AdaptiveModel(mo.theta, link_estimate(par, mo.theta_D, combos), mo.theta_C, s_hat=mo.s_hat, K0=mo.K0,
                            Lambda1=mo.Lambda1, Gamma=mo.Gamma, Gamma_D=mo.Gamma_D, Gamma_C=mo.Gamma_C)
              for mo in th.models(case, scheme)]
    with warnings.catch_warnings():  # θ_D(0) of models 1 and 2 is not consistent: projected, as the box clips it
        warnings.filterwarnings("ignore", message="model .* not physically consistent")
        return AdaptiveController(par, models, Lambda=th.LAMBDA, theta_D_physical=eps, lam=th.LAM, T_min=th.T_MIN, dt=dt,
                                  trajectory=th.trajectory(case))


def thesis_runs(*, t_final: float = 20.0, dt: float = 1e-3) -> dict:
    """The runs :func:`mmac.thesis.claims` reads ({(case, scheme): result}), with
    :func:`thesis_controller`: the thesis's claims under physically consistent θ_D."""
    from . import thesis as th
    from .robot import load_robot
    from .simulation import simulate

    robot = load_robot("thesis_2link")
    runs = {}
    for case, scheme in th.RUNS:
        ctrl = thesis_controller(case, scheme, robot=robot, dt=dt)
        runs[(case, scheme)] = simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=t_final, dt=dt,
                                        info={"case": case, "scheme": scheme})
    return runs


@njit(cache=True, error_model="numpy")
def _positive_definite(P, shift):
    """Whether P − shift·1₄ is positive definite: a 4×4 Cholesky, its pivots all > 0."""
    L = np.zeros((4, 4))
    for j in range(4):
        d = P[j, j] - shift
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, 4):
            acc = P[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return True


@njit(cache=True, error_model="numpy")
def project_bodies(x, offsets, eps):
    """Project every body's link parameters in the flat state x onto {P ⪰ ε 1₄}, in place.

    ``offsets`` (k,): where each body's ten parameters start in x. A body with P − (ε/2) 1₄
    positive definite (a Cholesky, about 0.1 µs) is left as it is; any other gets the
    Frobenius projection of P onto {P ⪰ ε 1₄}: P = V diag(w) Vᵀ → V diag(max(w, ε)) Vᵀ
    (Higham 1988; the Q-metric projection of π_b, module doc). So after the call every
    body has λ_min(P) ≥ ε/2, and a projected one exactly ε (to round-off): the check at
    ε/2 keeps round-off from projecting it again at every call. Returns how many bodies
    were projected.
    """
    P = np.empty((4, 4))
    count = 0
    for o in offsets:
        m, hx, hy, hz = x[o], x[o + 1], x[o + 2], x[o + 3]
        Ixx, Ixy, Iyy, Ixz, Iyz, Izz = x[o + 4], x[o + 5], x[o + 6], x[o + 7], x[o + 8], x[o + 9]
        half = 0.5 * (Ixx + Iyy + Izz)
        P[0, 0], P[1, 1], P[2, 2], P[3, 3] = half - Ixx, half - Iyy, half - Izz, m
        P[0, 1] = P[1, 0] = -Ixy
        P[0, 2] = P[2, 0] = -Ixz
        P[1, 2] = P[2, 1] = -Iyz
        P[0, 3] = P[3, 0] = hx
        P[1, 3] = P[3, 1] = hy
        P[2, 3] = P[3, 2] = hz
        if _positive_definite(P, 0.5 * eps):
            continue
        w, V = np.linalg.eigh(P)
        for k in range(4):
            w[k] = max(w[k], eps)
        R = (V * w) @ V.T
        tr = R[0, 0] + R[1, 1] + R[2, 2]
        x[o], x[o + 1], x[o + 2], x[o + 3] = R[3, 3], 0.5 * (R[0, 3] + R[3, 0]), 0.5 * (R[1, 3] + R[3, 1]), 0.5 * (R[2, 3] + R[3, 2])
        x[o + 4], x[o + 6], x[o + 9] = tr - R[0, 0], tr - R[1, 1], tr - R[2, 2]
        x[o + 5], x[o + 7], x[o + 8] = -0.5 * (R[0, 1] + R[1, 0]), -0.5 * (R[0, 2] + R[2, 0]), -0.5 * (R[1, 2] + R[2, 1])
        count += 1
    return count


__all__ = ["EPS", "body_gain", "lambda_min", "link_estimate", "link_gain", "margin", "metric", "parameters_of", "project_bodies", "pseudo_inertia",
           "thesis_controller", "thesis_runs"]
