"""The regressors of one control step, stacked: :class:`StepRegressors`, and the
compiled gathers that fill it from a :class:`~mmac.workspace.Workspace`'s buffer.

A :class:`~mmac.parametrization.Parametrization` makes them (``par.step``,
``par.step_fast``); every model's Y θ (3.3), D̂ (3.14), Ĉ (3.16) and the three
gradients (3.10), (3.13) are then single products with the stacked matrix R.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import scipy.linalg
from numba import njit

from .regressors import BLOCKS, LinkBases
from .workspace import inertial_regressor


class StepRegressors:
    """Regressor work of one control step at (q, q̇, v, v̇), shared by all N models.

    The three regressors are held as one stacked matrix ``R`` (M, nv (2 nv + 1)), M =
    m + m_D + m_C: its rows follow θ_all = [θ | θ_D | θ_C], and its columns, for each
    row j = 0 … nv−1 of the arm's equations, are ``[τ_j | D[j, 0…nv−1] | C[j, 0…nv−1]]``:

        (θ_all R)[j] = [(Y θ)_j | D̂(θ_D)[j, :] | Ĉ(θ_C)[j, :]]           (3.3), (3.14), (3.16)
        (s ⊗ [1, a, b]) Rᵀ = [Yᵀ s | Y_D(q, a)ᵀ s | Y_C(q, q̇, b)ᵀ s]     (3.13), (3.10)

    with (s ⊗ w)[j] = s_j w. So every model's Y θ, D̂ and Ĉ are one product, and so
    are all three adaptive-law gradients. (The controllers' compiled step forms the same
    products in link-parameter space, without gathering R: mmac.control.step.)

    Y: (nv, m) regressor of (3.3);  y0: (nv,) known remainder of (3.3).
    YD: (nv, nv, m_D) basis of (3.13): ``Y_D(q, a) = Σ_k a_k YD[k]``;  D0: (nv, nv).
    YC: (nv, nv, m_C) basis of (3.10): ``Y_C(q, q̇, b) = Σ_k b_k YC[k]``;  C0: (nv, nv).
    K: (nv, 2 nv + 1) = [y0 | D0 | C0] row by row, the known part of θ_all R.
    D, C: (nv, nv) the model's own D(q) and C(q, q̇) at the URDF parameters (from the
    link-parameter bases, kept only by :meth:`Parametrization.step`; the adaptive hot
    path does not need them).
    """

    __slots__ = ("C0", "D0", "K", "R", "bases", "m", "m_D", "pi", "y0")

    def __init__(self, R, y0, D0, C0, m: int, m_D: int, bases: LinkBases | None = None, pi=None, *, K=None):
        self.R, self.y0, self.D0, self.C0, self.m, self.m_D = R, y0, D0, C0, m, m_D
        self.K = np.hstack((y0[:, None], D0, C0)) if K is None else K
        self.bases, self.pi = bases, pi

    def _columns(self, rows: slice, cols: slice) -> np.ndarray:
        """R's rows ``rows`` as (·, nv, ·): [c, j, i] = R[c, (2 nv + 1) j + i] for i in ``cols``."""
        n = self.y0.shape[0]
        return self.R[rows].reshape(-1, n, 2 * n + 1)[:, :, cols]

    @property
    def Y(self) -> np.ndarray:
        return self._columns(slice(0, self.m), slice(0, 1))[:, :, 0].T

    @property
    def YD(self) -> np.ndarray:
        n = self.y0.shape[0]
        return self._columns(slice(self.m, self.m + self.m_D), slice(1, n + 1)).transpose(2, 1, 0)

    @property
    def YC(self) -> np.ndarray:
        n = self.y0.shape[0]
        return self._columns(slice(self.m + self.m_D, None), slice(n + 1, None)).transpose(2, 1, 0)

    @property
    def D(self) -> np.ndarray:
        return (self.bases.W_D @ self.pi).T

    @property
    def C(self) -> np.ndarray:
        return (self.bases.W_C @ self.pi).T

    def Y_D(self, a: np.ndarray) -> np.ndarray:
        """Y_D(q, a) of (3.13) for a: (nv,) or (N, nv) → (..., nv, m_D)."""
        return np.einsum("...k,kim->...im", a, self.YD)

    def Y_C(self, b: np.ndarray) -> np.ndarray:
        """Y_C(q, q̇, b) of (3.10) for b: (nv,) or (N, nv) → (..., nv, m_C)."""
        return np.einsum("...k,kim->...im", b, self.YC)

    def D_hat(self, theta_D: np.ndarray) -> np.ndarray:
        """D̂(q, θ_D) of (3.14) for θ_D: (m_D,) or (N, m_D) → (..., nv, nv)."""
        return np.einsum("kim,...m->...ik", self.YD, theta_D) + self.D0

    def C_hat(self, theta_C: np.ndarray) -> np.ndarray:
        """Ĉ(q, q̇, θ_C) of (3.16) for θ_C: (m_C,) or (N, m_C) → (..., nv, nv)."""
        return np.einsum("kim,...m->...ik", self.YC, theta_C) + self.C0


def stacked_index(blocks: Mapping, n: int, zero: int) -> np.ndarray:
    """Flat indices into the workspace's buffer S (mmac.workspace) of the stacked
    regressor R before Hᵀ (StepRegressors), (r, nv (2 nv + 1)), for ``blocks`` {block:
    mmac.parametrization.BlockMap}; ``zero`` where R is structurally zero. Rows: the
    gathered columns of the inertial, gravity, D, C blocks."""
    p = 10 * n
    off_cat = 2 * n * n * p  # [W_in | W_g] after the bases
    j, k = np.arange(n)[:, None], np.arange(n)[None, :]
    rows = []
    for k_block, name in enumerate(("inertial", "gravity")):  # R[a, (2n+1) j] = [W_in | W_g][j, col_a]
        for c in blocks[name].cols:
            row = np.full((n, 2 * n + 1), zero)
            row[:, 0] = off_cat + 2 * p * j[:, 0] + k_block * p + c
            rows.append(row)
    for second, name in ((0, "D"), (1, "C")):  # R[d, (2n+1) j + 1 + n second + k] = W[n second + k, j, col_d]
        for c in blocks[name].cols:
            row = np.full((n, 2 * n + 1), zero)
            row[:, 1 + n * second : 1 + n * (second + 1)] = ((n * second + k) * n + j) * p + c
            rows.append(row)
    return np.array(rows, dtype=np.intp).reshape(len(rows), n * (2 * n + 1))


@njit(cache=True, error_model="numpy")
def stacked_regressor(S, W_D, W_b, dv, b, index, HT):
    """The stacked regressor R of one step (StepRegressors) from the workspace's buffer S:
    W_in (:func:`mmac.workspace.inertial_regressor`), then R = Hᵀ S[index] (``index`` from
    :func:`stacked_index`; ``HT`` empty: no Hᵀ)."""
    inertial_regressor(S, W_D, W_b, dv, b)
    R = np.empty(index.shape)
    for r in range(index.shape[0]):
        for c in range(index.shape[1]):
            R[r, c] = S[index[r, c]]
    return R if HT.shape[0] == 0 else HT @ R


@njit(cache=True, error_model="numpy")
def known_part(S, W_D, W_C, pf_Y, pf_D, pf_C):
    """K = [y0 | D0 | C0] (nv, 2 nv + 1) of a step (StepRegressors): the known remainders
    y0 = [W_in | W_g] π_fixed (3.3), D0 = W_D π_fixed (D0[j, k] = (W_D[k] π_fixed)_j) and
    C0 likewise from the Coriolis basis W_C."""
    n, p = W_D.shape[1], W_D.shape[2]
    off = 2 * n * n * p
    K = np.zeros((n, 2 * n + 1))
    for j in range(n):
        acc = 0.0
        for c in range(2 * p):
            acc += S[off + 2 * p * j + c] * pf_Y[c]
        K[j, 0] = acc
        for k in range(n):
            acc = 0.0
            for c in range(p):
                acc += W_D[k, j, c] * pf_D[c]
            K[j, 1 + k] = acc
            acc = 0.0
            for c in range(p):
                acc += W_C[k, j, c] * pf_C[c]
            K[j, 1 + n + k] = acc
    return K


def stacked_map(blocks: Mapping):
    """Hᵀ of the stacked regressor (block diagonal over the four BlockMaps), empty (0, 0)
    if every block is a plain column selection (base parameters)."""
    maps = [blocks[k] for k in BLOCKS]
    if all(b.H is None for b in maps):
        return np.zeros((0, 0))
    return scipy.linalg.block_diag(*[np.eye(b.cols.size) if b.H is None else b.H for b in maps]).T
