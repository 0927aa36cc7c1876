"""The parameter combinations of a regressor block: identifiable base combinations of
the free link parameters, found numerically, or combinations a user declares.

A block's regressor W(x) (rows: samples of states, columns: link parameters) has a
rank r; r independent columns carry all of it, and every other column is a linear
combination of them. :func:`base_combinations` finds them by a rank-revealing
(column-pivoted) QR; :func:`declared_combinations` reads a declaration
``{name: {link parameter: coefficient}}``, which :func:`mmac.parametrize` then checks
against the block (docs/conventions.md#block-maps).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import scipy.linalg

from .errors import (
    ConfigurationError,
    ParametrizationError,
    check_matrix,
    check_scalar,
    nearest,
)
from .robot import PARAMETER_SUFFIXES, Robot

Combinations = Mapping[str, Mapping[str, float]]


def expand_names(robot: Robot, names, what: str) -> list[int]:
    """Indices of link parameters named directly (``link2.mx``) or by link (``link2``)."""
    all_names = robot.parameter_names
    index = {n: i for i, n in enumerate(all_names)}
    out = []
    given = names
    try:
        names = None if isinstance(names, (str, bytes)) else list(names)
    except TypeError:
        names = None
    if names is None:
        raise ParametrizationError(f"{what}: expected a sequence of link parameter names, e.g. ('link2.mx',), got {given!r}")
    for name in names:
        if not isinstance(name, str):
            raise ParametrizationError(f"{what}: expected link parameter names (str), got {type(name).__name__} {name!r}")
        if name in robot.link_names:
            k = robot.link_names.index(name)
            out += list(range(10 * k, 10 * k + 10))
        elif name in index:
            out.append(index[name])
        else:
            raise ParametrizationError(
                f"{what}: unknown link parameter '{name}'{nearest(name, robot.link_names + all_names)}; use a link "
                f"name ({', '.join(robot.link_names)}) or link.param with param in {', '.join(PARAMETER_SUFFIXES)}"
            )
    return sorted(set(out))


def base_combinations(Wn: np.ndarray, free_names: list[str], rtol: float) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Identifiable combinations of the columns of ``Wn`` (rows: samples).

    Returns (A, names, idx): ``Wn = Wn[:, idx] A`` with A (r, f) and r the numeric rank,
    from a column-pivoted QR of the column-normalized matrix.

    Both cut-offs are relative, so that they remove nothing but round-off:

    - a column is dead (its parameter unidentifiable, left out of θ) when its norm is
      at most 1e-12 of the largest column's;
    - a dependency coefficient is zeroed when it is round-off in the column-normalized
      system: ``|coef_ij| ‖W_i‖ / ‖W_j‖ < 16 ε``. Zeroing it moves the reconstructed
      column j by less than 16 ε of its own norm. On the example-robot-data arms the
      rounding noise of these normalized coefficients stays below 4 ε and the smallest
      genuine one is above 64 ε (xarm7); a cut in physical units (kg against kg m²)
      would instead remove genuine small coefficients and break ``Y θ = W π`` at 1e-12.

    The zeroed noise matters only for the names (``+ 1e-17*link3.Ixx`` terms);
    the identity holds to round-off with or without it.
    """
    f = Wn.shape[1]
    norms = np.linalg.norm(Wn, axis=0)
    scale = norms.max() if f else 0.0
    if scale == 0.0:
        return np.zeros((0, f)), [], np.zeros(0, int)
    live = np.flatnonzero(norms > 1e-12 * scale)
    Ws = Wn[:, live] / norms[live]
    _, R, piv = scipy.linalg.qr(Ws, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > rtol * d[0]))
    idx_l, dep_l = piv[:r], piv[r:]
    A = np.zeros((r, f))
    A[np.arange(r), live[idx_l]] = 1.0
    if dep_l.size:
        coef = scipy.linalg.solve_triangular(R[:r, :r], R[:r, r:])  # Ws[:, dep] = Ws[:, idx] coef
        coef[np.abs(coef) < 16 * np.finfo(float).eps] = 0.0  # round-off, relative to column j
        coef = coef * norms[live[dep_l]][None, :] / norms[live[idx_l]][:, None]
        A[:, live[dep_l]] = coef
    names = []
    for i in range(r):
        terms = [free_names[live[idx_l[i]]]]
        for j in np.flatnonzero(A[i]):
            if j != live[idx_l[i]]:
                c = A[i, j]
                terms.append(f"{'+' if c >= 0 else '-'} {abs(c):.6g}*{free_names[j]}")
        names.append(" ".join(terms))
    return A, names, live[idx_l]


def link_columns(robot: Robot, known) -> tuple[np.ndarray, tuple[int, ...]]:
    """(cols, bodies) of ``parametrize(D="links")``: the link-parameter columns of every body
    with no known parameter, all ten each (zero-declared ones included), and those bodies.
    A body with some but not all of its parameters known is refused: its parameters are
    adapted, and kept physically consistent, together (docs/physical.md)."""
    known = set(known)
    bodies = []
    for b, link in enumerate(robot.link_names):
        k = sum(1 for c in range(10 * b, 10 * b + 10) if c in known)
        if 0 < k < 10:
            raise ParametrizationError(
                f"D=\"links\": link {link} has {k} of its 10 parameters declared known; a body's parameters are "
                "adapted (and kept physically consistent) together: declare the whole link known, or none of it"
            )
        if k == 0:
            bodies.append(b)
    return np.array([c for b in bodies for c in range(10 * b, 10 * b + 10)], dtype=np.intp), tuple(bodies)


def declared_combinations(robot: Robot, combos: Combinations, free: list[int], block: str) -> tuple[np.ndarray, list[str]]:
    index = {n: i for i, n in enumerate(robot.parameter_names)}
    pos = {k: i for i, k in enumerate(free)}
    if not isinstance(combos, Mapping):
        raise ParametrizationError(f"{block}: expected a mapping {{name: {{link parameter: coefficient}}}}, got {type(combos).__name__}")
    A = np.zeros((len(combos), len(free)))
    for r, (name, coeffs) in enumerate(combos.items()):
        if not isinstance(coeffs, Mapping):
            raise ParametrizationError(
                f"{block}: parameter '{name}': expected a mapping {{link parameter: coefficient}}, got {type(coeffs).__name__}"
            )
        if not coeffs:
            raise ParametrizationError(f"{block}: parameter '{name}' has no terms")
        for pname, c in coeffs.items():
            if pname not in index:
                raise ParametrizationError(
                    f"{block}: parameter '{name}' uses unknown link parameter '{pname}'{nearest(pname, list(index))}"
                )
            try:
                c = check_scalar(c, f"{block}: parameter '{name}': coefficient of '{pname}'")
            except ConfigurationError as exc:
                raise ParametrizationError(str(exc)) from exc
            if index[pname] not in pos:
                raise ParametrizationError(
                    f"{block}: parameter '{name}' uses '{pname}', which is declared known or zero"
                )
            A[r, pos[index[pname]]] = c
    return A, list(combos)


def payload_columns(robot: Robot, payload, N, free_names, known: set):
    """For :func:`mmac.parametrize`'s ``payload=(link, T)``: the free-parameter map N (10 nv, f + 10), the free
    names and the link-parameter columns W N is made of, with the payload's ψ appended: π = π_fixed + N [π_free; ψ]."""
    try:
        link, T = payload
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"payload: expected (link, T), got {payload!r}") from exc
    if link not in robot.link_names:
        raise ParametrizationError(f"payload: unknown link {link!r}; links: {', '.join(robot.link_names)}")
    T = check_matrix(T, (10, 10), "payload map T")
    k = robot.link_names.index(link)
    rows = list(range(10 * k, 10 * k + 10))
    if not set(rows) <= known:
        raise ParametrizationError(f"payload on {link!r}: declare the link known (its URDF part is the known remainder; "
                                   "the payload is what is adapted)")
    Np = np.zeros((N.shape[0], 10))
    Np[rows] = T
    support = np.asarray(sorted({*np.flatnonzero(np.abs(N).sum(axis=1)), *rows}), dtype=np.intp)
    return np.hstack([N, Np]), [*free_names, *(f"payload.{s}" for s in PARAMETER_SUFFIXES)], support


__all__ = ["Combinations", "base_combinations", "declared_combinations", "expand_names", "link_columns", "payload_columns"]
