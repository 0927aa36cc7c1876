"""The numerical search behind :func:`mmac.certificate.certify_inertia_box`.

Two directions, as the certificate's module docstring explains: over the θ_D box the
minimum of the concave λ_min(D̂(q, θ_D)) is at a vertex, found exactly in batches
(:func:`descend` for an incumbent, an LDLᵀ screen of the other vertices,
:func:`vertex_minima`); over the joint space it is sampled (:func:`q_samples`) and
the worst samples refined by a bounded local search (:func:`refine_minimum`).
Every function works on stacks of matrices, one per sampled q.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

from .parametrization import Parametrization

#: What samples q over the joint ranges, for the error of a prismatic joint without limits
#: (a revolute one is sampled over one turn: :meth:`mmac.Robot.sampling_bounds`).
SAMPLER = "the Assumption 3.1 check (certify_inertia_box, mmac check-bounds)"

CHUNK_FLOATS = 1 << 22  # entries of one batch of matrices handed to eigvalsh (32 MB)
REFINE_STARTS = 3
BRUTE_VERTICES = 64  # up to this many vertices per q, eigvalsh all of them (no screening)
SCREEN_TOL = 1e-10  # relative slack of the LDLᵀ screen (rounding is ~1e-15 relative)
DESCENT_STEPS = 50


def terms(par: Parametrization, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D0, Dj) at each row of Q: shapes (n, nv, nv), (n, m_D, nv, nv), symmetrized."""
    n, nv = Q.shape[0], par.nv
    D0 = np.empty((n, nv, nv))
    Dj = np.empty((n, par.m_D, nv, nv))
    for i, q in enumerate(Q):
        D0[i], Dj[i] = par.D_hat_terms(q)
    D0 = 0.5 * (D0 + np.swapaxes(D0, -1, -2))
    Dj = 0.5 * (Dj + np.swapaxes(Dj, -1, -2))
    return D0, Dj


def chunks(n: int, per_item: int):
    step = max(1, CHUNK_FLOATS // max(1, per_item))
    for s in range(0, n, step):
        yield slice(s, min(n, s + step))


def signs(k: int) -> np.ndarray:
    """(2^k, k) sign vectors; row v has s_i = +1 where bit i of v is set."""
    bits = (np.arange(2**k)[:, None] >> np.arange(k)[None, :]) & 1
    return 2.0 * bits - 1.0


def vertex_index(s: np.ndarray) -> np.ndarray:
    """Row index in :func:`signs` of each sign vector (last axis)."""
    return ((s > 0).astype(np.int64) << np.arange(s.shape[-1])).sum(axis=-1)


def norms(Dj: np.ndarray) -> np.ndarray:
    """‖D_j(q_i)‖₂ (symmetric D_j): shape Dj.shape[:-2]."""
    out = np.zeros(Dj.shape[:-2])
    if out.size:
        flat, res = Dj.reshape(-1, *Dj.shape[-2:]), out.reshape(-1)
        for sl in chunks(flat.shape[0], Dj.shape[-1] ** 2):
            ev = np.linalg.eigvalsh(flat[sl])
            res[sl] = np.maximum(np.abs(ev[:, 0]), np.abs(ev[:, -1]))
    return out


def vertex_lambdas(Dc: np.ndarray, rD: np.ndarray, S: np.ndarray) -> np.ndarray:
    """λ_min(Dc_i + Σ_j S_vj rD_ij) for all q_i × sign rows S_v: (n, n_vert)."""
    n, nv = Dc.shape[0], Dc.shape[-1]
    out = np.empty((n, S.shape[0]))
    for sl in chunks(n, S.shape[0] * nv * nv):
        Dh = Dc[sl, None] + np.einsum("vj,qjab->qvab", S, rD[sl], optimize=True)
        out[sl] = np.linalg.eigvalsh(Dh)[..., 0]
    return out


def descend(Dc: np.ndarray, rD: np.ndarray, s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Local descent of λ_min(Dc_i + Σ_j s_j rD_ij) over sign vectors s ∈ {±1}^k, per q_i.

    From s (default: the centre, s = 0) it moves to the vertex minimizing the
    linearization uᵀ(Dc + Σ s_j rD_j)u, u the current lowest eigenvector. By concavity
    λ_min(new) ≤ λ_min(old) + (linear decrease) ≤ λ_min(old): it never goes up, and
    stops at a vertex no worse than any of its neighbours along the supergradient.
    Returns (s, λ_min at s): shapes (n, k), (n,).
    """
    n, k = rD.shape[:2]
    s = np.zeros((n, k)) if s is None else np.array(s, dtype=float)
    best_s, best = np.ones((n, k)), np.full(n, np.inf)
    for _ in range(DESCENT_STEPS):
        w, U = np.linalg.eigh(Dc + np.einsum("qj,qjab->qab", s, rD))
        vertex = np.all(s != 0, axis=1)
        better = vertex & (w[:, 0] < best)
        best[better], best_s[better] = w[better, 0], s[better]
        u = U[..., 0]
        g = np.einsum("qa,qjab,qb->qj", u, rD, u)
        s_new = np.where(g > 0, -1.0, np.where(g < 0, 1.0, np.where(s == 0, 1.0, s)))
        if np.array_equal(s_new, s):
            break
        s = s_new
    else:
        w = np.linalg.eigvalsh(Dc + np.einsum("qj,qjab->qab", s, rD))
        better = w[:, 0] < best
        best[better], best_s[better] = w[better, 0], s[better]
    return best_s, best


def pd_packed(X: np.ndarray, nv: int) -> np.ndarray:
    """Positive definiteness of symmetric matrices stored as their upper triangles.

    X: (nv(nv+1)/2, ...) rows in ``np.triu_indices(nv)`` order, destroyed. LDLᵀ
    elimination without pivoting, vectorized over the trailing axes; a matrix is PD
    iff every pivot is positive (backward stable like Cholesky).
    """
    pos = np.zeros((nv, nv), dtype=int)
    pos[np.triu_indices(nv)] = np.arange(nv * (nv + 1) // 2)
    ok = X[pos[0, 0]] > 0
    with np.errstate(all="ignore"):
        for k in range(nv - 1):
            inv = 1.0 / np.where(ok, X[pos[k, k]], 1.0)
            rows = X[pos[k, k + 1 :]]
            ii, jj = np.triu_indices(nv - k - 1)
            X[pos[k + 1 + ii, k + 1 + jj]] -= (rows * inv)[ii] * rows[jj]
            ok &= X[pos[k + 1, k + 1]] > 0
    return ok


def vertex_minima(Dc: np.ndarray, rD: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact min over s ∈ {±1}^k of λ_min(Dc_i + Σ_j s_j rD_ij) and its vertex index, per q_i.

    ``scale`` (n,) bounds ‖Dc_i + Σ_j s_j rD_ij‖ (it sets the screening slack). Up to
    ``BRUTE_VERTICES`` vertices, all are handed to eigvalsh. Beyond, :func:`descend`
    gives an incumbent t_i, a batched LDLᵀ test of Dc_i + Σ s_j rD_ij − (t_i + δ_i) I
    discards every vertex whose λ_min exceeds it, and only the rest go to eigvalsh:
    the same minimum, usually at a fraction of the cost.
    """
    n, k, nv = rD.shape[0], rD.shape[1], Dc.shape[-1]
    if k == 0:
        return np.linalg.eigvalsh(Dc)[:, 0], np.zeros(n, dtype=np.int64)
    S = signs(k)
    if S.shape[0] <= BRUTE_VERTICES:
        lam = vertex_lambdas(Dc, rD, S)
        return lam.min(axis=1), lam.argmin(axis=1)
    s, best = descend(Dc, rD)
    arg = vertex_index(s)
    iu = np.triu_indices(nv)
    n_up = iu[0].size
    thr = best + SCREEN_TOL * scale
    base = (Dc - thr[:, None, None] * np.eye(nv))[:, iu[0], iu[1]]  # (n, n_up)
    rDp = rD[:, :, iu[0], iu[1]]  # (n, k, n_up)
    for sl in chunks(n, S.shape[0] * n_up * 3):
        X = np.matmul(np.transpose(rDp[sl], (2, 0, 1)), S.T)  # (n_up, nq, n_vert)
        X += base[sl].T[:, :, None]
        qi, vi = np.nonzero(~pd_packed(X, nv))
        del X
        if not qi.size:
            continue
        qi = qi + sl.start
        lam = np.empty(qi.size)
        for sub in chunks(qi.size, nv * nv):
            lam[sub] = np.linalg.eigvalsh(Dc[qi[sub]] + np.einsum("pj,pjab->pab", S[vi[sub]], rD[qi[sub]]))[:, 0]
        order = np.lexsort((lam, qi))  # by q, then λ: the first of each q is its minimum
        first = order[np.r_[True, qi[order][1:] != qi[order][:-1]]]
        better = lam[first] < best[qi[first]]
        best[qi[first][better]] = lam[first][better]
        arg[qi[first][better]] = vi[first][better]
    return best, arg


def q_samples(par: Parametrization, samples: int, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """Grid (nv ≤ 3, at most ``samples`` points, odd count per axis) plus ``samples`` random q."""
    lo, hi = par.robot.sampling_bounds(required_by=SAMPLER)
    nv = lo.size
    parts, n_grid = [], 0
    if 1 <= nv <= 3:
        k = int(np.floor(samples ** (1.0 / nv) + 1e-9))
        k = k if k % 2 else k - 1  # odd: the mid-range is on the grid
        if k >= 3:
            axes = [np.linspace(lo[i], hi[i], k) for i in range(nv)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, nv)
            parts.append(grid)
            n_grid = grid.shape[0]
    parts.append(rng.uniform(lo, hi, size=(samples, nv)))
    return np.vstack(parts), n_grid


def refine_minimum(fun, starts: np.ndarray, lo: np.ndarray, hi: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, float]:
    """Bounded Nelder–Mead from each start; the best (q, value) found (never worse than the starts)."""
    best_q, best_f = None, np.inf
    nv = lo.size
    for x0 in starts:
        f0 = fun(x0)
        if f0 < best_f:
            best_q, best_f = x0.copy(), f0
        simplex = np.vstack([x0, x0 + np.diag(h)])
        over = simplex > hi
        simplex[over] -= 2 * np.broadcast_to(h, simplex.shape)[over]
        simplex = np.clip(simplex, lo, hi)
        res = scipy.optimize.minimize(
            fun,
            x0,
            method="Nelder-Mead",
            bounds=list(zip(lo, hi)),
            options={"initial_simplex": simplex, "xatol": 1e-10, "fatol": 1e-15, "maxfev": 300 * nv + 200},
        )
        x = np.clip(res.x, lo, hi)
        fx = fun(x)
        if fx < best_f:
            best_q, best_f = x, fx
    return best_q, best_f


def distinct_worst(Q: np.ndarray, values: np.ndarray, count: int, h: np.ndarray) -> np.ndarray:
    """Up to ``count`` lowest-valued rows of Q, pairwise more than one sample spacing apart."""
    picked = []
    for i in np.argsort(values, kind="stable"):
        if all(np.any(np.abs(Q[i] - Q[j]) > h) for j in picked):
            picked.append(i)
            if len(picked) == count:
                break
    return Q[picked]


# ---------------------------------------------------------------------- cache
