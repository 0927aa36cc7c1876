"""The compiled step of the adaptive models: every model's equations in one numba call.

:func:`adaptive_step` evaluates, once the step's Pinocchio calls have filled the
workspace (:meth:`mmac.workspace.Workspace.fill`), the signals (3.1), the polarization,
W_in (3.3), and every model's (4.13), (4.1), (4.9)–(4.11) and (4.16)
(:mod:`mmac.control.kernels`), in link-parameter space. Its constants travel as one
numba structref (:class:`StepConstants`, each argument costs about 50 ns to pass), held
with the workspace they point into by a :class:`StepBinding`.
"""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numba
import numpy as np
from numba import njit, types
from numba.experimental import structref

from ..regressors import polarized
from ..workspace import inertial_regressor
from .kernels import (
    adaptive_laws,
    block_ranges,
    candidate_controls,
    cost_rate,
    friction_terms,
    link_parameters,
    predictor,
    signals_into,
    upper_rows,
)
from .linalg import matmul_t, matvec


@njit(inline="always")
def _clipped(v, lo, hi, r):
    """v clipped to [lo[r], hi[r]], or v if the box is empty."""
    return min(max(v, lo[r]), hi[r]) if lo.shape[0] > 0 else v


@njit(cache=True, error_model="numpy")
def adams_bashforth(x, h, f, f_prev, lo, hi):
    """The real-time loop's state update (:meth:`mmac.Controller.update`) in place, clipped to
    [lo, hi] (empty: not): x ← x + h (3/2 f − 1/2 f_prev), or x + h f (Euler) if f_prev
    is empty. (In place: a compiled function's returned array costs about 0.3 µs.)"""
    for r in range(x.shape[0]):
        x[r] = _clipped(x[r] + h * f[r] if f_prev.shape[0] == 0 else x[r] + h * (1.5 * f[r] - 0.5 * f_prev[r]), lo, hi, r)


@njit(cache=True, error_model="numpy")
def rk4_stage(x, h, k, out):
    """An RK stage's state out ← x + h k (:meth:`mmac.Controller.update`, ``integrator="rk4"``)."""
    for r in range(x.shape[0]):
        out[r] = x[r] + h * k[r]


@njit(cache=True, error_model="numpy")
def rk4_finish(x, h, k1, k2, k3, k4, lo, hi):
    """The classical RK4 update in place, clipped to [lo, hi] (empty: not):
    x ← x + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    c = h / 6.0
    for r in range(x.shape[0]):
        x[r] = _clipped(x[r] + c * (k1[r] + 2.0 * k2[r] + 2.0 * k3[r] + k4[r]), lo, hi, r)


@njit(cache=True, error_model="numpy")
def rk4_stiffness(k1, k2, k3):
    """h·|λ| of the state's fastest mode along the step, from the two RK4 stages at the same
    time (c2 = c3 = 1/2): k3 − k2 ≈ J (h/2)(k2 − k1), so h‖J‖ ≈ 2‖k3 − k2‖ / ‖k2 − k1‖
    (the stiffness estimate of explicit RK methods, Hairer & Wanner, Solving ODEs II,
    Sect. IV.2); 0 where k2 = k1."""
    num, den = 0.0, 0.0
    for r in range(k1.shape[0]):
        num += (k3[r] - k2[r]) ** 2
        den += (k2[r] - k1[r]) ** 2
    return 2.0 * np.sqrt(num / den) if den > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def lerp(a, b, w, out):
    """out ← a + w (b − a): a measurement between two ticks (the RK stages' q, q̇)."""
    for r in range(a.shape[0]):
        out[r] = a[r] + w * (b[r] - a[r])


@structref.register
class StepConstantsType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class StepConstants(structref.StructRefProxy):
    """What :func:`adaptive_step` reads besides the values of one evaluation, bound once per
    controller and path (:func:`step_constants`): one argument instead of 18, each of
    which cost about 50 ns to pass, plus the step's scratch arrays (:func:`scratch`).
    Its arrays are the controller's own (shared memory)."""


structref.define_boxing(StepConstantsType, StepConstants)
_F1, _F2, _F3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
# Γ_all: G_diag (N, M) or G_full (N, M, M); both given, Γ_D by bodies of ten with G_full
# (N, m_D, 10) (kernels.adaptive_laws, docs/physical.md). An edit there must reach this
# file's numba cache too (kernels' module doc): this comment changed with it.
STEP_CONSTANTS = StepConstantsType([
    ("Lambda", _F2), ("S", _F1), ("W_v", _F3), ("plus", _F3), ("minus", _F3), ("basis", types.boolean),
    ("cols", types.intp[::1]), ("HT", _F2), ("pf", _F1), ("K0", _F3), ("L1", _F3), ("G_diag", _F2),
    ("G_full", _F3), ("lo", _F1), ("hi", _F1), ("lam", types.float64), ("D_hat", _F3),
    # the step's scratch (scratch): no allocation on the hot path
    ("W_Dt", _F2), ("P_cat", _F2), ("P_D", _F2), ("P_C", _F2), ("Hth", _F1), ("Y_theta", _F2), ("PD", _F2),
    ("PC", _F2), ("neg_L1_s_hat", _F2), ("C_hat_s", _F2), ("u_models", _F2), ("ds", _F2), ("r", _F1),
    ("d", _F1), ("LU", _F2), ("V_D", _F2), ("V_C", _F2), ("g_W", _F2), ("g_D", _F2), ("g_C", _F2),
    ("dtheta", _F2), ("gathered", _F1), ("mapped", _F1), ("dJ", _F1), ("signals", _F2), ("one", _F1),
    # θ's friction columns (docs/friction.md): ε of tanh(q̇/ε), and their entries at q̇ (scratch)
    ("eps", types.float64), ("phi", _F1),
])


@njit(cache=True)
def step_constants(Lambda, S, W_v, plus, minus, basis, cols, HT, pf, K0, L1, G_diag, G_full, lo, hi, lam, D_hat, eps):
    """The :class:`StepConstants` of these arrays (C-contiguous float64, cols intp)."""
    c = structref.new(STEP_CONSTANTS)
    c.Lambda, c.S, c.W_v, c.plus, c.minus, c.basis, c.cols, c.HT, c.pf = Lambda, S, W_v, plus, minus, basis, cols, HT, pf
    c.K0, c.L1, c.G_diag, c.G_full, c.lo, c.hi, c.lam, c.D_hat, c.eps = K0, L1, G_diag, G_full, lo, hi, lam, D_hat, eps
    scratch(c)
    return c


@njit(cache=True)
def scratch(c):
    """The step's scratch arrays into c, sized by its N models, nv joints and M
    estimates: what the step would otherwise allocate at every evaluation. Each
    evaluation overwrites them."""
    N, n, M = c.K0.shape[0], c.Lambda.shape[0], c.cols.shape[0]
    p, T = 10 * n, n * (n + 1) // 2
    c.W_Dt, c.P_cat, c.P_D, c.P_C, c.Hth = np.empty((T, p)), np.empty((N, 2 * p)), np.empty((N, p)), np.empty((N, p)), np.empty(M)
    c.Y_theta, c.PD, c.PC = np.empty((N, n)), np.empty((N, T)), np.empty((N, n * n))
    c.neg_L1_s_hat, c.C_hat_s, c.u_models, c.ds = np.empty((N, n)), np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    c.r, c.d, c.LU = np.empty(n), np.empty(n), np.empty((n, n))
    c.V_D, c.V_C, c.g_W, c.g_D, c.g_C = np.empty((N, T)), np.empty((N, n * n)), np.empty((N, 2 * p)), np.empty((N, p)), np.empty((N, p))
    c.dtheta, c.gathered, c.mapped, c.dJ, c.signals = np.empty((N, M)), np.empty(M), np.empty(M), np.empty(N), np.empty((5, n))
    c.one = np.ones(1)  # the weight of W_C(q, q̇, v) in W_in without the basis
    c.phi = np.empty(M)  # the friction columns' entries (friction_terms)


if numba.config.DISABLE_JIT:  # plain Python (a debugger): the same fields on a namespace

    def step_constants(Lambda, S, W_v, plus, minus, basis, cols, HT, pf, K0, L1, G_diag, G_full, lo, hi, lam, D_hat, eps):
        c = SimpleNamespace(Lambda=Lambda, S=S, W_v=W_v, plus=plus, minus=minus, basis=basis, cols=cols, HT=HT, pf=pf,
                            K0=K0, L1=L1, G_diag=G_diag, G_full=G_full, lo=lo, hi=hi, lam=lam, D_hat=D_hat, eps=eps)
        scratch(c)
        return c


@njit(cache=True, error_model="numpy")
def adaptive_step(q, dq, qd, dqd, ddqd, consts, x, W_Cm, weights, u_applied, limit, lead, x_lo, x_hi, u, dy, s_tilde):
    """Every model's equations at one evaluation, once the step's Pinocchio calls have
    filled S (:meth:`~mmac.workspace.Workspace.fill`, the layout of :mod:`mmac.workspace`):
    the signals (3.1), the polarization (W_C, into S's Coriolis basis if ``basis``, else
    W_C(q, q̇, v) into ``W_v``), W_in (3.3) (and θ's friction columns Y_f(q̇), docs/friction.md), then (4.13), (4.1), (4.9)–(4.11) and (4.16),
    all in link-parameter space (:func:`link_parameters`). ``W_Cm`` (N, nv, p): each
    model's W_C(q, q̇, ŝ_(i)) when there is no basis (else empty). x is first clipped
    in place to [x_lo, x_hi] (empty: not), and ẋ is returned after ``lead`` leading
    entries, the first nv of them q̇ (the simulation's joint state [q, q̇, x]: it fills
    q̈). D̂_(i) is written into ``D_hat`` (N, nv, nv).
    The outputs are written into ``u`` (nv,), ``dy`` ([q̇ | · | ẋ] or ẋ) and ``s_tilde``
    (N, nv) (a returned array would cost about 0.3 µs each); returns ``saturated``, −1 if
    no torque limit was applied. ``consts``: the controller's constants (:class:`StepConstants`)."""
    c = consts
    Lambda, S, W_v, plus, minus, basis, cols, HT, pf = c.Lambda, c.S, c.W_v, c.plus, c.minus, c.basis, c.cols, c.HT, c.pf
    K0, L1, G_diag, G_full, lo, hi, lam, D_hat = c.K0, c.L1, c.G_diag, c.G_full, c.lo, c.hi, c.lam, c.D_hat
    n = q.shape[0]
    p = 10 * n
    W_D = S[: n * n * p].reshape((n, n, p))
    W_C = S[n * n * p : 2 * n * n * p].reshape((n, n, p))
    Wcat = S[2 * n * n * p : 2 * n * n * p + 2 * n * p].reshape((n, 2 * p))
    sig = c.signals
    _, _, v, dv, s = signals_into(q, dq, qd, dqd, ddqd, Lambda, sig[0], sig[1], sig[2], sig[3], sig[4])
    if basis:
        polarized(plus, minus, W_C)
        inertial_regressor(S, W_D, W_C, dv, v)
    else:
        polarized(plus, minus, W_v)
        inertial_regressor(S, W_D, W_v, dv, c.one)
        W_C = W_C[:0]
    if x_lo.shape[0] > 0:  # RK stages may overshoot a bound slightly
        for r in range(x.shape[0]):
            x[r] = min(max(x[r], x_lo[r]), x_hi[r])
    N = K0.shape[0]
    M = cols.shape[0]
    K = n + M + 1
    X = x.reshape((N, K))
    s_hat = X[:, :n]  # views: every use is a loop
    theta_all = X[:, n : K - 1]
    for i in range(N):
        for j in range(n):
            s_tilde[i, j] = s[j] - s_hat[i, j]
    P_cat, P_D, P_C = link_parameters(theta_all, cols, HT, pf, c.P_cat, c.P_D, c.P_C, c.Hth)
    Y_theta = matmul_t(P_cat, Wcat, c.Y_theta)  # Y θ_(i) + y0
    r1, rf, _ = block_ranges(cols, p)
    if rf > r1:  # + Y_f(q̇) θ_f(i): θ's friction columns (docs/friction.md)
        phi = friction_terms(dq, cols, p, c.eps, r1, rf, c.phi)
        for i in range(N):
            for r in range(r1, rf):
                Y_theta[i, (cols[r] - 4 * p) % n] += phi[r] * theta_all[i, r]
    W_Dt = upper_rows(W_D, c.W_Dt)
    PD = matmul_t(P_D, W_Dt, c.PD)  # D̂_(i)[j, k], j ≥ k, as the rows of W_Dt
    neg_L1_s_hat, C_hat_s = c.neg_L1_s_hat, c.C_hat_s  # each entry is written below
    if basis:
        PC = matmul_t(P_C, W_C.reshape((n * n, p)), c.PC)
    for i in range(N):
        t = 0
        for k in range(n):
            for j in range(k, n):
                D_hat[i, j, k] = D_hat[i, k, j] = PD[i, t]
                t += 1
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc -= L1[i, j, k] * s_hat[i, k]
            neg_L1_s_hat[i, j] = acc
        if basis:  # Ĉ_(i) ŝ_(i) (3.16) from Ĉ_(i)
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += PC[i, k * n + j] * s_hat[i, k]
                C_hat_s[i, j] = acc
        else:  # from each model's W_C(q, q̇, ŝ_(i))
            matvec(W_Cm[i], P_C[i], C_hat_s[i])
    u_models = candidate_controls(Y_theta, D_hat, neg_L1_s_hat, C_hat_s, s_tilde, K0, c.u_models)
    saturated = -1
    if u_applied.shape[0] > 0:  # the predictors (4.1) are driven by the torque applied
        for j in range(n):
            u[j] = u_applied[j]
    else:
        apply(weights, u_models, u)
        if limit.shape[0] > 0:
            saturated = 0
            for j in range(n):
                if u[j] > limit[j]:
                    u[j], saturated = limit[j], 1
                elif u[j] < -limit[j]:
                    u[j], saturated = -limit[j], 1
    ds_hat = predictor(u, u_models, D_hat, neg_L1_s_hat, c.ds, c.r, c.d, c.LU)
    dtheta_all = adaptive_laws(s_tilde, ds_hat, s_hat, theta_all, Wcat, W_Dt, W_C, W_Cm, cols, HT, G_diag, G_full, lo, hi, c)
    dJ = cost_rate(X[:, K - 1], s_tilde, lam, c.dJ)
    if lead > 0:
        for j in range(n):
            dy[j] = dq[j]
    for i in range(N):  # [ŝ | θ_all | J] of each model (element loops: see solve)
        r = lead + i * K
        for j in range(n):
            dy[r + j] = ds_hat[i, j]
        for c in range(M):
            dy[r + n + c] = dtheta_all[i, c]
        dy[r + K - 1] = dJ[i]
    return saturated

@njit(cache=True, error_model="numpy", inline="always")
def apply(weights, u_models, u):
    """The applied torque from the models' candidates (4.13): u = Σ_i w_i u_(i) over the
    models of nonzero weight, as the selection rule gives (mmac.control.switching): the
    switching rule (4.17) gives one weight 1, so u = u_(σ) exactly; a mixing rule gives
    others. Into u (nv,)."""
    N, n = u_models.shape
    first = True
    for i in range(N):
        w = weights[i]
        if w == 0.0:
            continue
        for j in range(n):
            u[j] = w * u_models[i, j] if first else u[j] + w * u_models[i, j]
        first = False
    if first:  # no weight: no torque
        for j in range(n):
            u[j] = 0.0


class StepBinding:
    """The compiled step's constants of one controller (:class:`StepConstants`), bound to
    a workspace's buffers and the controller's own gain arrays (shared memory).

    ``arrays``: the named fields of :func:`step_constants` that are not the workspace's.
    A deep copy binds the copied gains to a copy of the workspace (a new one,
    :meth:`~mmac.workspace.Workspace.__deepcopy__`), so a copied controller runs on its
    own scratch: the structref itself cannot be copied.
    """

    def __init__(self, workspace, basis: bool, layout, arrays: dict):
        self.workspace, self.basis, self.layout, self.arrays = workspace, basis, layout, arrays
        S, W_v, plus, minus = workspace.hot_buffers(basis)
        a = arrays
        self.constants = step_constants(a["Lambda"], S, W_v, plus, minus, basis, layout.cols, layout.HT, layout.pi_fixed,
                                        a["K0"], a["L1"], a["G_diag"], a["G_full"], a["lo"], a["hi"], a["lam"], a["D_hat"],
                                        layout.eps)

    def __deepcopy__(self, memo):
        new = StepBinding(copy.deepcopy(self.workspace, memo), self.basis, self.layout, copy.deepcopy(self.arrays, memo))
        memo[id(self)] = new
        return new


__all__ = ["StepBinding", "StepConstants", "adams_bashforth", "adaptive_step", "apply", "lerp", "rk4_finish", "rk4_stage",
           "rk4_stiffness", "step_constants"]
