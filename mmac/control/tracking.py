"""Controllers built on a parametrization and the signals (3.1) of the thesis."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigurationError, check_matrix
from ..parametrization import Parametrization
from .base import Controller
from .gains import check_stable, diagonals
from .kernels import signals


class TrackingController(Controller):
    """A :class:`Controller` on a parametrization ``par`` (its model of the arm) with the
    reference signals (3.1) of gain Λ: e = q − q_d, v = q̇_d − Λ e, v̇ = q̈_d − Λ ė,
    s = q̇ − v (erratum "u s = q̇ − v", docs/conventions.md#erratum-3-1)."""

    def __init__(self, par: Parametrization, *, Lambda, dt: float, trajectory=None):
        if not isinstance(par, Parametrization):
            raise ConfigurationError(f"par must be a mmac Parametrization, got {type(par).__name__}")
        self.par = par
        super().__init__(par.nv, dt=dt, trajectory=trajectory)
        Lambda = check_matrix(Lambda, (self.nv, self.nv), "Lambda")
        d = diagonals(Lambda[None])
        self._Lambda_diag = None if d is None else d[0]
        check_stable(Lambda, "Lambda")
        self.Lambda = Lambda

    def signals(self, t: float, q: np.ndarray, dq: np.ndarray):
        """(e, ė, v, v̇, s) of (3.1) at time t (:func:`~mmac.control.kernels.signals`)."""
        self.require_trajectory()
        return signals(q, dq, *self._desired(t), self.Lambda)


__all__ = ["TrackingController"]
