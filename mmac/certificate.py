"""Check Assumption 3.1 for a parameter box: is D̂(q, θ_D) positive definite on it?

Assumption 3.1 of the thesis (§3.2.3) asks for bounds
``θ_Di ∈ [θ_Di^a, θ_Di^b]`` such that every θ_D in the box keeps the estimated
inertia matrix D̂(q, θ_D) of (3.14) nonsingular. Projection (3.34)–(3.36) keeps
each estimate inside the box, and the proofs of Lemma 3.2, Theorem 3.1 and
Lemma 4.1 rely on D̂ being nonsingular (in fact positive definite) along the
whole run. This module decides, for a given box, whether that holds.

θ_D direction. D̂(q, θ_D) = D0(q) + Σ_j θ_Dj D_j(q) is affine in θ_D and λ_min is
concave on symmetric matrices (a minimum of the linear functions θ_D ↦ uᵀ D̂ u
over unit u), so θ_D ↦ λ_min(D̂(q, θ_D)) is concave and its minimum over the box
is attained at one of its vertices. Three ways to use that, c the box centre and
r its half-widths:

* ``"vertices"``: enumerate all 2^k vertices (k parameters with lower < upper).
  Exact in θ_D.
* ``"weyl"``: Weyl's inequality, λ_min(D̂(q, θ_D)) ≥ λ_min(D̂(q, c)) − Σ_j r_j ‖D_j(q)‖₂.
  A sufficient (conservative) bound; loose, since it pays every ‖D_j‖ in full.
* ``"hybrid"``: split the parameters into E (enumerated) and R (the rest). With
  D̂ = A(θ_E) + B(θ_R), both affine, Weyl on the R part only gives

      λ_min(D̂(q, θ_D)) ≥ λ_min(A(θ_E) + B(c_R)) − Σ_{j∈R} r_j ‖D_j(q)‖₂,

  and the first term is concave in θ_E, so its minimum over the E-box is at one of
  its 2^|E| vertices, which are enumerated. E holds the k parameters with the
  largest max over the sampled q of r_j ‖D_j(q)‖₂, k as large as ``max_vertices``
  allows (2^k ≤ max_vertices). Sufficient, never looser than plain Weyl (k = 0),
  exact when every parameter is enumerated. Enumerating a parameter replaces its
  full Weyl penalty by its actual effect on the smallest eigenvalue, which for
  the heavy parameters (the large links' masses and inertias) is most of the
  difference: on the UR5 the box θ_D* ± (1 % |θ_D*| + 1e-4) has plain-Weyl bound
  −0.075 but hybrid bound +0.0115 (λ_min of the true D is about 0.0158 at its
  worst sampled q).

The vertex minima are computed exactly, in batches: a local descent over the
vertices (each step moves to the vertex minimizing the linearization, which by
concavity never increases λ_min) gives an incumbent per q, a batched LDLᵀ test
discards every vertex whose λ_min is above it, and only the few remaining are
handed to ``eigvalsh``.

q direction (sampled, not proven). The bound is evaluated on a set of joint
configurations (a grid for nv ≤ 3 plus uniform random draws over the joint
ranges), then the worst few are refined by a bounded local search. A minimum
narrower than the sampling could be missed; the result says how many
configurations were sampled.

Nonsingularity and positive definiteness are the same thing here: the
eigenvalues of D̂ depend continuously on (q, θ_D), D̂(q, θ_D*) = D(q) is positive
definite, and the box and the joint space are connected, so D̂ can only turn
indefinite by passing through a singular matrix.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import certificate_search as search
from .errors import ConfigurationError, check_vector
from .parametrization import Parametrization

__all__ = ["CacheInfo", "InertiaCertificate", "cache_clear", "cache_info", "certify_inertia_box"]

_METHODS = ("auto", "vertices", "hybrid", "weyl")


@dataclass(frozen=True, eq=False)
class InertiaCertificate:
    """Result of :func:`certify_inertia_box`.

    Attributes:
        passed: ``min_eigenvalue > margin``.
        min_eigenvalue: the smallest, over the sampled (and refined) q, of: for
            ``method="vertices"``, λ_min(D̂(q, θ_D)) over all box vertices (exact in θ_D);
            for ``"hybrid"``, the hybrid lower bound min over the E-vertices of
            λ_min(D̂(q, θ_E, c_R)) − Σ_{j∈R} r_j ‖D_j(q)‖₂ (conservative in θ_D unless
            every parameter was enumerated); for ``"weyl"``, the Weyl lower bound
            λ_min(D̂(q, c)) − Σ_j r_j ‖D_j(q)‖₂ (conservative in θ_D).
        q_worst: (nv,) configuration where ``min_eigenvalue`` was found.
        theta_D_worst: (m_D,) the box point whose λ_min enters ``min_eigenvalue``:
            the minimizing vertex (``"vertices"``), the minimizing E-vertex with the
            other parameters at the box centre (``"hybrid"``), or the box centre
            (``"weyl"``). Always ``min_eigenvalue = λ_min(D̂(q_worst, theta_D_worst))
            − weyl_penalty``.
        method: ``"vertices"``, ``"hybrid"`` or ``"weyl"``.
        n_q_samples: number of configurations sampled (grid plus random; the local
            refinement evaluations are not counted).
        n_grid: how many of those formed a regular grid (0 for nv > 3).
        n_vertices: number of vertices of the box (``2**k``, k the number of
            parameters with ``lower < upper``). ``"vertices"`` evaluates all of them,
            ``"hybrid"`` the ``2**len(theta_D_enumerated)`` vertices of the enumerated
            parameters, ``"weyl"`` none.
        margin: the threshold ``min_eigenvalue`` had to exceed.
        attained_min: the smallest λ_min(D̂(q_worst, θ_D)) found at an actual point
            of the box. Equal to ``min_eigenvalue`` when the result is exact (not
            :attr:`conservative`); otherwise an upper estimate of the true minimum
            (the truth lies between ``min_eigenvalue`` and ``attained_min``), so
            ``attained_min <= margin`` means the box really violates the
            requirement at ``q_worst``.
        theta_D_attained: (m_D,) the box point giving ``attained_min``.
        refined: whether the worst samples were refined by local search.
        lower, upper: (m_D,) the box.
        theta_D_names: names of the parameters.
        robot: name of the robot.
        theta_D_enumerated: names of the parameters whose intervals were enumerated
            (all non-degenerate ones for ``"vertices"``, none for ``"weyl"``).
        weyl_penalty: Σ_{j∈R} r_j ‖D_j(q_worst)‖₂ over the parameters that were not
            enumerated (0 when exact).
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
    theta_D_enumerated: tuple[str, ...] = ()
    weyl_penalty: float = 0.0

    @property
    def n_free(self) -> int:
        """Number of parameters with ``lower < upper``."""
        return int(np.sum(self.upper > self.lower))

    @property
    def n_enumerated_vertices(self) -> int:
        """Vertices evaluated per configuration: ``2**len(theta_D_enumerated)``."""
        return 2 ** len(self.theta_D_enumerated)

    @property
    def conservative(self) -> bool:
        """True when ``min_eigenvalue`` is a sufficient bound rather than exact in θ_D
        (some non-degenerate interval was bounded by Weyl's inequality, not enumerated)."""
        return len(self.theta_D_enumerated) < self.n_free

    @property
    def verdict(self) -> str:
        """``"certified"``, ``"violated"`` (a box point with λ_min ≤ margin was found) or
        ``"inconclusive"`` (the conservative bound failed but no violating point was found)."""
        if self.passed:
            return "certified"
        return "violated" if self.attained_min <= self.margin else "inconclusive"

    def summary(self) -> str:
        """A one-paragraph report."""
        fmt = lambda a: "[" + ", ".join(f"{x:.6g}" for x in np.asarray(a)) + "]"
        k = self.n_free
        head = (
            f"Assumption 3.1 inertia-box check for {self.robot} (m_D = {self.lower.size}, "
            f"{k} non-degenerate interval(s)): {self.verdict.upper()}"
            f" ({'passed' if self.passed else 'failed'}: {'a lower bound on ' if self.conservative else ''}"
            f"min λ_min(D̂) = {self.min_eigenvalue:.6g} {'>' if self.passed else '≤'} {self.margin:g}, "
            f"the required margin)."
        )
        n_e = len(self.theta_D_enumerated)
        if not self.conservative:
            body = (
                f" The minimum of λ_min(D̂(q, θ_D)) is {self.min_eigenvalue:.6g}, at q = {fmt(self.q_worst)} "
                f"and the vertex θ_D = {fmt(self.theta_D_worst)}. All {self.n_vertices} vertices of the box "
                "were enumerated; this is exact in θ_D, since λ_min(D̂) is concave in θ_D (D̂ is affine in "
                "θ_D) and so attains its minimum over the box at a vertex."
            )
        else:
            between = (
                f" This is a conservative sufficient bound (the box's {self.n_vertices} vertices were not all "
                f"enumerated): the true minimum lies between {self.min_eigenvalue:.6g} and the smallest value "
                f"found at a point of the box, {self.attained_min:.6g} (at θ_D = {fmt(self.theta_D_attained)})."
            )
            if n_e:
                body = (
                    f" Hybrid bound: the {n_e} parameter(s) with the largest r_j ‖D_j(q)‖₂ "
                    f"({', '.join(self.theta_D_enumerated)}) were enumerated over their {self.n_enumerated_vertices} "
                    f"vertices (exact in them, λ_min being concave in θ_D), the other {k - n_e} bounded by Weyl's "
                    "inequality around the centre c with half-widths r: min over those vertices of "
                    "λ_min(D̂(q, θ_E, c_R)) − Σ_{j∈R} r_j ‖D_j(q)‖₂ has minimum "
                    f"{self.min_eigenvalue:.6g} (Weyl penalty {self.weyl_penalty:.6g}), at q = {fmt(self.q_worst)}."
                    + between
                )
            else:
                body = (
                    f" Weyl's bound λ_min(D̂(q, c)) − Σ_j r_j ‖D_j(q)‖₂ (c the centre, r the half-widths) has "
                    f"minimum {self.min_eigenvalue:.6g}, at q = {fmt(self.q_worst)}." + between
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
            f"method={self.method!r}, n_q_samples={self.n_q_samples}, n_vertices={self.n_vertices}, "
            f"n_enumerated={len(self.theta_D_enumerated)})"
        )


# ---------------------------------------------------------------------- helpers
def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class CacheInfo(NamedTuple):
    """Counts of :func:`certify_inertia_box`'s result cache: ``misses`` is the number of
    certificates actually computed, ``hits`` the number answered from the cache."""

    hits: int
    misses: int
    size: int


#: per parametrization (held weakly: a parametrization's entries go with it), the
#: certificates by (box bytes, settings); a certificate is frozen, so it is shared
_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_COUNTS = {"hits": 0, "misses": 0}


def cache_info() -> CacheInfo:
    """How many certificates were computed (misses) and answered from the cache (hits)."""
    return CacheInfo(_COUNTS["hits"], _COUNTS["misses"], sum(len(v) for v in _CACHE.values()))


def cache_clear() -> None:
    """Forget every cached certificate and reset the counts."""
    _CACHE.clear()
    _COUNTS.update(hits=0, misses=0)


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
    vertex. With c the box centre and r the half-widths:

    * ``method="vertices"`` enumerates all 2^k vertices (k = number of parameters with
      ``lower < upper``): exact in θ_D.
    * ``method="hybrid"`` enumerates the 2^|E| vertices of a subset E of the parameters
      and bounds the rest R by Weyl's inequality:
      ``λ_min(D̂(q, θ_D)) ≥ min over E-vertices of λ_min(D̂(q, θ_E, c_R)) − Σ_{j∈R} r_j ‖D_j(q)‖₂``.
      E is the ``floor(log2(max_vertices))`` parameters (all, if fewer) with the largest
      max over the sampled q of r_j ‖D_j(q)‖₂. A sufficient bound, exact when E holds
      every non-degenerate parameter, and never below plain Weyl at the same q.
    * ``method="weyl"`` is plain Weyl,
      ``λ_min(D̂(q, θ_D)) ≥ λ_min(D̂(q, c)) − Σ_j r_j ‖D_j(q)‖₂``: a sufficient,
      conservative bound (the hybrid with E empty).
    * ``method="auto"`` enumerates all vertices when ``2^k ≤ max_vertices``, else uses
      the hybrid.

    When the bound is conservative and fails, ``attained_min`` (λ_min at actual box
    points at ``q_worst``: the minimizing E-vertex with R at the centre, first-order worst
    R corners, a local vertex descent from there, random R corners) tells a real
    violation (``verdict == "violated"``) from an inconclusive bound.

    In q the check is sampled, not proven: a grid over the joint ranges
    ``par.robot.lower``–``par.robot.upper`` (one turn [−π, π] for a revolute joint
    without limits; a prismatic one without limits is a URDFError naming it: see
    :meth:`mmac.Robot.sampling_bounds`) (for nv ≤ 3, at most ``samples`` points)
    plus ``samples`` uniform random configurations, the worst few then refined by a
    bounded local search (``refine``).

    Cost: the enumeration is exact but screened (a vertex descent gives an incumbent
    per q, a batched LDLᵀ test discards the vertices above it, eigvalsh runs on the
    rest), roughly 0.3–0.5 µs per q and vertex for nv = 6–7, about 5× less than
    eigvalsh on every vertex. Measured with the default ``max_vertices = 4096``
    (12 parameters enumerated): UR5 (nv = 6, m_D = 34) about 2.5 s with the default
    2000 samples and 1 s with ``samples=500``; Panda (nv = 7, m_D = 39) about 3.5 s
    and 1.4 s. Lower ``samples`` or ``max_vertices`` for a quicker, coarser check.

    Args:
        par: the parametrization whose D̂(q, θ_D) = D0(q) + Σ_j θ_Dj D_j(q) is checked.
        lower, upper: (m_D,) bounds of the box, in the order of ``par.theta_D_names``.
        samples: number of random configurations (and the grid budget for nv ≤ 3).
        seed: seed of the random configurations (and of the random box points tried
            for ``attained_min``).
        method: ``"auto"``, ``"vertices"``, ``"hybrid"`` or ``"weyl"``.
        max_vertices: the most vertices per configuration ``"auto"``, ``"vertices"`` and
            ``"hybrid"`` will enumerate.
        margin: the box passes when the minimum (or bound) exceeds ``margin``.
        refine: locally refine the worst sampled configurations.

    Returns:
        an :class:`InertiaCertificate`; ``str()`` of it is a one-paragraph report. The
        result is cached per parametrization (by identity) and box and settings (by
        value): asking again returns the same certificate without recomputing it
        (:func:`cache_info` counts both).

    Raises:
        ShapeError: ``lower`` or ``upper`` not of shape (m_D,), or not finite.
        ConfigurationError: ``lower[j] > upper[j]``, an unknown ``method``, ``"vertices"``
            asked for a box with more than ``max_vertices`` vertices, ``samples < 1``,
            ``max_vertices < 1`` or a non-finite ``margin``.
    """
    if not isinstance(par, Parametrization):
        raise ConfigurationError(f"par: expected a mmac Parametrization (mmac.parametrize(robot)), got {type(par).__name__}")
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
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigurationError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(max_vertices, bool) or not isinstance(max_vertices, (int, np.integer)) or max_vertices < 1:
        raise ConfigurationError(f"max_vertices must be a positive integer, got {max_vertices!r}")
    try:
        margin = float(margin)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"margin must be a number, got {margin!r}") from exc
    if not np.isfinite(margin):
        raise ConfigurationError(f"margin must be finite, got {margin!r}")

    key = (lower.tobytes(), upper.tobytes(), int(samples), int(seed), method, int(max_vertices), margin, bool(refine))
    done = _CACHE.setdefault(par, {})
    if key in done:
        _COUNTS["hits"] += 1
        return done[key]
    _COUNTS["misses"] += 1
    done[key] = cert = _certify(par, lower, upper, names, int(samples), int(seed), method, int(max_vertices), margin,
                                bool(refine))
    return cert


def _certify(par, lower, upper, names, samples, seed, method, max_vertices, margin, refine) -> InertiaCertificate:
    """The certificate of :func:`certify_inertia_box`, computed (arguments checked)."""
    free = np.flatnonzero(upper > lower)
    k = free.size
    n_vertices = 2**k
    if method == "auto":
        method = "vertices" if n_vertices <= max_vertices else "hybrid"
    elif method == "vertices" and n_vertices > max_vertices:
        raise ConfigurationError(
            f"the box has 2^{k} = {n_vertices} vertices, more than max_vertices = {max_vertices}: "
            "use method='hybrid' or 'weyl' (conservative bounds) or raise max_vertices"
        )

    robot = par.robot
    lo, hi = robot.sampling_bounds(required_by=search.SAMPLER)
    rng = np.random.default_rng(seed)
    Q, n_grid = search.q_samples(par, int(samples), rng)
    D0, Dj = search.terms(par, Q)
    # sample spacing per axis (for the refinement's initial simplex and start separation)
    h = (hi - lo) / max(2.0, Q.shape[0] ** (1.0 / max(1, lo.size)))
    centre = 0.5 * (lower + upper)
    radius = 0.5 * (upper - lower)

    # ---- split the non-degenerate parameters into E (enumerated) and R (Weyl)
    norms = search.norms(Dj[:, free])  # (n_q, k)
    if method == "vertices":
        n_e = k
    elif method == "weyl":
        n_e = 0
    else:
        n_e = min(k, int(max_vertices).bit_length() - 1)
    weight = (norms * radius[free]).max(axis=0)
    in_E = np.zeros(k, bool)
    in_E[np.argsort(-weight, kind="stable")[:n_e]] = True
    E, R = free[in_E], free[~in_E]  # both in increasing parameter order
    rE, rR = radius[E], radius[R]

    def parts(D0_, Dj_, norms_):
        """D̂ at the centre, r_j D_j for j ∈ E and the Weyl penalty Σ_{j∈R} r_j ‖D_j‖₂, per q."""
        Dc = D0_ + np.einsum("j,qjab->qab", centre, Dj_)
        return Dc, Dj_[:, E] * rE[:, None, None], norms_[:, ~in_E] @ rR

    def bound_at(D0_, Dj_, norms_):
        Dc, rD, pen = parts(D0_, Dj_, norms_)
        scale = search.norms(Dc) + norms_[:, in_E] @ rE  # ≥ ‖D̂(q, θ_E, c_R)‖₂ over the E-box
        lam, arg = search.vertex_minima(Dc, rD, scale)
        return lam - pen, arg, pen

    bound, arg, pen = bound_at(D0, Dj, norms)
    i = int(np.argmin(bound))
    q_best, f_best, v_best, pen_best = Q[i].copy(), float(bound[i]), int(arg[i]), float(pen[i])
    S = search.signs(n_e)
    if refine:
        starts = search.distinct_worst(Q, bound, search.REFINE_STARTS, h)
        # the E-vertices that are worst at the worst samples
        rows = np.argsort(bound, kind="stable")[:50]
        Sc = S[np.unique(arg[rows])]

        def f(q):
            a, b = search.terms(par, q[None])
            Dc, rD, pen_q = parts(a, b, search.norms(b[:, free]))
            return float(search.vertex_lambdas(Dc, rD, Sc).min() - pen_q[0])

        q_ref, _ = search.refine_minimum(f, starts, lo, hi, h)
        a, b = search.terms(par, q_ref[None])
        b_ref, arg_ref, pen_ref = bound_at(a, b, search.norms(b[:, free]))
        if b_ref[0] < f_best:
            q_best, f_best, v_best, pen_best = q_ref, float(b_ref[0]), int(arg_ref[0]), float(pen_ref[0])

    theta_worst = centre.copy()
    theta_worst[E] = np.where(S[v_best] > 0, upper[E], lower[E])
    a, b = search.terms(par, q_best[None])

    def lam_at(thetas):
        return np.linalg.eigvalsh(a[0] + np.einsum("vj,jab->vab", thetas, b[0]))[:, 0]

    if R.size == 0:  # exact: the reported value is attained at theta_worst
        f_best = min(f_best, float(lam_at(theta_worst[None])[0]))
        attained, theta_att = f_best, theta_worst
    else:
        # box points at q_best: theta_worst (E-vertex, R at the centre), its first-order worst
        # R corner, a vertex descent over all free parameters from there, random R corners
        _, U = np.linalg.eigh(a[0] + np.einsum("j,jab->ab", theta_worst, b[0]))
        u = U[:, 0]
        slope = np.einsum("a,jab,b->j", u, b[0][R], u)
        corner = theta_worst.copy()
        corner[R] = np.where(slope > 0, lower[R], upper[R])
        s0 = np.where(corner[free] > centre[free], 1.0, -1.0)
        Dc0 = a[0] + np.einsum("j,jab->ab", centre, b[0])
        s_desc, _ = search.descend(Dc0[None], (b[0][free] * radius[free][:, None, None])[None], s0[None])
        descended = centre.copy()
        descended[free] = np.where(s_desc[0] > 0, upper[free], lower[free])
        n_rand = int(min(max_vertices, 2**R.size))
        rand = np.tile(theta_worst, (n_rand, 1))
        rand[:, R] = np.where(rng.random((n_rand, R.size)) < 0.5, lower[R], upper[R])
        cand = np.vstack([theta_worst, corner, descended, rand])
        lam_c = lam_at(cand)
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
        theta_D_enumerated=tuple(names[j] for j in E),
        weyl_penalty=float(pen_best),
    )
