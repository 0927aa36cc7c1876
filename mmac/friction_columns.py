"""Adaptive joint friction: the viscous and Coulomb columns of the regressor Y (3.3).

The plant's friction (:class:`mmac.plant.Friction`) is τ_f = F_v q̇ + F_c tanh(q̇ / ε),
per joint. It is linear in its coefficients, so it is a regressor times a parameter
vector, and a parametrization may append it to θ (:meth:`mmac.Parametrization.with_friction`):

    D v̇ + C(q, q̇) v + φ(q) + τ_f(q̇) = [Y(q, q̇, v, v̇) | Y_f(q̇)] [θ*; θ_f*],
    Y_f(q̇) = [diag(q̇) | diag(tanh(q̇ / ε))],   θ_f* = [F_v; F_c]

(the viscous block, the Coulomb block, or both). Y_f is evaluated at the measured q̇,
not at the reference velocity v of (3.1): with q̇ the friction torque is exactly
Y_f θ_f*, so the plant in the variables (3.1) is D ṡ + C s = u − [Y | Y_f] [θ*; θ_f*],
the thesis's (3.4) with more columns, and Lemma 3.1, Theorem 3.1 and Slotine–Li's
V̇ = −sᵀ K_D s hold word for word (docs/friction.md derives it, and why v would not do
for the thesis scheme). Each column belongs to one joint: ``codes[k] = j + nv · kind``
(kind 0 viscous, 1 Coulomb), the form the compiled step reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import ConfigurationError, check_scalar, nearest

#: the friction option's values and the column kinds each adds
CHOICES = {"viscous": ("viscous",), "coulomb": ("coulomb",), "both": ("viscous", "coulomb")}
_SYMBOL = {"viscous": "F_v", "coulomb": "F_c"}


@dataclass(frozen=True)
class FrictionColumns:
    """The friction columns of one parametrization.

    kinds: ("viscous",), ("coulomb",) or both, in that order;  nv: joints;  eps: ε of tanh(q̇ / ε).
    codes: (m_f,) the column of each entry, ``j + nv · kind`` (kind 0 viscous, 1 Coulomb).
    names: (m_f,) "F_v[joint]" / "F_c[joint]".
    """

    kinds: tuple[str, ...]
    nv: int
    eps: float
    codes: np.ndarray
    names: tuple[str, ...]

    @property
    def m(self) -> int:
        return len(self.names)

    def regressor(self, dq) -> np.ndarray:
        """Y_f(q̇) (nv, m_f): Y_f θ_f = F_v q̇ + F_c tanh(q̇ / ε) for θ_f = [F_v; F_c]."""
        dq = np.asarray(dq, dtype=float)
        Y = np.zeros((self.nv, self.m))
        friction_into(dq, self.codes, self.eps, Y, 0)
        return Y

    def truth(self, friction) -> np.ndarray:
        """θ_f* of a :class:`mmac.plant.Friction` (its ε must be this parametrization's:
        otherwise its Coulomb term is outside the model class)."""
        Fv, Fc, eps = friction.vectors(self.nv)
        if "coulomb" in self.kinds and Fc.any() and abs(eps - self.eps) > 1e-12 * self.eps:
            raise ConfigurationError(f"friction: the Coulomb columns use ε = {self.eps:g}, the plant's friction ε = {eps:g}: "
                                     "its F_c tanh(q̇/ε) is outside the model class (give friction_eps the plant's ε)")
        return np.concatenate([Fv if k == "viscous" else Fc for k in self.kinds])

    def describe(self) -> dict:
        return {"kinds": list(self.kinds), "eps": self.eps, "names": list(self.names)}


def friction_columns(robot, friction, eps=1e-3) -> FrictionColumns | None:
    """The :class:`FrictionColumns` of the option ``friction`` (None, "viscous", "coulomb",
    "both"), checked, for ``robot``; None for None."""
    if friction is None:
        return None
    if not isinstance(friction, str) or friction not in CHOICES:
        raise ConfigurationError(f"friction: expected None, \"viscous\", \"coulomb\" or \"both\", got {friction!r}"
                                 + (nearest(friction, list(CHOICES)) if isinstance(friction, str) else ""))
    eps = check_scalar(eps, "friction_eps (ε of the Coulomb columns' tanh(q̇/ε))", positive=True)
    n = robot.nv
    kinds = CHOICES[friction]
    codes = np.concatenate([np.arange(n) + n * (0 if k == "viscous" else 1) for k in kinds]).astype(np.intp)
    names = tuple(f"{_SYMBOL[k]}[{j}]" for k in kinds for j in robot.joint_names)
    return FrictionColumns(kinds, n, float(eps), codes, names)


def friction_bounds(columns: FrictionColumns, bounds, where: str) -> tuple[np.ndarray, np.ndarray]:
    """The friction entries' box of a θ box, checked: friction coefficients are
    non-negative (friction opposes the motion), so a negative lower bound is refused.
    ``bounds``: (lower, upper) of the m_f friction entries (checked vectors), or None for
    the default box [0, ∞)."""
    if bounds is None:
        return np.zeros(columns.m), np.full(columns.m, np.inf)
    lo, hi = (np.asarray(b, dtype=float) for b in bounds)
    bad = np.flatnonzero(~(lo >= 0))
    if bad.size:
        k = int(bad[0])
        raise ConfigurationError(f"{where}: the lower bound of {columns.names[k]} is {lo[k]:g}: friction coefficients are "
                                 "non-negative (friction opposes the motion), so its box must lie in [0, ∞)")
    return lo, hi


def theta_box_with_friction(par, theta_bounds):
    """The projection box of θ of a parametrization with friction columns: ``theta_bounds``
    (checked, (m,) each) with its friction entries checked non-negative, or without it θ free
    (±∞) but its friction coefficients in [0, ∞), the default; None without friction columns."""
    if par.friction is None:
        return None
    f = par.friction_slice
    given = None if theta_bounds is None else (theta_bounds[0][f], theta_bounds[1][f])
    lo_f, hi_f = friction_bounds(par.friction, given, "theta_bounds")
    if theta_bounds is not None:
        return theta_bounds
    lo, hi = np.full(par.m, -np.inf), np.full(par.m, np.inf)
    lo[f], hi[f] = lo_f, hi_f
    return lo, hi


def check_friction_gain(par, G: np.ndarray, name: str) -> None:
    """Γ's friction rows diagonal and uncoupled from the rest of θ: they are projected onto
    their box (3.34)–(3.36), which keeps V̇ ≤ 0 only for a diagonal Γ there."""
    f = par.friction_slice
    rows = G[f].copy()
    rows[:, f] -= np.diag(np.diag(G)[f])
    if np.abs(rows).max() > 0:
        raise ConfigurationError(f"{name}: its friction rows ({', '.join(par.friction.names)}) must be diagonal and "
                                 "uncoupled from the rest of θ: they are projected onto their box (3.34), which needs "
                                 "a diagonal Γ there")


@njit(cache=True, error_model="numpy")
def friction_into(dq, codes, eps, Y, off):
    """Y[:, off + k] = the friction column of ``codes[k]`` at q̇: q̇_j e_j (viscous) or
    tanh(q̇_j / ε) e_j (Coulomb), zero elsewhere in the column (Y's rows are written only at j)."""
    n = dq.shape[0]
    for k in range(codes.shape[0]):
        j = codes[k] % n
        Y[j, off + k] = dq[j] if codes[k] < n else np.tanh(dq[j] / eps)


__all__ = ["CHOICES", "FrictionColumns", "check_friction_gain", "friction_bounds", "friction_columns", "friction_into",
           "theta_box_with_friction"]
