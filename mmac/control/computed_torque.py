"""Fixed-parameter baselines: computed torque (2.7) and PD with gravity compensation.

Both use estimates that stay fixed: the URDF's (θ*, θ_D*, θ_C*) by default, or any
others (set wrong on purpose to see what a model error does). D̂, Ĉ and φ̂ come from the
parametrization's blocks, D̂(q) a = Y_D(q, a) θ_D (3.13)–(3.14), Ĉ(q, q̇) q̇ =
Y_C(q, q̇, q̇) θ_C (3.10), φ̂(q) = the gravity block of Y (3.3) with θ's gravity part, each
one Pinocchio call (:class:`~mmac.control.baselines.RegressorCalls`). docs/baselines.md.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigurationError, check_matrix, check_vector
from ..parametrization import Parametrization
from .base import Controller
from .baselines import (
    RegressorCalls,
    block_layout,
    estimates_of,
    gain_option,
    refuse_boxes,
    theta_blocks,
)
from .gains import check_spd
from .registry import register


class _FixedModel(Controller):
    """A law on fixed estimates (θ, θ_D, θ_C) of a parametrization ``par`` (default its URDF's)."""

    def __init__(self, par: Parametrization, *, theta=None, theta_D=None, theta_C=None, dt: float, trajectory=None):
        if not isinstance(par, Parametrization):
            raise ConfigurationError(f"par must be a mmac Parametrization, got {type(par).__name__}")
        par.require_rigid(type(self).__name__)
        super().__init__(par.nv, dt=dt, trajectory=trajectory)
        self.par = par
        self.theta = par.theta.copy() if theta is None else check_vector(theta, par.m, "theta")
        self.theta_D = par.theta_D.copy() if theta_D is None else check_vector(theta_D, par.m_D, "theta_D")
        self.theta_C = par.theta_C.copy() if theta_C is None else check_vector(theta_C, par.m_C, "theta_C")
        self.calls = RegressorCalls(par, count=2)
        self._layout = {name: block_layout(par, name) for name in ("gravity", "D", "C")}
        self._theta_g = np.ascontiguousarray(self.theta[par.gravity])

    def _gain_matrices(self):
        """(M, K_p, K_d) of the law's error dynamics near the trajectory, M ë + K_d ė + K_p e ≈ 0."""
        raise NotImplementedError

    def failure_hint(self, x: np.ndarray) -> str:
        """When the run diverged: how stiff the fixed gains make the loop for this dt. The
        error dynamics M ë + K_d ė + K_p e ≈ 0 have poles λ (the eigenvalues of
        [[0, 1], [−M⁻¹K_p, −M⁻¹K_d]], M = D(q_d(0)) for PD, 1 for computed torque); with
        |λ|·dt beyond about 2 (RK4's real-axis limit is 2.8, a torque held over dt holds less)
        the run blows up in a few ticks however good the law is; below that, nothing is said."""
        try:
            M, Kp, Kd = self._gain_matrices()
            A = np.block([[np.zeros((self.nv, self.nv)), np.eye(self.nv)],
                          [-np.linalg.solve(M, Kp), -np.linalg.solve(M, Kd)]])
            lam = np.linalg.eigvals(A)
        except (np.linalg.LinAlgError, ValueError, NotImplementedError):
            return ""
        fast = float(np.max(np.abs(lam)))
        if not np.isfinite(fast) or fast * self.dt < 2.0:
            return ""
        return (f"; the gains make the error dynamics' fastest pole |λ| = {fast:.3g} 1/s, |λ|·dt = {fast * self.dt:.3g} at "
                f"dt = {self.dt:g} s: too stiff to integrate (RK4 is unstable beyond about 2.8, a torque held over dt sooner); "
                "lower the gains, or scale them with the inertia (e.g. \"30*diag(D(q0))\" in a config), or lower dt")

    def gravity_estimate(self, qp) -> np.ndarray:
        """φ̂(q): the gravity block of (3.3), W_g(q) mapped onto θ's gravity part, plus its known remainder."""
        return theta_blocks(self.calls.gravity(qp), *self._layout["gravity"], self._theta_g)


class ComputedTorque(_FixedModel):
    """Computed-torque control (2.7) on fixed estimates.

    u = D̂(q)(q̈_d − K_v ė − K_p e) + Ĉ(q, q̇) q̇ + φ̂(q), e = q − q_d. With the true
    parameters the error obeys (2.8), ë + K_v ė + K_p e = 0; with wrong ones it does not
    (Ch. 2.1). No state.

    Args:
        par: the parametrization.
        Kp, Kv: K_p, K_v of (2.7), nv × nv symmetric positive definite (scalars: times I).
        theta, theta_D, theta_C: the fixed estimates (default the URDF's θ*, θ_D*, θ_C*);
            φ̂ uses θ's gravity part, D̂ θ_D, Ĉ θ_C.
        certify: refuse a θ_D whose D̂(q) is not positive definite at some q of the joint
            ranges (:meth:`check_inertia`); False runs it anyway.
        dt, trajectory: as every :class:`~mmac.Controller`.
    """

    def __init__(self, par: Parametrization, *, Kp=25.0, Kv=10.0, theta=None, theta_D=None, theta_C=None,
                 certify=True, dt: float = 1e-3, trajectory=None):
        super().__init__(par, theta=theta, theta_D=theta_D, theta_C=theta_C, dt=dt, trajectory=trajectory)
        self.Kp = check_matrix(Kp, (self.nv, self.nv), "Kp")
        self.Kv = check_matrix(Kv, (self.nv, self.nv), "Kv")
        check_spd(self.Kp, "Kp")
        check_spd(self.Kv, "Kv")
        if not isinstance(certify, (bool, np.bool_)):
            raise ConfigurationError(f"certify: expected True or False, got {certify!r}")
        if certify and theta_D is not None:  # (the URDF's own D is positive definite: load_robot checks it)
            self.check_inertia()
        self.reset()
        self.warm_up()

    def _gain_matrices(self):
        """(2.8): ë + K_v ė + K_p e = 0, whatever the arm."""
        return np.eye(self.nv), self.Kp, self.Kv

    def check_inertia(self) -> None:
        """Refuse a fixed θ_D with which D̂(q) = Y_D(q, ·) θ_D (3.14) is not positive definite
        at some sampled q (:func:`~mmac.certificate.certify_inertia_box` on the one-point box):
        (2.7) then multiplies the commanded acceleration by an indefinite inertia, a positive
        feedback along its negative direction, and the arm runs away (the thesis's model 1,
        θ_D = (0.01, 0.01, 0.01), reached 5660 rad/s on Case I)."""
        from ..certificate import certify_inertia_box

        cert = certify_inertia_box(self.par, self.theta_D, self.theta_D)
        if not cert.passed:
            fmt = lambda a: "[" + ", ".join(f"{x:.4g}" for x in a) + "]"
            raise ConfigurationError(
                f"theta_D = {fmt(self.theta_D)}: D̂(q) is not positive definite (λ_min = {cert.min_eigenvalue:.4g} at "
                f"q = {fmt(cert.q_worst)}), so computed torque (2.7) drives the arm away along it; give an estimate with "
                "a positive definite D̂, or pass certify=False (in a config [controller] certify = false) to run it anyway")

    def control(self, t, q, dq, x):
        """Computed torque (2.7): u = D̂(q)(q̈_d − K_v ė − K_p e) + Ĉ(q, q̇) q̇ + φ̂(q)."""
        qd, dqd, ddqd = self.desired(t)
        a = ddqd - self.Kv @ (dq - dqd) - self.Kp @ (q - qd)
        calls = self.calls
        qp = calls.configuration(q)
        D_a = theta_blocks(calls.zero_gravity(qp, calls.zero, a, 0), *self._layout["D"], self.theta_D)  # D̂ a (3.13)
        C_dq = theta_blocks(calls.zero_gravity(qp, dq, calls.zero, 1), *self._layout["C"], self.theta_C)  # Ĉ q̇ (3.10)
        return D_a + C_dq + self.gravity_estimate(qp)


class PDPlusGravity(_FixedModel):
    """PD control with gravity compensation: u = φ̂(q) − K_p e − K_d ė (e = q − q_d).

    With φ̂ = φ and a set point, V = ½ q̇ᵀ D q̇ + ½ eᵀ K_p e has V̇ = −q̇ᵀ K_d q̇ ≤ 0 (Takegaki &
    Arimoto 1981): e → 0. On a moving trajectory it lags. φ̂ uses θ's gravity part
    (default the URDF's). No state.
    """

    def __init__(self, par: Parametrization, *, Kp=100.0, Kd=20.0, theta=None, dt: float = 1e-3, trajectory=None):
        super().__init__(par, theta=theta, dt=dt, trajectory=trajectory)
        self.Kp = check_matrix(Kp, (self.nv, self.nv), "Kp")
        self.Kd = check_matrix(Kd, (self.nv, self.nv), "Kd")
        check_spd(self.Kp, "Kp")
        check_spd(self.Kd, "Kd")
        self.reset()
        self.warm_up()

    def _gain_matrices(self):
        """D(q_d(0)) ë + K_d ė + K_p e ≈ 0 near the start (the URDF's D)."""
        return self.par.robot.mass_matrix(self.desired(0.0)[0]), self.Kp, self.Kd

    def control(self, t, q, dq, x):
        """PD plus gravity compensation: u = φ̂(q) − K_p e − K_d ė."""
        qd, dqd, _ = self.desired(t)
        return self.gravity_estimate(self.calls.configuration(q)) - self.Kp @ (q - qd) - self.Kd @ (dq - dqd)


def _estimates(spec, kind):
    model = estimates_of(spec, kind, required=False)
    refuse_boxes(spec, kind)
    if model is None:
        return {}
    return {"theta": model.theta, "theta_D": model.theta_D, "theta_C": model.theta_C}


def _computed_torque(spec) -> Controller:
    """Computed torque (2.7): gains Kp, Kv; estimates from the one [[models]] table if given, else the URDF's."""
    est = _estimates(spec, "computed-torque")
    return ComputedTorque(spec.par, Kp=gain_option(spec, "Kp", 25.0), Kv=gain_option(spec, "Kv", 10.0), dt=spec.dt,
                          trajectory=spec.trajectory, certify=spec.options.get("certify", True), **est)


def _pd_gravity(spec) -> Controller:
    """PD + gravity compensation: gains Kp, Kd; φ̂ from the one [[models]] table's θ if given, else the URDF's."""
    est = _estimates(spec, "pd-gravity")
    return PDPlusGravity(spec.par, Kp=gain_option(spec, "Kp", 100.0), Kd=gain_option(spec, "Kd", 20.0), dt=spec.dt,
                         trajectory=spec.trajectory, theta=est.get("theta"))


register("computed-torque", _computed_torque, options=("Kp", "Kv", "certify"), needs_models=False,
         summary="computed torque (2.7) on fixed estimates (the one [[models]] table's, else the URDF's)")
register("pd-gravity", _pd_gravity, options=("Kp", "Kd"), needs_models=False,
         summary="PD plus gravity compensation on fixed estimates (the one [[models]] table's θ, else the URDF's)")

__all__ = ["ComputedTorque", "PDPlusGravity"]
