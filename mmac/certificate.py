"""Check Assumption 3.1 for a parameter box: is D̂(q, θ_D) positive definite on it?

Assumption 3.1 of the thesis (§3.2.3, SPEC §3) asks for bounds
``θ_Di ∈ [θ_Di^a, θ_Di^b]`` such that every θ_D in the box keeps the estimated
inertia matrix D̂(q, θ_D) of (3.14) nonsingular. Projection (3.34)–(3.36) keeps
each estimate inside the box, and the proofs of Lemma 3.2, Theorem 3.1 and
Lemma 4.1 rely on D̂ being nonsingular (in fact positive definite) along the
whole run. This module decides, for a given box, whether that holds.

θ_D direction (exact). D̂(q, θ_D) = D0(q) + Σ_j θ_Dj D_j(q) is affine in θ_D and
λ_min is concave on symmetric matrices (a minimum of the linear functions
θ_D ↦ uᵀ D̂ u over unit u), so θ_D ↦ λ_min(D̂(q, θ_D)) is concave and its minimum
over the box is attained at one of its vertices. For up to ``max_vertices``
vertices they are enumerated, which is exact in θ_D. For larger boxes Weyl's
inequality gives a sufficient (conservative) bound,

    λ_min(D̂(q, θ_D)) ≥ λ_min(D̂(q, c)) − Σ_j r_j ‖D_j(q)‖₂,

with c the box centre and r its half-widths.

q direction (sampled, not proven). Both quantities are evaluated on a set of
joint configurations (a grid for nv ≤ 3 plus uniform random draws over the joint
ranges), then the worst few are refined by a bounded local search. A minimum
narrower than the sampling could be missed; the result says how many
configurations were sampled.

Nonsingularity and positive definiteness are the same thing here: the
eigenvalues of D̂ depend continuously on (q, θ_D), D̂(q, θ_D*) = D(q) is positive
definite, and the box and the joint space are connected, so D̂ can only turn
indefinite by passing through a singular matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from .errors import ConfigurationError, check_vector
from .parametrization import Parametrization

__all__ = ["InertiaCertificate", "certify_inertia_box"]

_METHODS = ("auto", "vertices", "weyl")
_CHUNK_FLOATS = 1 << 22  # entries of one batch of matrices handed to eigvalsh (32 MB)
_REFINE_STARTS = 3


@dataclass(frozen=True, eq=False)
class InertiaCertificate:
    """Result of :func:`certify_inertia_box`.

    Attributes:
        passed: ``min_eigenvalue > margin``.
        min_eigenvalue: for ``method="vertices"``, the smallest λ_min(D̂(q, θ_D)) over
            all box vertices and all sampled q (exact in θ_D); for ``method="weyl"``,
            the smallest Weyl lower bound over the sampled q (conservative in θ_D).
        q_worst: (nv,) configuration where ``min_eigenvalue`` was found.
        theta_D_worst: (m_D,) the minimizing vertex (``"vertices"``) or the box
            centre (``"weyl"``).
        method: ``"vertices"`` or ``"weyl"``.
        n_q_samples: number of configurations sampled (grid plus random; the local
            refinement evaluations are not counted).
        n_grid: how many of those formed a regular grid (0 for nv > 3).
        n_vertices: number of vertices of the box (``2**k``, k the number of
            parameters with ``lower < upper``); all of them were evaluated for
            ``"vertices"``, none exhaustively for ``"weyl"``.
        margin: the threshold ``min_eigenvalue`` had to exceed.
        attained_min: the smallest λ_min(D̂(q_worst, θ_D)) found at an actual point
            of the box. Equal to ``min_eigenvalue`` for ``"vertices"``; for ``"weyl"``
            it is an upper estimate of the true minimum (the truth lies between
            ``min_eigenvalue`` and ``attained_min``), so ``attained_min <= margin``
            means the box really violates the requirement at ``q_worst``.
        theta_D_attained: (m_D,) the box point giving ``attained_min``.
        refined: whether the worst samples were refined by local search.
        lower, upper: (m_D,) the box.
        theta_D_names: names of the parameters.
        robot: name of the robot.
    """

    passed: bool
    min_eigenvalue: float
    q_worst: np.ndarray
    theta_D_worst: np.ndarray
    method: str
    n_q_samples: int
    n_grid: int
    n_vertices: int
    margin: float
    attained_min: float
    theta_D_attained: np.ndarray
    refined: bool
    lower: np.ndarray
    upper: np.ndarray
    theta_D_names: tuple[str, ...]
    robot: str

    @property
    def conservative(self) -> bool:
        """True when ``min_eigenvalue`` is a sufficient bound rather than exact in θ_D."""
        return self.method == "weyl"

    @property
    def verdict(self) -> str:
        """``"certified"``, ``"violated"`` (a box point with λ_min ≤ margin was found) or
        ``"inconclusive"`` (the Weyl bound failed but no violating point was found)."""
        if self.passed:
            return "certified"
        return "violated" if self.attained_min <= self.margin else "inconclusive"

    def summary(self) -> str:
        """A one-paragraph report."""
        fmt = lambda a: "[" + ", ".join(f"{x:.6g}" for x in np.asarray(a)) + "]"  # noqa: E731
        k = int(np.sum(self.upper > self.lower))
        head = (
            f"Assumption 3.1 inertia-box check for {self.robot} (m_D = {self.lower.size}, "
            f"{k} non-degenerate interval(s)): {self.verdict.upper()}"
            f" ({'passed' if self.passed else 'failed'}, margin {self.margin:g})."
        )
        if self.method == "vertices":
            body = (
                f" The minimum of λ_min(D̂(q, θ_D)) is {self.min_eigenvalue:.6g}, at q = {fmt(self.q_worst)} "
                f"and the vertex θ_D = {fmt(self.theta_D_worst)}. All {self.n_vertices} vertices of the box "
                "were enumerated; this is exact in θ_D, since λ_min(D̂) is concave in θ_D (D̂ is affine in "
                "θ_D) and so attains its minimum over the box at a vertex."
            )
        else:
            body = (
                f" Weyl's bound λ_min(D̂(q, c)) − Σ_j r_j ‖D_j(q)‖₂ (c the centre, r the half-widths) has "
                f"minimum {self.min_eigenvalue:.6g}, at q = {fmt(self.q_worst)}. This is a conservative "
                f"sufficient bound (the box's {self.n_vertices} vertices were not enumerated): the "
                f"true minimum lies between {self.min_eigenvalue:.6g} and the smallest value found at a "
                f"point of the box, {self.attained_min:.6g} (at θ_D = {fmt(self.theta_D_attained)})."
            )
        grid = f"a {self.n_grid}-point grid plus {self.n_q_samples - self.n_grid} uniform random draws" if self.n_grid else "uniform random draws"
        tail = (
            f" The configuration q is sampled, not proven: {self.n_q_samples} configurations over the joint "
            f"ranges ({grid})"
            + (", with the worst ones refined by local search" if self.refined else "")
            + "; a narrower dip of λ_min between samples could be missed."
        )
        return head + body + tail

    def __str__(self) -> str:
        return self.summary()

    def __repr__(self) -> str:
        return (
            f"InertiaCertificate(passed={self.passed}, min_eigenvalue={self.min_eigenvalue:.6g}, "
            f"method={self.method!r}, n_q_samples={self.n_q_samples}, n_vertices={self.n_vertices})"
        )


# ---------------------------------------------------------------------- helpers
def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _terms(par: Parametrization, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D0, Dj) at each row of Q: shapes (n, nv, nv), (n, m_D, nv, nv), symmetrized."""
    n, nv = Q.shape[0], par.nv
    D0 = np.empty((n, nv, nv))
    Dj = np.empty((n, par.m_D, nv, nv))
    for i, q in enumerate(Q):
        D0[i], Dj[i] = par.D_hat_terms(q)
    D0 = 0.5 * (D0 + np.swapaxes(D0, -1, -2))
    Dj = 0.5 * (Dj + np.swapaxes(Dj, -1, -2))
    return D0, Dj


def _chunks(n: int, per_item: int):
    step = max(1, _CHUNK_FLOATS // max(1, per_item))
    for s in range(0, n, step):
        yield slice(s, min(n, s + step))


def _vertex_lambdas(D0: np.ndarray, Dj: np.ndarray, V: np.ndarray) -> np.ndarray:
    """λ_min(D̂(q_i, V_v)) for all q_i × vertices V_v: (n, n_vert)."""
    n, nv = D0.shape[0], D0.shape[-1]
    out = np.empty((n, V.shape[0]))
    for sl in _chunks(n, V.shape[0] * nv * nv):
        Dh = D0[sl, None] + np.einsum("vj,qjab->qvab", V, Dj[sl], optimize=True)
        out[sl] = np.linalg.eigvalsh(Dh)[..., 0]
    return out


def _weyl_bounds(D0: np.ndarray, Dj: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """λ_min(D̂(q_i, c)) − Σ_j r_j ‖D_j(q_i)‖₂ for each q_i: (n,)."""
    n, m, nv = Dj.shape[0], Dj.shape[1], D0.shape[-1]
    out = np.empty(n)
    for sl in _chunks(n, (m + 1) * nv * nv):
        lam_c = np.linalg.eigvalsh(D0[sl] + np.einsum("j,qjab->qab", c, Dj[sl]))[:, 0]
        if m:
            ev = np.linalg.eigvalsh(Dj[sl])
            norms = np.maximum(np.abs(ev[..., 0]), np.abs(ev[..., -1]))
            out[sl] = lam_c - norms @ r
        else:
            out[sl] = lam_c
    return out


def _q_samples(par: Parametrization, samples: int, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """Grid (nv ≤ 3, at most ``samples`` points, odd count per axis) plus ``samples`` random q."""
    lo, hi = np.asarray(par.robot.lower, float), np.asarray(par.robot.upper, float)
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


def _refine(fun, starts: np.ndarray, lo: np.ndarray, hi: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, float]:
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


def _distinct_worst(Q: np.ndarray, values: np.ndarray, count: int, h: np.ndarray) -> np.ndarray:
    """Up to ``count`` lowest-valued rows of Q, pairwise more than one sample spacing apart."""
    picked = []
    for i in np.argsort(values, kind="stable"):
        if all(np.any(np.abs(Q[i] - Q[j]) > h) for j in picked):
            picked.append(i)
            if len(picked) == count:
                break
    return Q[picked]


# ---------------------------------------------------------------------- API
def certify_inertia_box(
    par: Parametrization,
    lower,
    upper,
    *,
    samples: int = 2000,
    seed: int = 0,
    method: str = "auto",
    max_vertices: int = 4096,
    margin: float = 0.0,
    refine: bool = True,
) -> InertiaCertificate:
    """Check Assumption 3.1 for the box ``lower ≤ θ_D ≤ upper``: does D̂(q, θ_D) of (3.14)
    stay positive definite (hence nonsingular) for every θ_D in it and every q?

    Assumption 3.1 (thesis §3.2.3) requires the projection bounds θ_Di ∈ [θ_Di^a, θ_Di^b]
    of (3.36) to keep D̂(q, θ_D) nonsingular; Lemma 3.2, Theorem 3.1 and Lemma 4.1 rest on
    it. Since D̂ is affine in θ_D and λ_min is concave on symmetric matrices,
    θ_D ↦ λ_min(D̂(q, θ_D)) is concave, and its minimum over the box is attained at a
    vertex. Hence:

    * ``method="vertices"`` enumerates all 2^k vertices (k = number of parameters with
      ``lower < upper``): exact in θ_D.
    * ``method="weyl"`` uses Weyl's inequality,
      ``λ_min(D̂(q, θ_D)) ≥ λ_min(D̂(q, c)) − Σ_j r_j ‖D_j(q)‖₂`` with c the box centre
      and r the half-widths: a sufficient, conservative bound, for boxes with too many
      vertices.
    * ``method="auto"`` enumerates vertices when ``2^k ≤ max_vertices``, else uses Weyl.

    In q the check is sampled, not proven: a grid over the joint ranges
    ``par.robot.lower``–``par.robot.upper`` (for nv ≤ 3, at most ``samples`` points)
    plus ``samples`` uniform random configurations, the worst few then refined by a
    bounded local search (``refine``).

    Args:
        par: the parametrization whose D̂(q, θ_D) = D0(q) + Σ_j θ_Dj D_j(q) is checked.
        lower, upper: (m_D,) bounds of the box, in the order of ``par.theta_D_names``.
        samples: number of random configurations (and the grid budget for nv ≤ 3).
        seed: seed of the random configurations.
        method: ``"auto"``, ``"vertices"`` or ``"weyl"``.
        max_vertices: the most vertices ``"auto"`` (and ``"vertices"``) will enumerate.
        margin: the box passes when the minimum (or bound) exceeds ``margin``.
        refine: locally refine the worst sampled configurations.

    Returns:
        an :class:`InertiaCertificate`; ``str()`` of it is a one-paragraph report.

    Raises:
        ShapeError: ``lower`` or ``upper`` not of shape (m_D,), or not finite.
        ConfigurationError: ``lower[j] > upper[j]``, an unknown ``method``, ``"vertices"``
            asked for a box with more than ``max_vertices`` vertices, ``samples < 1``,
            ``max_vertices < 1`` or a non-finite ``margin``.
    """
    m = par.m_D
    lower = check_vector(lower, m, "lower")
    upper = check_vector(upper, m, "upper")
    names = tuple(par.theta_D_names)
    for j in range(m):
        if lower[j] > upper[j]:
            raise ConfigurationError(
                f"lower[{j}] = {lower[j]:.6g} > upper[{j}] = {upper[j]:.6g} for parameter '{names[j]}': "
                "each lower bound must not exceed its upper bound"
            )
    if method not in _METHODS:
        raise ConfigurationError(f"method must be one of {', '.join(map(repr, _METHODS))}, got {method!r}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ConfigurationError(f"samples must be a positive integer, got {samples!r}")
    if isinstance(max_vertices, bool) or not isinstance(max_vertices, (int, np.integer)) or max_vertices < 1:
        raise ConfigurationError(f"max_vertices must be a positive integer, got {max_vertices!r}")
    try:
        margin = float(margin)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"margin must be a number, got {margin!r}") from exc
    if not np.isfinite(margin):
        raise ConfigurationError(f"margin must be finite, got {margin!r}")

    free = np.flatnonzero(upper > lower)
    k = free.size
    n_vertices = 2**k
    if method == "auto":
        method = "vertices" if n_vertices <= max_vertices else "weyl"
    elif method == "vertices" and n_vertices > max_vertices:
        raise ConfigurationError(
            f"the box has 2^{k} = {n_vertices} vertices, more than max_vertices = {max_vertices}: "
            "use method='weyl' (a conservative bound) or raise max_vertices"
        )

    robot = par.robot
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    rng = np.random.default_rng(seed)
    Q, n_grid = _q_samples(par, int(samples), rng)
    D0, Dj = _terms(par, Q)
    # sample spacing per axis (for the refinement's initial simplex and start separation)
    h = (hi - lo) / max(2.0, Q.shape[0] ** (1.0 / max(1, lo.size)))
    centre = 0.5 * (lower + upper)
    radius = 0.5 * (upper - lower)

    def lam_min(q, theta):
        return float(np.linalg.eigvalsh(par.D_hat(q, theta))[0])

    if method == "vertices":
        bits = (np.arange(n_vertices)[:, None] >> np.arange(k)[None, :]) & 1
        V = np.tile(lower, (n_vertices, 1))
        V[:, free] = lower[free] + bits * (upper - lower)[free]
        lam = _vertex_lambdas(D0, Dj, V)  # (n_q, n_vert)
        per_q = lam.min(axis=1)
        i = int(np.argmin(per_q))
        q_best, v_best, f_best = Q[i].copy(), V[int(np.argmin(lam[i]))].copy(), float(per_q[i])
        if refine:
            starts = _distinct_worst(Q, per_q, _REFINE_STARTS, h)
            # the vertices that are worst somewhere among the starts' neighbourhoods
            rows = np.argsort(per_q, kind="stable")[:50]
            cand = np.unique(np.argsort(lam[rows], axis=1)[:, :4])
            Vc = V[cand]

            def f(q):
                a, b = par.D_hat_terms(q)
                return float(_vertex_lambdas(a[None], b[None], Vc).min())

            q_ref, _ = _refine(f, starts, lo, hi, h)
            a, b = _terms(par, q_ref[None])
            lam_ref = _vertex_lambdas(a, b, V)[0]
            if lam_ref.min() < f_best:
                q_best, v_best, f_best = q_ref, V[int(np.argmin(lam_ref))].copy(), float(lam_ref.min())
        f_best = min(f_best, lam_min(q_best, v_best))  # the reported value is attained exactly
        theta_worst, attained, theta_att = v_best, f_best, v_best
    else:
        bound = _weyl_bounds(D0, Dj, centre, radius)
        i = int(np.argmin(bound))
        q_best, f_best = Q[i].copy(), float(bound[i])
        if refine:
            starts = _distinct_worst(Q, bound, _REFINE_STARTS, h)

            def f(q):
                a, b = _terms(par, q[None])
                return float(_weyl_bounds(a, b, centre, radius)[0])

            q_ref, f_ref = _refine(f, starts, lo, hi, h)
            if f_ref < f_best:
                q_best, f_best = q_ref, f_ref
        theta_worst = centre
        # points of the box at q_best: the centre, the first-order worst vertex, random vertices
        a, b = _terms(par, q_best[None])
        Dc = a[0] + np.einsum("j,jab->ab", centre, b[0])
        _, U = np.linalg.eigh(Dc)
        u = U[:, 0]
        slope = np.einsum("a,jab,b->j", u, b[0], u)
        greedy = centre - radius * np.sign(slope)
        n_rand = int(min(max_vertices, n_vertices))
        signs = rng.choice([-1.0, 1.0], size=(n_rand, m))
        cand = np.vstack([centre, greedy, centre + signs * radius])
        lam_c = _vertex_lambdas(a, b, cand)[0]
        j = int(np.argmin(lam_c))
        attained, theta_att = float(lam_c[j]), cand[j]

    return InertiaCertificate(
        passed=bool(f_best > margin),
        min_eigenvalue=float(f_best),
        q_worst=_frozen(q_best),
        theta_D_worst=_frozen(theta_worst),
        method=method,
        n_q_samples=int(Q.shape[0]),
        n_grid=int(n_grid),
        n_vertices=int(n_vertices),
        margin=margin,
        attained_min=float(attained),
        theta_D_attained=_frozen(theta_att),
        refined=bool(refine),
        lower=_frozen(lower),
        upper=_frozen(upper),
        theta_D_names=names,
        robot=robot.name,
    )
