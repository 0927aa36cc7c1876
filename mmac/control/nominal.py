"""The nominal controller (3.5): the thesis's known-parameter law."""

from __future__ import annotations

from ..errors import check_matrix
from ..parametrization import Parametrization
from .gains import check_stable
from .tracking import TrackingController


class NominalController(TrackingController):
    """Nominal controller (3.5) with the known θ*: u = C s + Y θ* − D Λ1 s.

    It gives D(q)(ṡ + Λ1 s) = 0 (3.6). D, C and θ* are those of the parametrization's
    robot (its URDF); it has no state.
    """

    def __init__(self, par: Parametrization, *, Lambda=1.0, Lambda1=1.0, dt: float = 1e-3, trajectory=None):
        super().__init__(par, Lambda=Lambda, dt=dt, trajectory=trajectory)
        self.Lambda1 = check_matrix(Lambda1, (self.nv, self.nv), "Lambda1")
        check_stable(self.Lambda1, "Lambda1")
        self.reset()
        self.warm_up()

    def control(self, t, q, dq, x):
        """Nominal controller (3.5): u = C s + Y θ* − D Λ1 s, with the model's own D, C."""
        _, _, v, dv, s = self.signals(t, q, dq)
        st = self.par.step(q, dq, v, dv)
        return st.C @ s + st.Y @ self.par.theta + st.y0 - st.D @ (self.Lambda1 @ s)


__all__ = ["NominalController"]
