"""The thesis controllers, generic over any arm and any parametrization.

- :class:`NominalController`: the known-parameter controller (3.5).
- :class:`AdaptiveController`: N dynamic-prediction-error adaptive models (4.1) with
  projection (3.34)–(3.36), the cost (4.16) and the switching rule (4.17). The
  single-model scheme of Ch. 3 is N = 1 of the same code.

Signals (3.1), with the erratum "u s = q̇ − v" read as s = q̇ − v (SPEC §6):

    e = q − q_d,   v = q̇_d − Λ e,   v̇ = q̈_d − Λ ė,   s = q̇ − v = ė + Λ e

All N models share one evaluation's Pinocchio calls (:meth:`LinkRegressor.fill`):
the inertia basis, gravity and the Coriolis basis (or each model's Coriolis
regressor, when that is fewer calls). Everything else is one compiled call,
:func:`_step`, which works in link-parameter space: each model's estimates θ_all =
[θ | θ_D | θ_C] become link-parameter vectors (:func:`_link_parameters`), so Y θ_(i),
D̂_(i) and Ĉ_(i) are products with Pinocchio's regressor blocks and the adaptive-law
gradients are Hᵀ (Wᵀ s̃)[cols] (:class:`~mmac.parametrization.BlockMap`: Y = W[:, cols] H).
The per-model equations are module functions compiled with numba
(:func:`signals`, :func:`candidate_controls`, :func:`predictor`, :func:`adaptive_laws`,
:func:`project`, :func:`cost_rate`), each batched over a leading model axis (numpy
costs about 1 µs an operation on these small arrays). The flat controller state is
laid out model by model, rows [ŝ | θ | θ_D | θ_C | J] of ``x.reshape(N, K)``
(:meth:`AdaptiveController.unpack`).

Conventions where the thesis is silent (SPEC §5): the applied model starts as
model 1 (index 0); J_(i)(0) = 0; the first switch is allowed at t = T_min, and
dwell is counted in integer control ticks, round(T_min / dt); a θ_D(0) outside its
box is clipped into it with a warning; once every J_(i) ≤ ε0 switching stops for
good (ε0 = 0, the default, never stops it); ties in argmin go to the lowest index,
and a switch happens only if another model's J is strictly smaller.

Real-time use: :meth:`update` is called once per control instant t_k = t_0 + k dt
with the measured (q, q̇) and returns the torque to hold until the next instant. It
advances the controller's continuous states from t_{k−1} to t_k by one two-step
Adams–Bashforth step (from the derivatives at the last two instants, each under the
torque actually applied from then on), decides the switch at tick k, and evaluates
the control law once: the regressors are evaluated once per instant for all models.
"""

from __future__ import annotations

import copy
import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace

import numba
import numpy as np
import scipy.linalg
from numba import njit, types
from numba.experimental import structref

from .errors import (
    ConfigurationError,
    check_matrix,
    check_scalar,
    check_vector,
    fast_vector,
)
from .parametrization import Parametrization, _inertial_regressor
from .regressors import polarized
from .trajectories import MinimumJerk, SetPoint, Sinusoid, as_trajectory


@dataclass(frozen=True)
class AdaptiveModel:
    """Initial estimates and gains of one adaptive model i (thesis 4.1, 4.9–4.13).

    Gains may be scalars (times identity), diagonals, or full matrices.

    theta: (m,) θ_(i)(0);  theta_D: (m_D,) θ_D(i)(0);  theta_C: (m_C,) θ_C(i)(0).
    s_hat: (nv,) ŝ_(i)(0) (default zero).
    K0: (nv, nv) predictor gain K0(i) = K0(i)ᵀ > 0.  Lambda1: (nv, nv), −Λ1(i) stable.
    Gamma: (m, m), Gamma_D: (m_D, m_D) diagonal (projection needs it), Gamma_C: (m_C, m_C).
    """

    theta: Sequence[float]
    theta_D: Sequence[float]
    theta_C: Sequence[float]
    s_hat: Sequence[float] | None = None
    K0: object = 1.0
    Lambda1: object = 1.0
    Gamma: object = 1.0
    Gamma_D: object = 1.0
    Gamma_C: object = 1.0


@dataclass(frozen=True)
class Switch:
    """One switch of the applied model at control tick ``tick`` (time ``t``)."""

    t: float
    tick: int
    from_model: int
    to_model: int
    J: tuple[float, ...]


@dataclass
class ControllerState:
    """The evolving state of an :class:`AdaptiveController` (a snapshot, copies).

    theta: (N, m), theta_D: (N, m_D), theta_C: (N, m_C) estimates of the N models.
    s_hat: (N, nv) predictor states ŝ_(i);  s_tilde: (N, nv) s̃_(i) = s − ŝ_(i) at the last instant.
    J: (N,) costs (4.16);  sigma: the applied model (0-based);  tick: last control tick.
    switches: the switch log.
    """

    t: float | None
    tick: int
    sigma: int
    theta: np.ndarray
    theta_D: np.ndarray
    theta_C: np.ndarray
    s_hat: np.ndarray
    s_tilde: np.ndarray
    J: np.ndarray
    u: np.ndarray | None
    switches: list[Switch] = field(default_factory=list)


def _check_stable(M: np.ndarray, name: str) -> None:
    """−M Hurwitz: every eigenvalue of M with a positive real part (Λ, Λ1)."""
    lam = np.linalg.eigvals(M)
    if np.any(lam.real <= 0):
        raise ConfigurationError(f"{name}: expected eigenvalues with positive real parts, got eigenvalues {lam}")


def _check_spd(M: np.ndarray, name: str) -> None:
    """Symmetric positive definite (K0, Γ, Γ_D, Γ_C)."""
    if M.size == 0:
        return
    asym = np.abs(M - M.T).max()
    if asym > 1e-12 * max(1.0, np.abs(M).max()):
        raise ConfigurationError(f"{name}: expected a symmetric positive definite matrix, got an asymmetric one (max |M − Mᵀ| = {asym:.3g})")
    lam = np.linalg.eigvalsh(M)
    if lam[0] <= 0:
        raise ConfigurationError(f"{name}: expected a symmetric positive definite matrix, got eigenvalues {lam}")


def _bounds(bounds, m: int, name: str):
    """A projection box (lower, upper) of m entries (scalars broadcast), lower ≤ upper."""
    if bounds is None:
        return None
    if isinstance(bounds, (str, bytes)):
        raise ConfigurationError(f"{name}: expected a pair (lower, upper), got {bounds!r}")
    try:
        lo, hi = bounds
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name}: expected a pair (lower, upper), got {type(bounds).__name__} {bounds!r}") from exc

    def side(x, label):
        if np.ndim(x) == 0 and not isinstance(x, (str, bytes)) and x is not None:
            x = [x] * m
        return check_vector(x, m, f"{name} {label}")

    lo, hi = side(lo, "lower"), side(hi, "upper")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        raise ConfigurationError(f"{name}: expected lower ≤ upper, got lower > upper at index {bad[0]} ({lo[bad[0]]} > {hi[bad[0]]})")
    return lo, hi


def _diagonal(M: np.ndarray):
    """The diagonals (N, a) of a stack of gain matrices (N, a, a) if every one is
    diagonal (then a gain is an elementwise product), else None."""
    d = np.diagonal(M, axis1=1, axis2=2)
    return d.copy() if np.array_equal(M, d[:, :, None] * np.eye(M.shape[1])) else None


# ====================================================================== the equations
# The per-evaluation algebra of the adaptive models, compiled with numba. This is the
# one implementation: with NUMBA_DISABLE_JIT=1 the same functions run as plain Python
# (slowly; for a debugger). Arguments are float64 C-contiguous arrays; an optional
# input is an empty array. The equations of the models are batched over a leading
# model axis. They are inlined into _step (inline="always": about 0.7 µs an evaluation
# on the 2-link arm, from calls between compiled functions).
# Editing: numba's disk cache is keyed to the file of the function it compiled, so an
# edit to a compiled helper _step inlines from another module (regressors.polarized,
# parametrization._inertial_regressor) leaves _step's cached code stale (numba issue
# #1833): delete mmac/__pycache__/*.nbi and *.nbc after such an edit.


@njit(cache=True, error_model="numpy", inline="always")
def project(x: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Projected adaptive law (3.34)–(3.36), componentwise: returns ẋ = g + f.

    f_i = 0 inside (a_i, b_i), or at a_i with g_i ≥ 0, or at b_i with g_i ≤ 0 (SPEC §6
    erratum: the text says ≥ at the upper bound); otherwise f_i = −g_i, so the
    estimate stops at the bound. A component at or beyond a bound counts as on it
    (RK stages may step slightly past). Needs a diagonal Γ for (3.37)–(3.38).
    ``g`` is overwritten.
    """
    for k in range(g.shape[0]):
        if x[k] <= lo[k] and g[k] < 0.0:  # at a_i only g_i ≥ 0 passes
            g[k] = 0.0
        if x[k] >= hi[k] and g[k] > 0.0:  # at b_i only g_i ≤ 0 passes
            g[k] = 0.0
    return g


@njit(cache=True, error_model="numpy", inline="always")
def signals(q, dq, qd, dqd, ddqd, Lambda):
    """Signals (3.1), with the erratum "u s = q̇ − v" read as s = q̇ − v (SPEC §6):
    (e, ė, v, v̇, s) = (q − q_d, q̇ − q̇_d, q̇_d − Λ e, q̈_d − Λ ė, q̇ − v), new arrays."""
    n = q.shape[0]
    out = np.empty((5, n))
    return _signals_into(q, dq, qd, dqd, ddqd, Lambda, out[0], out[1], out[2], out[3], out[4])


@njit(cache=True, error_model="numpy", inline="always")
def _signals_into(q, dq, qd, dqd, ddqd, Lambda, e, de, v, dv, s):
    """:func:`signals` into the given arrays (nv,) (the compiled step's scratch)."""
    n = q.shape[0]
    for j in range(n):
        e[j], de[j] = q[j] - qd[j], dq[j] - dqd[j]
    for j in range(n):
        a, b = dqd[j], ddqd[j]
        for k in range(n):
            a -= Lambda[j, k] * e[k]
            b -= Lambda[j, k] * de[k]
        v[j], dv[j] = a, b
        s[j] = dq[j] - a
    return e, de, v, dv, s


@njit(cache=True, error_model="numpy")
def _reference_velocity(q, dq, qd, dqd, ddqd, Lambda, out):
    """v of the signals (3.1) into ``out`` (1, nv), for the Python side of the hot path:
    W_C(q, q̇, v) is evaluated there when there is no Coriolis basis. (Into a buffer:
    :func:`signals` called from Python would box its five arrays, about 1.5 µs.)"""
    v = signals(q, dq, qd, dqd, ddqd, Lambda)[2]
    for j in range(v.shape[0]):
        out[0, j] = v[j]


@njit(cache=True, error_model="numpy", inline="always")
def _matmul(A, B, out):
    """out = A B: BLAS for large products (into ``out``, no temporary), :func:`_axpy_rows`
    for small ones (where a BLAS call's overhead would dominate, e.g. on the 2-link arm).
    (Loops for the large ones too measured 4 µs slower a Panda N = 8 tick, although
    BLAS's AVX-512 kernels slow down the Pinocchio calls after them, README "Performance".)"""
    if A.shape[0] * A.shape[1] * B.shape[1] > 4096:
        np.dot(A, B, out)
        return out
    return _axpy_rows(A, B, out)


@njit(cache=True, error_model="numpy", inline="always")
def _matmul_t(A, W, out):
    """out = A Wᵀ: BLAS for large products, :func:`_dot_rows` for small ones (as :func:`_matmul`)."""
    if A.shape[0] * A.shape[1] * W.shape[0] > 4096:
        np.dot(A, W.T, out)
        return out
    return _dot_rows(A, W, out)


# the small products' loops may reassociate their sums (and fuse multiply-adds), so
# that LLVM vectorizes them: round-off-level changes against the plain loops
_REASSOC = {"reassoc", "nsz", "contract"}


@njit(cache=True, error_model="numpy", fastmath=_REASSOC)
def _dot_rows(A, W, out):
    """out = A Wᵀ (rows of A against rows of W), two rows of A and four of W at a time."""
    N, C = A.shape
    R = W.shape[0]
    for i in range(0, N, 2):
        two = i + 1 < N
        a = A[i]
        b = A[i + 1] if two else A[i]
        r = 0
        while r + 3 < R:
            w0, w1, w2, w3 = W[r], W[r + 1], W[r + 2], W[r + 3]
            s0 = s1 = s2 = s3 = t0 = t1 = t2 = t3 = 0.0
            for c in range(C):
                x, y = a[c], b[c]
                u0, u1, u2, u3 = w0[c], w1[c], w2[c], w3[c]
                s0 += x * u0
                s1 += x * u1
                s2 += x * u2
                s3 += x * u3
                t0 += y * u0
                t1 += y * u1
                t2 += y * u2
                t3 += y * u3
            out[i, r], out[i, r + 1], out[i, r + 2], out[i, r + 3] = s0, s1, s2, s3
            if two:
                out[i + 1, r], out[i + 1, r + 1], out[i + 1, r + 2], out[i + 1, r + 3] = t0, t1, t2, t3
            r += 4
        while r < R:
            w = W[r]
            s0 = t0 = 0.0
            for c in range(C):
                s0 += a[c] * w[c]
                t0 += b[c] * w[c]
            out[i, r] = s0
            if two:
                out[i + 1, r] = t0
            r += 1
    return out


@njit(cache=True, error_model="numpy", fastmath=_REASSOC)
def _axpy_rows(A, B, out):
    """out = A B, as sums of rows of B, eight rows at a time."""
    N, K = A.shape
    J = B.shape[1]
    for i in range(N):
        o = out[i]
        for j in range(J):
            o[j] = 0.0
        k = 0
        while k + 7 < K:
            a0, a1, a2, a3, a4, a5, a6, a7 = A[i, k], A[i, k + 1], A[i, k + 2], A[i, k + 3], A[i, k + 4], A[i, k + 5], A[i, k + 6], A[i, k + 7]
            b0, b1, b2, b3, b4, b5, b6, b7 = B[k], B[k + 1], B[k + 2], B[k + 3], B[k + 4], B[k + 5], B[k + 6], B[k + 7]
            for j in range(J):
                o[j] += (a0 * b0[j] + a1 * b1[j] + a2 * b2[j] + a3 * b3[j]) + (a4 * b4[j] + a5 * b5[j] + a6 * b6[j] + a7 * b7[j])
            k += 8
        while k < K:
            a, b = A[i, k], B[k]
            for j in range(J):
                o[j] += a * b[j]
            k += 1
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _matvec(A, x, out):
    """out = A @ x in plain loops (small A: no BLAS call overhead)."""
    for i in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[i, k] * x[k]
        out[i] = acc
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _solve(A: np.ndarray, b: np.ndarray, LU: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x = A⁻¹ b for a small square A: Gaussian elimination with partial pivoting, in the
    scratch LU (n, n) and x (n,). A singular or non-finite A gives non-finite entries
    (the callers' checks name them), not an exception."""
    n = b.shape[0]
    for r in range(n):  # element loops: a slice assignment costs about 70 ns here
        x[r] = b[r]
        for c in range(n):
            LU[r, c] = A[r, c]
    for k in range(n):
        p = k
        for r in range(k + 1, n):
            if abs(LU[r, k]) > abs(LU[p, k]):
                p = r
        if p != k:
            for c in range(n):
                LU[k, c], LU[p, c] = LU[p, c], LU[k, c]
            x[k], x[p] = x[p], x[k]
        piv = LU[k, k]
        if piv == 0.0 or not np.isfinite(piv):
            x[:] = np.nan
            return x
        for r in range(k + 1, n):
            f = LU[r, k] / piv
            for c in range(k + 1, n):
                LU[r, c] -= f * LU[k, c]
            x[r] -= f * x[k]
    for k in range(n - 1, -1, -1):
        acc = x[k]
        for c in range(k + 1, n):
            acc -= LU[k, c] * x[c]
        x[k] = acc / LU[k, k]
    return x


@njit(cache=True, error_model="numpy", inline="always")
def candidate_controls(Y_theta, D_hat, neg_L1_s_hat, C_hat_s, s_tilde, K0, u):
    """Control signals (4.13) of all models (erratum: Ĉ is Ĉ_(i)); (3.40) for N = 1:
    u_(i) = Y θ_(i) − K0(i) s̃_(i) − D̂_(i) Λ1(i) ŝ_(i) + Ĉ_(i) ŝ_(i), from Y θ_(i) (N, nv)
    (with the known remainder y0), D̂_(i) (N, nv, nv), −Λ1(i) ŝ_(i) and Ĉ_(i) ŝ_(i); into u (N, nv)."""
    N, n = s_tilde.shape
    for i in range(N):
        for j in range(n):
            acc = Y_theta[i, j] + C_hat_s[i, j]
            for k in range(n):
                acc += D_hat[i, j, k] * neg_L1_s_hat[i, k] - K0[i, j, k] * s_tilde[i, k]
            u[i, j] = acc
    return u


@njit(cache=True, error_model="numpy", inline="always")
def predictor(u, u_models, D_hat, neg_L1_s_hat, ds, r, d, LU):
    """Adaptive predictors (4.1) (3.7 for N = 1), solved for dŝ_(i)/dt with each model's
    own D̂_(i)⁻¹: D̂_(i) dŝ_(i) + Ĉ_(i) ŝ_(i) = u − Y θ_(i) + K0(i) s̃_(i). With (4.13)
    the right side minus Ĉ_(i) ŝ_(i) is u − u_(i) + D̂_(i) Λ1(i) ŝ_(i), so
    dŝ_(i)/dt = D̂_(i)⁻¹ (u − u_(i)) − Λ1(i) ŝ_(i): for the applied model u = u_(σ)
    and it is exactly dŝ/dt = −Λ1 ŝ (3.41)–(3.42). ``neg_L1_s_hat`` = −Λ1(i) ŝ_(i).
    Into ds (N, nv), with the scratch r, d (nv,) and LU (nv, nv)."""
    N, n = u_models.shape
    for i in range(N):
        for j in range(n):
            r[j] = u[j] - u_models[i, j]
        _solve(D_hat[i], r, LU, d)
        for j in range(n):
            ds[i, j] = d[j] + neg_L1_s_hat[i, j]
    return ds


@njit(cache=True, error_model="numpy", inline="always")
def _block_ranges(cols, p):
    """(r1, r2): ``cols`` is partitioned by block in layout order (Parametrization.hot_buffers),
    its entries below r1 in [π_in | π_g] (< 2 p), below r2 in π_D (< 3 p), the rest in π_C."""
    M = cols.shape[0]
    r1 = 0
    while r1 < M and cols[r1] < 2 * p:
        r1 += 1
    r2 = r1
    while r2 < M and cols[r2] < 3 * p:
        r2 += 1
    return r1, r2


@njit(cache=True, error_model="numpy", inline="always")
def _upper_rows(W_D, out):
    """The rows j ≥ k of the inertia basis, k by k: (nv (nv + 1) / 2, p). D(q) is
    symmetric for any link parameters (each body's spatial inertia is), so W_D[k, j] =
    W_D[j, k] (to round-off) and these rows give D̂ (exactly symmetric) and the θ_D
    gradient with 43% fewer products on the Panda. Into out (nv (nv + 1) / 2, p)."""
    n, p = W_D.shape[1], W_D.shape[2]
    t = 0
    for k in range(n):
        for j in range(k, n):
            for c in range(p):
                out[t, c] = W_D[k, j, c]
            t += 1
    return out


@njit(cache=True, error_model="numpy", inline="always")
def adaptive_laws(s_tilde, ds_hat, s_hat, theta_all, Wcat, W_Dt, W_C, W_Cm, cols, HT, G_diag, G_full, lo, hi, w):
    """Adaptive laws (4.9)–(4.11) (3.19–3.21 and 3.34 for N = 1), returned as
    d[θ_(i) | θ_D(i) | θ_C(i)]/dt (N, M):
    θ̇_(i) = −Γ_(i) Yᵀ s̃_(i),  θ̇_D(i) = −Γ_D(i) Y_D(q, dŝ_(i))ᵀ s̃_(i) + f_D(i),
    θ̇_C(i) = −Γ_C(i) Y_C(q, q̇, ŝ_(i))ᵀ s̃_(i), with the projection (3.34)–(3.36) on
    every boxed estimate (``lo``, ``hi`` over θ_all, ±inf where free; empty: no box).

    The gradients come from the link-parameter regressors (no regressor in θ is
    formed): with Y = W[:, cols] H (BlockMap), Yᵀ s̃ = Hᵀ (Wᵀ s̃)[cols], and
    Wᵀ s̃ is [W_catᵀ s̃ | Σ_k dŝ_k W_D[k]ᵀ s̃ | Σ_k ŝ_k W_C[k]ᵀ s̃] (:func:`_link_parameters`
    gives the layout). The D block comes from the rows j ≥ k of W_D, ``W_Dt``
    (:func:`_upper_rows`), as Σ_{j≥k} (dŝ_k s̃_j + dŝ_j s̃_k [j ≠ k]) W_D[k, j]; the C
    block from each model's W_C(q, q̇, ŝ_(i)) ``W_Cm`` (N, nv, p) when W_C (the basis)
    is empty. ``HT`` = Hᵀ of all four blocks (empty: H = I).
    Γ_all = blockdiag(Γ, Γ_D, Γ_C) per model, as its diagonals ``G_diag`` (N, M) or,
    if that is empty, in full ``G_full`` (N, M, M). ``w``: the step's scratch arrays
    (:class:`_StepConstants`); returns its ``dtheta``."""
    N, n = s_tilde.shape
    p = W_Dt.shape[1]
    M = cols.shape[0]
    V_D = w.V_D  # dŝ_k s̃_j + dŝ_j s̃_k (j > k), dŝ_k s̃_k, rows of W_Dt
    for i in range(N):
        t = 0
        for k in range(n):
            V_D[i, t] = ds_hat[i, k] * s_tilde[i, k]
            for j in range(k + 1, n):
                V_D[i, t + j - k] = ds_hat[i, k] * s_tilde[i, j] + ds_hat[i, j] * s_tilde[i, k]
            t += n - k
    # Wᵀ s̃ by blocks of the layout of _link_parameters: [in | g] (2 p), D (p), C (p)
    g_W = _matmul(s_tilde, Wcat, w.g_W)
    g_D = _matmul(V_D, W_Dt, w.g_D)
    g_C = w.g_C
    if W_C.shape[0] > 0:
        V_C = w.V_C  # ŝ_k s̃_j at k n + j
        for i in range(N):
            for k in range(n):
                for j in range(n):
                    V_C[i, k * n + j] = s_hat[i, k] * s_tilde[i, j]
        _matmul(V_C, W_C.reshape((n * n, p)), g_C)
    else:
        for i in range(N):
            _matvec(W_Cm[i].T, s_tilde[i], g_C[i])
    out, gathered, mapped = w.dtheta, w.gathered, w.mapped
    r1, r2 = _block_ranges(cols, p)
    for i in range(N):
        for r in range(r1):
            gathered[r] = g_W[i, cols[r]]
        for r in range(r1, r2):
            gathered[r] = g_D[i, cols[r] - 2 * p]
        for r in range(r2, M):
            gathered[r] = g_C[i, cols[r] - 3 * p]
        grad = gathered
        if HT.shape[0] > 0:
            grad = _matvec(HT, gathered, mapped)
        if G_diag.shape[0] > 0:  # (3.35): −Γ_all times the gradient
            for c in range(M):
                out[i, c] = -G_diag[i, c] * grad[c]
        else:
            for c in range(M):
                acc = 0.0
                for d in range(M):
                    acc -= G_full[i, c, d] * grad[d]
                out[i, c] = acc
        if lo.shape[0] > 0:
            project(theta_all[i], out[i], lo, hi)
    return out


@njit(cache=True, error_model="numpy", inline="always")
def cost_rate(J, s_tilde, lam, dJ):
    """Cost (4.16) as an ODE: J̇_(i) = −λ J_(i) + s̃_(i)ᵀ s̃_(i), J_(i)(0) = 0; into dJ (N,)."""
    N, n = s_tilde.shape
    for i in range(N):
        acc = 0.0
        for j in range(n):
            acc += s_tilde[i, j] * s_tilde[i, j]
        dJ[i] = acc - lam * J[i]
    return dJ


@njit(cache=True, error_model="numpy", inline="always")
def _link_parameters(theta_all, cols, HT, pf, P_cat, P_D, P_C, Hth):
    """Each model's estimates as link-parameter vectors, by block: [π_in | π_g] (N, 2 p),
    π_D (N, p) and π_C (N, p), each contiguous (the products take them as they are):
    π = S_cols H θ_all + π_fixed, so that W π is the block's regressor times its estimate
    plus its known remainder (Y = W[:, cols] H, BlockMap): [W_in | W_g] [π_in; π_g] =
    Y θ + y0 (3.3), Σ_c W_D[k, :, c] π_D[c] = D̂ e_k (3.14), and W_C likewise Ĉ e_k (3.16).
    Into P_cat, P_D, P_C, with the scratch Hth (M,)."""
    N, M = theta_all.shape
    p = pf.shape[0] // 4
    r1, r2 = _block_ranges(cols, p)
    for i in range(N):
        for c in range(2 * p):
            P_cat[i, c] = pf[c]
        for c in range(p):
            P_D[i, c] = pf[2 * p + c]
            P_C[i, c] = pf[3 * p + c]
        h = theta_all[i] if HT.shape[0] == 0 else _matvec(HT.T, theta_all[i], Hth)
        for r in range(r1):
            P_cat[i, cols[r]] += h[r]
        for r in range(r1, r2):
            P_D[i, cols[r] - 2 * p] += h[r]
        for r in range(r2, M):
            P_C[i, cols[r] - 3 * p] += h[r]
    return P_cat, P_D, P_C


@njit(cache=True, error_model="numpy")
def _least_cost(x, K, sigma):
    """The switching choice of (4.17) from the flat state x (the cost J_(i) is the last of
    each model's K entries): the model of least J (the first of equal ones) if its J is
    strictly below J_(σ), else σ; σ if any J is NaN. (Compiled: the numpy form, a strided
    view, argmin and two scalar reads, cost about 0.6 µs a tick.)"""
    best, J_best = 0, x[K - 1]
    for i in range(x.shape[0] // K):
        J = x[i * K + K - 1]
        if math.isnan(J):
            return sigma
        if J < J_best:
            best, J_best = i, J
    return best if J_best < x[sigma * K + K - 1] else sigma


@njit(cache=True, error_model="numpy")
def _adams_bashforth(x, h, f, f_prev, lo, hi):
    """The real-time loop's state update (:meth:`_Base.update`) in place, clipped to
    [lo, hi] (empty: not): x ← x + h (3/2 f − 1/2 f_prev), or x + h f (Euler) if f_prev
    is empty. (In place: a compiled function's returned array costs about 0.3 µs.)"""
    for r in range(x.shape[0]):
        v = x[r] + h * f[r] if f_prev.shape[0] == 0 else x[r] + h * (1.5 * f[r] - 0.5 * f_prev[r])
        if lo.shape[0] > 0:
            v = min(max(v, lo[r]), hi[r])
        x[r] = v


@structref.register
class _StepConstantsType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class _StepConstants(structref.StructRefProxy):
    """What :func:`_step` reads besides the values of one evaluation, bound once per
    controller and path (:func:`_step_constants`): one argument instead of 17, each of
    which cost about 50 ns to pass, plus the step's scratch arrays (:func:`_scratch`).
    Its arrays are the controller's own (shared memory)."""


structref.define_boxing(_StepConstantsType, _StepConstants)
_F1, _F2, _F3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
_STEP_CONSTANTS = _StepConstantsType([
    ("Lambda", _F2), ("S", _F1), ("W_v", _F3), ("plus", _F3), ("minus", _F3), ("basis", types.boolean),
    ("cols", types.intp[::1]), ("HT", _F2), ("pf", _F1), ("K0", _F3), ("L1", _F3), ("G_diag", _F2),
    ("G_full", _F3), ("lo", _F1), ("hi", _F1), ("lam", types.float64), ("D_hat", _F3),
    # the step's scratch (_scratch): no allocation on the hot path
    ("W_Dt", _F2), ("P_cat", _F2), ("P_D", _F2), ("P_C", _F2), ("Hth", _F1), ("Y_theta", _F2), ("PD", _F2),
    ("PC", _F2), ("neg_L1_s_hat", _F2), ("C_hat_s", _F2), ("u_models", _F2), ("ds", _F2), ("r", _F1),
    ("d", _F1), ("LU", _F2), ("V_D", _F2), ("V_C", _F2), ("g_W", _F2), ("g_D", _F2), ("g_C", _F2),
    ("dtheta", _F2), ("gathered", _F1), ("mapped", _F1), ("dJ", _F1), ("signals", _F2), ("one", _F1),
])


@njit(cache=True)
def _step_constants(Lambda, S, W_v, plus, minus, basis, cols, HT, pf, K0, L1, G_diag, G_full, lo, hi, lam, D_hat):
    """The :class:`_StepConstants` of these arrays (C-contiguous float64, cols intp)."""
    c = structref.new(_STEP_CONSTANTS)
    c.Lambda, c.S, c.W_v, c.plus, c.minus, c.basis, c.cols, c.HT, c.pf = Lambda, S, W_v, plus, minus, basis, cols, HT, pf
    c.K0, c.L1, c.G_diag, c.G_full, c.lo, c.hi, c.lam, c.D_hat = K0, L1, G_diag, G_full, lo, hi, lam, D_hat
    _scratch(c)
    return c


@njit(cache=True)
def _scratch(c):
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


if numba.config.DISABLE_JIT:  # plain Python (a debugger): the same fields on a namespace

    def _step_constants(Lambda, S, W_v, plus, minus, basis, cols, HT, pf, K0, L1, G_diag, G_full, lo, hi, lam, D_hat):
        c = SimpleNamespace(Lambda=Lambda, S=S, W_v=W_v, plus=plus, minus=minus, basis=basis, cols=cols, HT=HT, pf=pf,
                            K0=K0, L1=L1, G_diag=G_diag, G_full=G_full, lo=lo, hi=hi, lam=lam, D_hat=D_hat)
        _scratch(c)
        return c


@njit(cache=True, error_model="numpy")
def _step(q, dq, qd, dqd, ddqd, consts, x, W_Cm, sigma, u_applied, limit, lead, x_lo, x_hi, u, dy, s_tilde):
    """Every model's equations at one evaluation, once the step's Pinocchio calls have
    filled S (:meth:`LinkRegressor.fill`, into the layout of :class:`Parametrization`):
    the signals (3.1), the polarization (W_C, into S's Coriolis basis if ``basis``, else
    W_C(q, q̇, v) into ``W_v``), W_in (3.3), then (4.13), (4.1), (4.9)–(4.11) and (4.16),
    all in link-parameter space (:func:`_link_parameters`). ``W_Cm`` (N, nv, p): each
    model's W_C(q, q̇, ŝ_(i)) when there is no basis (else empty). x is first clipped
    in place to [x_lo, x_hi] (empty: not), and ẋ is returned after ``lead`` leading
    entries, the first nv of them q̇ (the simulation's joint state [q, q̇, x]: it fills
    q̈). D̂_(i) is written into ``D_hat`` (N, nv, nv).
    The outputs are written into ``u`` (nv,), ``dy`` ([q̇ | · | ẋ] or ẋ) and ``s_tilde``
    (N, nv) (a returned array would cost about 0.3 µs each); returns ``saturated``, −1 if
    no torque limit was applied. ``consts``: the controller's constants (:class:`_StepConstants`)."""
    c = consts
    Lambda, S, W_v, plus, minus, basis, cols, HT, pf = c.Lambda, c.S, c.W_v, c.plus, c.minus, c.basis, c.cols, c.HT, c.pf
    K0, L1, G_diag, G_full, lo, hi, lam, D_hat = c.K0, c.L1, c.G_diag, c.G_full, c.lo, c.hi, c.lam, c.D_hat
    n = q.shape[0]
    p = 10 * n
    W_D = S[: n * n * p].reshape((n, n, p))
    W_C = S[n * n * p : 2 * n * n * p].reshape((n, n, p))
    Wcat = S[2 * n * n * p : 2 * n * n * p + 2 * n * p].reshape((n, 2 * p))
    sig = c.signals
    _, _, v, dv, s = _signals_into(q, dq, qd, dqd, ddqd, Lambda, sig[0], sig[1], sig[2], sig[3], sig[4])
    if basis:
        polarized(plus, minus, W_C)
        _inertial_regressor(S, W_D, W_C, dv, v)
    else:
        polarized(plus, minus, W_v)
        _inertial_regressor(S, W_D, W_v, dv, c.one)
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
    P_cat, P_D, P_C = _link_parameters(theta_all, cols, HT, pf, c.P_cat, c.P_D, c.P_C, c.Hth)
    Y_theta = _matmul_t(P_cat, Wcat, c.Y_theta)  # Y θ_(i) + y0
    W_Dt = _upper_rows(W_D, c.W_Dt)
    PD = _matmul_t(P_D, W_Dt, c.PD)  # D̂_(i)[j, k], j ≥ k, as the rows of W_Dt
    neg_L1_s_hat, C_hat_s = c.neg_L1_s_hat, c.C_hat_s  # each entry is written below
    if basis:
        PC = _matmul_t(P_C, W_C.reshape((n * n, p)), c.PC)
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
            _matvec(W_Cm[i], P_C[i], C_hat_s[i])
    u_models = candidate_controls(Y_theta, D_hat, neg_L1_s_hat, C_hat_s, s_tilde, K0, c.u_models)
    saturated = -1
    if u_applied.shape[0] > 0:  # the predictors (4.1) are driven by the torque applied
        for j in range(n):
            u[j] = u_applied[j]
    else:
        for j in range(n):
            u[j] = u_models[sigma, j]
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
    for i in range(N):  # [ŝ | θ_all | J] of each model (element loops: see _solve)
        r = lead + i * K
        for j in range(n):
            dy[r + j] = ds_hat[i, j]
        for c in range(M):
            dy[r + n + c] = dtheta_all[i, c]
        dy[r + K - 1] = dJ[i]
    return saturated


def _writable(trajectory):
    """``trajectory`` as the compiled step takes it: values in writable arrays (numba
    compiles a second version of the step, about 10 s, for read-only ones). A
    SetPoint's constant values are copied once; Sinusoid and MinimumJerk return new
    arrays at every call, as they are."""
    if isinstance(trajectory, (Sinusoid, MinimumJerk)):
        return trajectory
    if isinstance(trajectory, SetPoint):
        out = tuple(a.copy() for a in trajectory(0.0))
        return lambda t: out

    def call(t):
        qd, dqd, ddqd = trajectory(t)
        if qd.flags.writeable and dqd.flags.writeable and ddqd.flags.writeable:
            return qd, dqd, ddqd
        return qd.copy(), dqd.copy(), ddqd.copy()

    return call


class _Base:
    """What every controller shares: trajectory binding, the signals (3.1), the real-time loop."""

    par: Parametrization
    N: int

    @property
    def trajectory(self):
        """The desired trajectory ``t -> (q_d, q̇_d, q̈_d)`` (None until bound)."""
        return self._trajectory

    @trajectory.setter
    def trajectory(self, value):
        self._trajectory = None if value is None else as_trajectory(value, self.nv)
        self._desired = None if value is None else _writable(self._trajectory)

    def __init__(self, par: Parametrization, *, Lambda, dt: float, trajectory=None):
        if not isinstance(par, Parametrization):
            raise ConfigurationError(f"par must be a mmac Parametrization, got {type(par).__name__}")
        self.par = par
        self.nv = par.nv
        self._state_box = self._no_box = (np.zeros(0), np.zeros(0))  # the state's clip box (none)
        self._empty1 = np.zeros(0)  # an absent optional input of the compiled calls
        self.Lambda = check_matrix(Lambda, (self.nv, self.nv), "Lambda")
        d = _diagonal(self.Lambda[None])
        self._Lambda_diag = None if d is None else d[0]
        _check_stable(self.Lambda, "Lambda")
        self.dt = check_scalar(dt, "dt (control period)", positive=True)
        #: optional (nv,) torque limits: the applied torque is clipped to ±limit and the
        #: predictors are driven by the clipped torque (set by ``simulate(saturate=True)``)
        self.torque_limit = None
        self._saturated = False
        self.trajectory = trajectory

    @property
    def _state_size(self) -> int:
        """Size of the continuous controller state x (none for a fixed controller)."""
        return 0

    def __deepcopy__(self, memo):
        """A controller with copies of its state, gains and trajectory, on the same
        parametrization (shared as its robot is: its buffers are the scratch of one
        evaluation, and a deep copy of them would cut apart the views that link them)."""
        new = object.__new__(type(self))
        memo[id(self)] = new
        memo[id(self.par)] = self.par
        state = {k: v for k, v in self.__dict__.items() if k not in self._rebound}
        new.__dict__.update(copy.deepcopy(state, memo))
        new._bind()
        return new

    #: attributes :meth:`_bind` makes (not copied by :meth:`__deepcopy__`)
    _rebound: tuple[str, ...] = ()

    def _bind(self) -> None:
        """What the compiled step needs bound to this controller's own arrays."""

    def _require_trajectory(self) -> None:
        if self._trajectory is None:
            raise ConfigurationError("no trajectory: pass trajectory= or call reset(trajectory=...)")

    def signals(self, t: float, q: np.ndarray, dq: np.ndarray):
        """(e, ė, v, v̇, s) of (3.1) at time t (:func:`signals`)."""
        self._require_trajectory()
        return signals(q, dq, *self._desired(t), self.Lambda)

    # ---- real-time interface ------------------------------------------------------
    def reset(self, *, trajectory=None) -> None:
        """Back to the initial state (and optionally bind a new trajectory)."""
        if trajectory is not None:
            self.trajectory = trajectory
        self._x = self.initial_state()
        self._t = None
        self._tick = -1
        self._sigma = self.initial_sigma()
        self._last_switch = 0
        self._stopped = False
        self._switches: list[Switch] = []
        self._u = None
        self._f = None
        self._f_prev = None
        self._s_tilde = np.zeros((self.N, self.nv))

    def update(self, t: float, q, dq) -> np.ndarray:
        """One control instant: measurements (q, q̇) at time t in, torque u out.

        Call at a fixed rate: t = t_0 + k·dt. The returned torque is meant to be held
        until the next call. One evaluation per call: the continuous states advance
        from t_{k−1} to t_k by the two-step Adams–Bashforth rule
        x_k = x_{k−1} + dt (3/2 f_{k−1} − 1/2 f_{k−2}) (Euler on the first step), with
        f_j the state derivative at tick j under the torque applied from t_j; then the
        switch is decided and the control law evaluated at (t_k, q_k, q̇_k, x_k), which
        also gives f_k. Measured against the continuous-time loop (README
        "Integration") it is closer than the trapezoidal (Heun) rule at every dt tried,
        at half its cost.
        """
        q = fast_vector(q, self.nv, "q")
        dq = fast_vector(dq, self.nv, "dq")
        if type(t) is not float or not math.isfinite(t):
            t = check_scalar(t, "t (time of the measurement)")
        if self._trajectory is None:
            self._require_trajectory()
        if self._t is not None:
            step = t - self._t
            if abs(step - self.dt) > 1e-9 * max(1.0, abs(t)):
                raise ConfigurationError(
                    f"update() is called at a fixed rate dt={self.dt:g}: expected t={self._t + self.dt:.9g}, got {t:.9g}"
                )
            f, f_prev = self._f, self._f_prev
            _adams_bashforth(self._x, step, f, self._empty1 if f_prev is None else f_prev, *self._state_box)
            self._f_prev = f
        self._tick += 1
        self._t = t
        self.decide(self._tick, t)
        u, f, s_tilde = self._rhs_fast(t, q, dq, self._x, self._sigma, out=self._tick_outputs(self._tick))
        self._u, self._f, self._s_tilde = u, f, s_tilde
        return u.copy()

    # ---- hooks ------------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def initial_sigma(self) -> int:
        return -1

    def clip(self, x: np.ndarray) -> np.ndarray:
        return x

    def decide(self, tick: int, t: float) -> None:
        """Switching decision at a control tick (none for a fixed controller)."""

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """u clipped to ±``torque_limit`` (records whether it was active)."""
        lim = self.torque_limit
        clipped = np.clip(u, -lim, lim)
        self._saturated = bool(np.any(clipped != u))
        return clipped

    def _tick_outputs(self, tick: int):
        """Buffers (u, ẋ, s̃) for :meth:`update` at ``tick`` to write into, or None."""
        return

    def rhs(self, t, q, dq, x, sigma, u_applied=None):
        """(u, ẋ, s̃) at (t, q, q̇, x) and applied model σ: the torque, the time derivative
        of the controller state x and s̃ (N, nv)."""
        q, dq = fast_vector(q, self.nv, "q"), fast_vector(dq, self.nv, "dq")
        x = fast_vector(x, self._state_size, "x (controller state)")
        self._require_trajectory()
        return self._rhs_fast(float(t), q, dq, x, sigma, u_applied)

    def _rhs_fast(self, t, q, dq, x, sigma, u_applied=None, out=None):
        """:meth:`rhs` without its checks (q, q̇, x: float arrays of their sizes, a bound
        trajectory): the hot path. ``out``: :meth:`_tick_outputs` (None: new arrays)."""
        raise NotImplementedError

    def _ydot(self, t, y, sigma):
        """The simulation's joint derivative ẏ of y = [q, q̇, x] with q̈ left to fill
        (entries nv … 2 nv), the torque and s̃; x is clipped into its box in place."""
        n = self.nv
        u, dx, s_tilde = self._rhs_fast(t, y[:n], y[n : 2 * n], self.clip(y[2 * n :]), sigma)
        return np.concatenate((y[n : 2 * n], np.zeros(n), dx)), u, s_tilde


class NominalController(_Base):
    """Nominal controller (3.5) with the known θ*: u = C s + Y θ* − D Λ1 s.

    It gives D(q)(ṡ + Λ1 s) = 0 (3.6). D, C and θ* are those of the parametrization's
    robot (its URDF); it has no continuous state.
    """

    N = 0

    def __init__(self, par: Parametrization, *, Lambda=1.0, Lambda1=1.0, dt: float = 1e-3, trajectory=None):
        super().__init__(par, Lambda=Lambda, dt=dt, trajectory=trajectory)
        self.Lambda1 = check_matrix(Lambda1, (self.nv, self.nv), "Lambda1")
        _check_stable(self.Lambda1, "Lambda1")
        self.reset()

    def _rhs_fast(self, t, q, dq, x, sigma, u_applied=None, out=None):
        """Nominal controller (3.5): u = C s + Y θ* − D Λ1 s, with the model's own D, C."""
        _, _, v, dv, s = self.signals(t, q, dq)
        st = self.par.step(q, dq, v, dv)
        u = st.C @ s + st.Y @ self.par.theta + st.y0 - st.D @ (self.Lambda1 @ s)
        if self.torque_limit is not None and u_applied is None:
            u = self.saturate(u)
        return u, x, np.zeros((0, self.nv))

    @property
    def state(self) -> ControllerState:
        z = np.zeros((0, 0))
        return ControllerState(self._t, self._tick, -1, z, z, z, np.zeros((0, self.nv)), np.zeros((0, self.nv)), np.zeros(0), self._u, [])


class _Fixed:
    """A setting of :class:`AdaptiveController` that its compiled step holds from the
    construction on (:class:`_StepConstants`, or what the constructor derives from it):
    read freely; assigning it later raises instead of being silently ignored."""

    def __set_name__(self, owner, name):
        self.name, self.slot = name, "_fixed_" + name

    def __get__(self, obj, objtype=None):
        return self if obj is None else obj.__dict__[self.slot]

    def __set__(self, obj, value):
        if "_step_consts" in obj.__dict__:
            raise ConfigurationError(
                f"{self.name} is fixed once the controller is built (its compiled step holds it): "
                f"build a new {type(obj).__name__} with the new {self.name}"
            )
        obj.__dict__[self.slot] = value


class AdaptiveController(_Base):
    """N dynamic-prediction-error adaptive models with switching (Ch. 4); N = 1 is Ch. 3.

    Args:
        par: the parametrization (θ, θ_D, θ_C and their regressors).
        models: one :class:`AdaptiveModel` per model (initial estimates and gains).
        Lambda: Λ of the signals (3.1), shared by all models.
        theta_D_bounds: (lower, upper) of the projection (3.34)–(3.36); they should
            satisfy Assumption 3.1 (see :func:`mmac.certificate.certify_inertia_box`).
            ``None`` disables projection (D̂ may then become singular).
        theta_bounds, theta_C_bounds: optional boxes on θ and θ_C (same projection).
        lam: forgetting factor λ ≥ 0 of the cost (4.16).
        T_min: dwell time between switches (rounded to whole ticks of dt).
        eps0: switching stops for good once every J_(i) ≤ eps0.
        dt: control period (one tick).
        trajectory: the desired trajectory (may also be bound by :meth:`reset`).

    The gains, boxes, Λ, λ, T_min and ε0 are fixed at construction (the compiled step
    binds them once, :class:`_StepConstants`): assigning one later raises
    :class:`ConfigurationError`; build a new controller to change them.
    """

    Lambda, K0, Lambda1, Gamma, Gamma_D, Gamma_C = (_Fixed() for _ in range(6))
    theta_D_bounds, theta_bounds, theta_C_bounds, lam, T_min, eps0 = (_Fixed() for _ in range(6))

    def __init__(
        self,
        par: Parametrization,
        models: Sequence[AdaptiveModel],
        *,
        Lambda=1.0,
        theta_D_bounds=None,
        theta_bounds=None,
        theta_C_bounds=None,
        lam: float = 0.5,
        T_min: float = 0.0,
        eps0: float = 0.0,
        dt: float = 1e-3,
        trajectory=None,
    ):
        super().__init__(par, Lambda=Lambda, dt=dt, trajectory=trajectory)
        if isinstance(models, AdaptiveModel):
            raise ConfigurationError("models: expected a sequence of AdaptiveModel, got one AdaptiveModel (use [model])")
        try:
            models = list(models)
        except TypeError as exc:
            raise ConfigurationError(f"models: expected a sequence of AdaptiveModel, got {type(models).__name__}") from exc
        if not models:
            raise ConfigurationError("models: expected at least one AdaptiveModel, got none (N = 0)")
        for i, mo in enumerate(models):
            if not isinstance(mo, AdaptiveModel):
                raise ConfigurationError(f"models[{i}] (model {i + 1}): expected an AdaptiveModel, got {type(mo).__name__}")
        n, m, mD, mC = self.nv, par.m, par.m_D, par.m_C
        self.N = len(models)
        self.lam = check_scalar(lam, "lam (λ of the cost 4.16)", nonnegative=True)
        self.T_min = check_scalar(T_min, "T_min (dwell time)", nonnegative=True)
        self.eps0 = check_scalar(eps0, "eps0", nonnegative=True)
        dwell = self.T_min / self.dt
        if not dwell < 2**62:
            raise ConfigurationError(f"T_min: expected at most 2^62 control periods, got T_min / dt = {dwell:.3g}")
        self.dwell_ticks = round(dwell)
        self.theta_D_bounds = _bounds(theta_D_bounds, mD, "theta_D_bounds")
        self.theta_bounds = _bounds(theta_bounds, m, "theta_bounds")
        self.theta_C_bounds = _bounds(theta_C_bounds, mC, "theta_C_bounds")

        def stack(attr, shape, label):
            return np.stack([check_matrix(getattr(mo, attr), shape, f"model {i + 1} {label}") for i, mo in enumerate(models)])

        self.K0 = stack("K0", (n, n), "K0")
        self.Lambda1 = stack("Lambda1", (n, n), "Lambda1")
        self.Gamma = stack("Gamma", (m, m), "Gamma")
        self.Gamma_D = stack("Gamma_D", (mD, mD), "Gamma_D")
        self.Gamma_C = stack("Gamma_C", (mC, mC), "Gamma_C")
        for i in range(self.N):
            _check_spd(self.K0[i], f"model {i + 1} K0")
            _check_stable(self.Lambda1[i], f"model {i + 1} Lambda1")
            for G, label, box in (
                (self.Gamma[i], "Gamma", self.theta_bounds),
                (self.Gamma_D[i], "Gamma_D", self.theta_D_bounds),
                (self.Gamma_C[i], "Gamma_C", self.theta_C_bounds),
            ):
                _check_spd(G, f"model {i + 1} {label}")
                if box is not None and np.abs(G - np.diag(np.diag(G))).max() > 0:
                    raise ConfigurationError(f"model {i + 1} {label} must be diagonal when its estimate is projected (3.34)")

        theta0 = np.stack([check_vector(mo.theta, m, f"model {i + 1} theta") for i, mo in enumerate(models)])
        thetaD0 = np.stack([check_vector(mo.theta_D, mD, f"model {i + 1} theta_D") for i, mo in enumerate(models)])
        thetaC0 = np.stack([check_vector(mo.theta_C, mC, f"model {i + 1} theta_C") for i, mo in enumerate(models)])
        shat0 = np.stack([
            np.zeros(n) if mo.s_hat is None else check_vector(mo.s_hat, n, f"model {i + 1} s_hat") for i, mo in enumerate(models)
        ])
        for arr, box, label in ((thetaD0, self.theta_D_bounds, "theta_D"), (theta0, self.theta_bounds, "theta"), (thetaC0, self.theta_C_bounds, "theta_C")):
            if box is None:
                continue
            clipped = np.clip(arr, box[0], box[1])
            for i in np.flatnonzero(np.any(clipped != arr, axis=1)):
                warnings.warn(
                    f"model {i + 1}: {label}(0) = {arr[i]} lies outside its projection box; clipped to {clipped[i]} "
                    "(projection needs it inside, SPEC §5 convention)",
                    stacklevel=2,
                )
            arr[...] = clipped

        # flat continuous state, model by model: x.reshape(N, K) has rows
        # [s_hat (n) | theta (m) | theta_D (mD) | theta_C (mC) | J (1)], K = n + m + mD + mC + 1;
        # θ_all = [θ | θ_D | θ_C] is the row order of the stacked regressor (StepRegressors)
        self._K = K = n + m + mD + mC + 1
        edges = np.cumsum([0, n, m, mD, mC, 1])
        self._cols = tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(edges))
        self._J = slice(K - 1, None, K)  # J of every model in the flat state
        self._x0 = np.hstack([shat0, theta0, thetaD0, thetaC0, np.zeros((self.N, 1))]).ravel()
        # each model's Y_C(q, q̇, ŝ_(i)) from Pinocchio (2 N calls) instead of the Coriolis
        # basis (2 nv calls, of which W_in needs 2 anyway) when that saves at least 6 calls,
        # N + 3 < nv: below that the per-model bookkeeping (about 2 µs a model) eats the
        # saving (measured on the Panda and the UR5, README "Performance")
        self._coriolis_basis = self.N + 3 >= n
        # Γ_all = blockdiag(Γ, Γ_D, Γ_C) per model, by its diagonals when every one is
        # diagonal (adaptive_laws): the other is an empty placeholder
        G_all = np.stack([scipy.linalg.block_diag(self.Gamma[i], self.Gamma_D[i], self.Gamma_C[i])
                          for i in range(self.N)]).reshape(self.N, m + mD + mC, m + mD + mC)
        d = _diagonal(G_all)
        self._G_diag, self._G_full = (d, np.zeros((0, 0, 0))) if d is not None else (np.zeros((0, 0)), G_all)
        self._empty3 = np.zeros((0, 0, 0))
        # the boxes of θ_all (±inf where a block is free), empty without any box
        boxes = (self.theta_bounds, self.theta_D_bounds, self.theta_C_bounds)
        self._theta_box = (np.zeros(0), np.zeros(0))  # no box: empty
        if any(b is not None for b in boxes):
            self._theta_box = tuple(
                np.concatenate([np.full(size, side * np.inf) if b is None else b[k] for b, size in zip(boxes, (m, mD, mC))])
                for k, side in ((0, -1), (1, 1))
            )
        # the box of the flat state: projection boxes (3.34), J ≥ 0, everything else free
        row_lo, row_hi = np.full(K, -np.inf), np.full(K, np.inf)
        if self._theta_box[0].size:
            row_lo[n : K - 1], row_hi[n : K - 1] = self._theta_box
        row_lo[K - 1] = 0.0
        self.state_lower, self.state_upper = np.tile(row_lo, self.N), np.tile(row_hi, self.N)
        self._state_box = (self.state_lower, self.state_upper)
        self._D_hat = np.zeros((self.N, n, n))  # D̂_(i) of the last evaluation (the simulation's guard reads it)
        # update()'s outputs (u, ẋ, s̃), reused: ẋ alternates between two, as the next
        # tick's Adams–Bashforth update reads the last two (_tick_outputs)
        self._outputs = (np.empty(n), (np.empty(self._x0.size), np.empty(self._x0.size)), np.empty((self.N, n)))
        self._v_row = np.empty((1, n))  # v of (3.1) for W_C(q, q̇, v) without the Coriolis basis
        self._bind()
        self.reset()

    _rebound = ("_step_consts", "_hot_basis", "_hot_inertia")

    def _bind(self) -> None:
        # _step's constants, with and without the Coriolis basis (the gains, boxes and D̂ are
        # bound here once: they are fixed at construction)
        self._hot_basis = self.par.hot_buffers(True)  # what _step reads (Parametrization.hot_buffers)
        self._hot_inertia = self.par.hot_buffers(False)
        self._step_consts = {
            basis: _step_constants(self.Lambda, S, W_v, plus, minus, basis, cols, np.ascontiguousarray(HT), pf,
                                   self.K0, self.Lambda1, self._G_diag, self._G_full, *self._theta_box, self.lam, self._D_hat)
            for basis, (S, W_v, plus, minus, _, cols, HT, pf) in ((True, self._hot_basis), (False, self._hot_inertia))
        }

    # ---- state layout ---------------------------------------------------------------
    def unpack(self, x: np.ndarray):
        """Views (s_hat (N, n), theta (N, m), theta_D (N, m_D), theta_C (N, m_C), J (N,))
        into a flat state vector (also of a (T, N K) stack of them: (T, N, ·) views)."""
        X = x.reshape(x.shape[:-1] + (self.N, self._K))
        parts = tuple(X[..., sl] for sl in self._cols)
        return parts[:4] + (parts[4][..., 0],)

    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    @property
    def _state_size(self) -> int:
        return self._x0.size

    def initial_sigma(self) -> int:
        return 0

    def _tick_outputs(self, tick: int):
        # ẋ of tick k goes where that of k − 2 was: update() has used it by then
        u, f, s_tilde = self._outputs
        return u, f[tick & 1], s_tilde

    def clip(self, x: np.ndarray) -> np.ndarray:
        """Keep projected estimates inside their boxes and J ≥ 0, in place (RK stages
        may overshoot slightly)."""
        np.maximum(x, self.state_lower, out=x)
        return np.minimum(x, self.state_upper, out=x)

    # ---- the equations ------------------------------------------------------------
    def _rhs_fast(self, t, q, dq, x, sigma, u_applied=None, lead=0, clip=None, out=None):
        """(u, ẋ, s̃) of all N models at (t, q, q̇, x): the step's Pinocchio calls
        (:meth:`LinkRegressor.fill`, shared by every model), then one compiled call
        (:func:`_step`) for the equations (4.13), (4.1), (4.9)–(4.11), (4.16). The hot
        path of :meth:`update`, :meth:`rhs` and the simulation. ``u`` is the applied
        torque u_(σ) (4.17), or ``u_applied`` if given (the predictors (4.1) are driven
        by the torque actually applied). ``lead``, ``clip``: see :func:`_step` (the
        simulation's :meth:`_ydot`). ``out``: (u, ẋ, s̃) to write into (:meth:`_tick_outputs`),
        or None for new arrays."""
        clip = self._no_box if clip is None else clip
        qd, dqd, ddqd = self._desired(t)
        reg = self.par._reg
        basis = self._coriolis_basis
        if basis:
            reg.fill(q, dq)
            W_Cm = self._empty3
        else:  # v first, for W_C(q, q̇, v); then each model's W_C(q, q̇, ŝ_(i)) (3.10)
            _reference_velocity(q, dq, qd, dqd, ddqd, self.Lambda, self._v_row)
            reg.fill(q, dq, self._v_row)
            W_Cm = self.par.coriolis_link(q, dq, x.reshape(self.N, self._K)[:, : self.nv])
        e1 = self._empty1
        u, dx, s_tilde = (np.empty(self.nv), np.empty(lead + x.size), np.empty((self.N, self.nv))) if out is None else out
        x_lo, x_hi = clip
        saturated = _step(
            q, dq, qd, dqd, ddqd, self._step_consts[basis], x, W_Cm, sigma,
            e1 if u_applied is None else fast_vector(u_applied, self.nv, "u_applied"),
            e1 if self.torque_limit is None else self.torque_limit, lead, x_lo, x_hi, u, dx, s_tilde,
        )
        if saturated >= 0:
            self._saturated = bool(saturated)
        return u, dx, s_tilde

    def _ydot(self, t, y, sigma):
        """The simulation's joint derivative ẏ of y = [q, q̇, x] (q̈ left to fill), the torque
        and s̃, with x clipped into its box in place (:meth:`_rhs_fast`)."""
        n = self.nv
        u, dy, s_tilde = self._rhs_fast(t, y[:n], y[n : 2 * n], y[2 * n :], sigma, None, 2 * n, self._state_box)
        return dy, u, s_tilde

    def decide(self, tick: int, t: float) -> None:
        """Switching (4.17) at a control tick: σ = argmin_k J_(k), at least ``dwell_ticks``
        after the last switch (or t = 0), never once every J_(i) ≤ ε0."""
        if self._stopped or self.N == 1:
            return
        if self.eps0 > 0 and np.all(self._x[self._J] <= self.eps0):
            self._stopped = True
            return
        if tick - self._last_switch < self.dwell_ticks:
            return
        best = _least_cost(self._x, self._K, self._sigma)
        if best != self._sigma:
            self._switches.append(Switch(t, tick, self._sigma, best, tuple(float(j) for j in self._x[self._J])))
            self._sigma = best
            self._last_switch = tick

    # ---- inspection -----------------------------------------------------------------
    @property
    def state(self) -> ControllerState:
        """A snapshot of the evolving state (copies)."""
        s_hat, theta, theta_D, theta_C, J = (a.copy() for a in self.unpack(self._x))
        return ControllerState(
            t=self._t,
            tick=self._tick,
            sigma=self._sigma,
            theta=theta,
            theta_D=theta_D,
            theta_C=theta_C,
            s_hat=s_hat,
            s_tilde=self._s_tilde.copy(),
            J=J,
            u=None if self._u is None else self._u.copy(),
            switches=list(self._switches),
        )

    @property
    def switching_stopped(self) -> bool:
        return self._stopped
