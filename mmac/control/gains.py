"""Checks of controller gains and projection boxes, shared by the control laws."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigurationError, check_vector, is_scalar


def check_stable(M: np.ndarray, name: str) -> None:
    """−M Hurwitz: every eigenvalue of M with a positive real part (Λ, Λ1)."""
    lam = np.linalg.eigvals(M)
    if np.any(lam.real <= 0):
        raise ConfigurationError(f"{name}: expected eigenvalues with positive real parts, got eigenvalues {lam}")


def check_spd(M: np.ndarray, name: str) -> None:
    """Symmetric positive definite (K0, Γ, Γ_D, Γ_C)."""
    if M.size == 0:
        return
    asym = np.abs(M - M.T).max()
    if asym > 1e-12 * max(1.0, np.abs(M).max()):
        raise ConfigurationError(f"{name}: expected a symmetric positive definite matrix, got an asymmetric one (max |M − Mᵀ| = {asym:.3g})")
    lam = np.linalg.eigvalsh(M)
    if lam[0] <= 0:
        raise ConfigurationError(f"{name}: expected a symmetric positive definite matrix, got eigenvalues {lam}")


def box(bounds, m: int, name: str):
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
        if is_scalar(x) and not isinstance(x, (str, bytes)) and x is not None:
            x = [x] * m
        return check_vector(x, m, f"{name} {label}")

    lo, hi = side(lo, "lower"), side(hi, "upper")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        raise ConfigurationError(f"{name}: expected lower ≤ upper, got lower > upper at index {bad[0]} ({lo[bad[0]]} > {hi[bad[0]]})")
    return lo, hi


def diagonals(M: np.ndarray):
    """The diagonals (N, a) of a stack of gain matrices (N, a, a) if every one is
    diagonal (then a gain is an elementwise product), else None."""
    d = np.diagonal(M, axis1=1, axis2=2)
    return d.copy() if np.array_equal(M, d[:, :, None] * np.eye(M.shape[1])) else None


__all__ = ["box", "check_spd", "check_stable", "diagonals"]
