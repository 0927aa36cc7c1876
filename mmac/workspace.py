"""The regressor workspace: the scratch of one evaluation, made by a parametrization.

As Pinocchio's ``model.createData()`` pairs an immutable model with its scratch data,
:meth:`Parametrization.create_workspace` pairs the immutable parameter maps with a
:class:`Workspace`: the buffers the step's Pinocchio calls fill and the compiled step
reads, and the Pinocchio data those calls use. Every controller makes its own, so two
controllers never share scratch; a copy of a workspace is a new workspace of the same
robot (scratch carries nothing between evaluations), which is why copying a controller
needs no code of its own.

Layout of the flat buffer ``S`` (p = 10 nv link parameters per row):

    [ W_D (nv, nv, p) | W_C (nv, nv, p) | [W_in | W_g] (nv, 2 p) | 0 ]

with W_D[k] = W_D(q, e_k) the inertia basis, W_C[k] = W_C(q, q̇, e_k) the Coriolis
basis, W_in (3.3) and W_g the gravity regressor (:mod:`mmac.regressors`); the final
zero is what the structural zeros of the stacked regressor point at.
"""

from __future__ import annotations

import copy

import numpy as np
from numba import njit

from .regressors import LinkRegressor
from .robot import Robot


class Workspace:
    """Scratch buffers and Pinocchio data of one robot's regressor evaluations.

    Attributes:
        robot: the robot (its model is only read).
        regressor: the :class:`~mmac.regressors.LinkRegressor` whose calls fill ``S``.
        S: the flat buffer (module doc); ``W_D``, ``W_C``, ``Wcat`` are views of it.
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        n = robot.nv
        self.p = p = 10 * n
        self.S = np.zeros(2 * n * n * p + 2 * n * p + 1)
        WDC = self.S[: 2 * n * n * p].reshape(2 * n, n, p)
        self.W_D, self.W_C = WDC[:n], WDC[n:]
        self.Wcat = self.S[2 * n * n * p : -1].reshape(n, 2 * p)
        self.regressor = LinkRegressor(robot, WDC=WDC, Wg=self.Wcat[:, p:])
        self.W_v = np.empty((1, n, p))  # W_C(q, q̇, v) when a step has no Coriolis basis
        self._coriolis_rows: dict[int, np.ndarray] = {}  # W_C(q, q̇, b_(i)) buffers by row count

    def __deepcopy__(self, memo):
        """A new workspace of a copy of the robot: scratch holds nothing to copy, and its
        buffers are views of one another, which an element-wise copy would cut apart."""
        new = Workspace(copy.deepcopy(self.robot, memo))
        memo[id(self)] = new
        return new

    @property
    def nv(self) -> int:
        return self.robot.nv

    def evaluate(self, q, dq):
        """Fill the inertia and Coriolis bases and W_g at (q, q̇) (3 nv + 1 Pinocchio calls;
        :meth:`LinkRegressor.evaluate`): returns the views (W_D | W_C stacked, W_g)."""
        return self.regressor.evaluate(q, dq)

    def fill(self, q, dq, B: np.ndarray | None = None):
        """The Pinocchio calls of a controller's step (:meth:`LinkRegressor.fill`): the
        inertia basis and W_g into ``S``, the raw polarization pair of the rows of B (None:
        the Coriolis basis) into the buffers :meth:`hot_buffers` names."""
        return self.regressor.fill(q, dq, B)

    def coriolis_rows(self, q, dq, B: np.ndarray) -> np.ndarray:
        """W_C(q, q̇, b_(i)) (N, nv, p) of each row b_(i) of B (N, nv): 2 N Pinocchio calls
        (polarization); into a reused buffer, overwritten by the next call."""
        buf = self._coriolis_rows.get(B.shape[0])
        if buf is None:
            buf = self._coriolis_rows[B.shape[0]] = np.empty((B.shape[0], self.nv, self.p))
        return self.regressor.coriolis(q, dq, B, buf)

    def hot_buffers(self, coriolis_basis: bool) -> tuple:
        """What a compiled step reads after :meth:`fill`: (S, W_v, plus, minus). W_v (1, nv, p)
        takes W_C(q, q̇, v) when there is no Coriolis basis; plus and minus are fill's raw
        polarization regressors (nv rows with the basis, else 1 row: v)."""
        plus, minus = self.regressor.pairs(self.nv if coriolis_basis else 1)
        return self.S, self.W_v, plus, minus


@njit(cache=True, error_model="numpy")
def inertial_regressor(S, W_D, W_b, dv, b):
    """W_in = Σ_k v̇_k W_D[k] + Σ_k b_k W_b[k] (3.3) into S's W_in block (module doc), with
    ``W_b`` the Coriolis basis and b = v, or W_b = [W_C(q, q̇, v)] and b = [1]."""
    n, p = W_D.shape[1], W_D.shape[2]
    off = 2 * n * n * p  # [W_in | W_g] (nv, 2 p) after the bases
    for j in range(n):  # the sums in k order, each over a contiguous row (vectorized)
        row = S[off + 2 * p * j : off + 2 * p * j + p]
        row[:] = 0.0
        for k in range(n):
            a = dv[k]
            for c in range(p):
                row[c] += a * W_D[k, j, c]
        for k in range(b.shape[0]):
            a = b[k]
            for c in range(p):
                row[c] += a * W_b[k, j, c]


__all__ = ["Workspace", "inertial_regressor"]
