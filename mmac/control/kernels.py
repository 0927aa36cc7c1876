"""The equations of the thesis's adaptive models, compiled with numba: one implementation.

Each function is cited at the equation it implements and batched over a leading model
axis (numpy costs about 1 µs an operation on arrays this small). With
``NUMBA_DISABLE_JIT=1`` the same functions run as plain Python (slowly, for a
debugger). Arguments are float64 C-contiguous arrays; an optional input is an empty
array. They are inlined into the compiled step (:func:`mmac.control.step.adaptive_step`).

Editing: numba's disk cache is keyed to the file of the function it compiled, so an
edit to a helper that the step inlines from another module (this one,
:mod:`mmac.control.linalg`, :func:`mmac.regressors.polarized`,
:func:`mmac.workspace.inertial_regressor`) can leave the step's cached code stale
(numba issue #1833): delete the ``__pycache__/*.nbi`` and ``*.nbc`` files after such an edit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .linalg import matmul, matvec, solve


@njit(cache=True, error_model="numpy", inline="always")
def project(x: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Projected adaptive law (3.34)–(3.36), componentwise: returns ẋ = g + f.

    f_i = 0 inside (a_i, b_i), or at a_i with g_i ≥ 0, or at b_i with g_i ≤ 0 (erratum,
    docs/conventions.md#erratum-3-36: the text says ≥ at the upper bound); otherwise f_i = −g_i, so the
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
    """Signals (3.1), with the erratum "u s = q̇ − v" read as s = q̇ − v (docs/conventions.md#erratum-3-1):
    (e, ė, v, v̇, s) = (q − q_d, q̇ − q̇_d, q̇_d − Λ e, q̈_d − Λ ė, q̇ − v), new arrays."""
    n = q.shape[0]
    out = np.empty((5, n))
    return signals_into(q, dq, qd, dqd, ddqd, Lambda, out[0], out[1], out[2], out[3], out[4])


@njit(cache=True, error_model="numpy", inline="always")
def signals_into(q, dq, qd, dqd, ddqd, Lambda, e, de, v, dv, s):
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
def reference_velocity(q, dq, qd, dqd, ddqd, Lambda, out):
    """v of the signals (3.1) into ``out`` (1, nv), for the Python side of the hot path:
    W_C(q, q̇, v) is evaluated there when there is no Coriolis basis. (Into a buffer:
    :func:`signals` called from Python would box its five arrays, about 1.5 µs.)"""
    v = signals(q, dq, qd, dqd, ddqd, Lambda)[2]
    for j in range(v.shape[0]):
        out[0, j] = v[j]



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
        solve(D_hat[i], r, LU, d)
        for j in range(n):
            ds[i, j] = d[j] + neg_L1_s_hat[i, j]
    return ds


@njit(cache=True, error_model="numpy", inline="always")
def block_ranges(cols, p):
    """(r1, rf, r2): ``cols`` is partitioned by block in layout order (Parametrization.layout),
    its entries below r1 in [π_in | π_g] (< 2 p), then θ's friction columns up to rf
    (≥ 4 p: 4 p + FrictionColumns.codes; rf = r1 without them), below r2 in π_D (< 3 p),
    the rest in π_C."""
    M = cols.shape[0]
    r1 = 0
    while r1 < M and cols[r1] < 2 * p:
        r1 += 1
    rf = r1
    while rf < M and cols[rf] >= 4 * p:
        rf += 1
    r2 = rf
    while r2 < M and cols[r2] < 3 * p:
        r2 += 1
    return r1, rf, r2


@njit(cache=True, error_model="numpy", inline="always")
def friction_terms(dq, cols, p, eps, r1, rf, phi):
    """The friction columns' entries at q̇ (docs/friction.md), phi[r] for r in [r1, rf):
    q̇_j (viscous, code j) or tanh(q̇_j / ε) (Coulomb, code nv + j) of joint j, with
    code = cols[r] − 4 p. Y_f θ_f is then Σ_r phi[r] θ_r e_j and Y_fᵀ s̃ has entries phi[r] s̃_j.
    Returns phi."""
    n = dq.shape[0]
    for r in range(r1, rf):
        code = cols[r] - 4 * p
        j = code % n
        phi[r] = dq[j] if code < n else np.tanh(dq[j] / eps)
    return phi


@njit(cache=True, error_model="numpy", inline="always")
def upper_rows(W_D, out):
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
    Wᵀ s̃ is [W_catᵀ s̃ | Σ_k dŝ_k W_D[k]ᵀ s̃ | Σ_k ŝ_k W_C[k]ᵀ s̃] (:func:`link_parameters`
    gives the layout); θ's friction entries (docs/friction.md) take Y_fᵀ s̃ from ``w.phi``
    (:func:`friction_terms`). The D block comes from the rows j ≥ k of W_D, ``W_Dt``
    (:func:`upper_rows`), as Σ_{j≥k} (dŝ_k s̃_j + dŝ_j s̃_k [j ≠ k]) W_D[k, j]; the C
    block from each model's W_C(q, q̇, ŝ_(i)) ``W_Cm`` (N, nv, p) when W_C (the basis)
    is empty. ``HT`` = Hᵀ of all four blocks (empty: H = I).
    Γ_all = blockdiag(Γ, Γ_D, Γ_C) per model, as its diagonals ``G_diag`` (N, M) or,
    if that is empty, in full ``G_full`` (N, M, M); with both, Γ_D is block diagonal by
    bodies of ten (θ_D in link parameters, mmac.physical) and ``G_full`` (N, m_D, 10) holds
    each row of Γ_D within its body's block (the θ_D entries of ``G_diag`` are then unused). ``w``: the step's scratch arrays
    (:class:`StepConstants`); returns its ``dtheta``."""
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
    # Wᵀ s̃ by blocks of the layout of link_parameters: [in | g] (2 p), D (p), C (p)
    g_W = matmul(s_tilde, Wcat, w.g_W)
    g_D = matmul(V_D, W_Dt, w.g_D)
    g_C = w.g_C
    if W_C.shape[0] > 0:
        V_C = w.V_C  # ŝ_k s̃_j at k n + j
        for i in range(N):
            for k in range(n):
                for j in range(n):
                    V_C[i, k * n + j] = s_hat[i, k] * s_tilde[i, j]
        matmul(V_C, W_C.reshape((n * n, p)), g_C)
    else:
        for i in range(N):
            matvec(W_Cm[i].T, s_tilde[i], g_C[i])
    out, gathered, mapped = w.dtheta, w.gathered, w.mapped
    r1, rf, r2 = block_ranges(cols, p)
    for i in range(N):
        for r in range(r1):
            gathered[r] = g_W[i, cols[r]]
        for r in range(r1, rf):  # θ's friction columns: (Y_fᵀ s̃)_r = phi[r] s̃_j (friction_terms)
            gathered[r] = w.phi[r] * s_tilde[i, (cols[r] - 4 * p) % n]
        for r in range(rf, r2):
            gathered[r] = g_D[i, cols[r] - 2 * p]
        for r in range(r2, M):
            gathered[r] = g_C[i, cols[r] - 3 * p]
        grad = gathered
        if HT.shape[0] > 0:
            grad = matvec(HT, gathered, mapped)
        if G_diag.shape[0] > 0:  # (3.35): −Γ_all times the gradient
            for c in range(M):
                out[i, c] = -G_diag[i, c] * grad[c]
            if G_full.shape[0] > 0:  # Γ_D by bodies of ten (mmac.physical): row r of θ_D within its body's block
                for r in range(r2 - rf):
                    base = rf + 10 * (r // 10)
                    acc = 0.0
                    for d in range(10):
                        acc -= G_full[i, r, d] * grad[base + d]
                    out[i, rf + r] = acc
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
def link_parameters(theta_all, cols, HT, pf, P_cat, P_D, P_C, Hth):
    """Each model's estimates as link-parameter vectors, by block: [π_in | π_g] (N, 2 p),
    π_D (N, p) and π_C (N, p), each contiguous (the products take them as they are):
    π = S_cols H θ_all + π_fixed, so that W π is the block's regressor times its estimate
    plus its known remainder (Y = W[:, cols] H, BlockMap): [W_in | W_g] [π_in; π_g] =
    Y θ + y0 (3.3), Σ_c W_D[k, :, c] π_D[c] = D̂ e_k (3.14), and W_C likewise Ĉ e_k (3.16).
    Into P_cat, P_D, P_C, with the scratch Hth (M,)."""
    N, M = theta_all.shape
    p = pf.shape[0] // 4
    r1, rf, r2 = block_ranges(cols, p)
    for i in range(N):
        for c in range(2 * p):
            P_cat[i, c] = pf[c]
        for c in range(p):
            P_D[i, c] = pf[2 * p + c]
            P_C[i, c] = pf[3 * p + c]
        h = theta_all[i] if HT.shape[0] == 0 else matvec(HT.T, theta_all[i], Hth)
        for r in range(r1):
            P_cat[i, cols[r]] += h[r]
        for r in range(rf, r2):  # θ's friction entries [r1, rf) are no link parameters
            P_D[i, cols[r] - 2 * p] += h[r]
        for r in range(r2, M):
            P_C[i, cols[r] - 3 * p] += h[r]
    return P_cat, P_D, P_C


