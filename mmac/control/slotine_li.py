"""The Slotine–Li adaptive controller (Slotine & Li 1987, IJRR 6(3); thesis Ch. 2.2.2, (2.17)–(2.23)).

On the signals (3.1) of this codebase (s = q̇ − v, v = q̇_d − Λ e) and θ of (3.3):

    u = Y(q, q̇, v, v̇) θ̂ + y0 − K_D s,        θ̂̇ = −Γ Yᵀ s   (projected onto a box, optionally)

so that D ṡ + C s + K_D s = Y θ̃ (θ̃ = θ̂ − θ*), and V = ½ sᵀ D s + ½ θ̃ᵀ Γ⁻¹ θ̃ has
V̇ = −sᵀ K_D s ≤ 0 by (2.6) (the thesis's (2.21) writes the same law for p̃ = p − p̂ and
r = −s). The derivation, the projection's sign argument and what "non-increasing"
means numerically: docs/baselines.md.

With ``physical`` on, θ̂ is instead the link parameters of the adapted bodies (ten each, the
θ_D of ``parametrize(robot, D="links")``), Y = (W_in + W_g)[:, those columns], Γ = γ_b Q⁻¹ per
body, and after every step (and RK stage) every body is projected onto P ⪰ ε 1₄ in the
metric Γ⁻¹, which cannot increase V (docs/physical.md#slotineli).

The tick is 3 Pinocchio calls — Y(q, q̇, v, v̇) by polarization, ¼ [Y_π⁰(q, q̇ + v, 2 v̇) −
Y_π⁰(q, q̇ − v, −2 v̇)] = D v̇ + C(q, q̇) v, and W_g(q) — and one compiled call
(:func:`slotine_li_law`).
"""

from __future__ import annotations

import warnings

import numpy as np
from numba import njit

from ..errors import (
    ConfigurationError,
    MmacError,
    ParametrizationError,
    check_matrix,
    check_vector,
)
from ..friction_columns import friction_bounds, friction_into
from ..parametrization import Parametrization
from ..physical import link_gain, margin, project_bodies, pseudo_inertia
from .base import Signal
from .baselines import (
    RegressorCalls,
    block_layout,
    estimates_of,
    gain_option,
    gather,
    refuse_boxes,
)
from .gains import box, check_spd, diagonals
from .kernels import project
from .registry import register
from .tracking import TrackingController

_E1 = np.zeros(0)
_E2 = np.zeros((0, 0))


@njit(cache=True, error_model="numpy")
def passivity_arguments(q, dq, qd, dqd, ddqd, Lambda, out):
    """Signals (3.1) and the arguments of the polarized regressor, into out (7, nv):
    rows e, ė, v, v̇, s = q̇ − v, q̇ + v, 2 v̇ (so Y_π⁰(q, q̇ + v, 2 v̇) and Y_π⁰(q, s, −2 v̇))."""
    n = q.shape[0]
    for j in range(n):
        out[0, j] = q[j] - qd[j]
        out[1, j] = dq[j] - dqd[j]
    for j in range(n):
        a, b = dqd[j], ddqd[j]
        for k in range(n):
            a -= Lambda[j, k] * out[0, k]
            b -= Lambda[j, k] * out[1, k]
        out[2, j], out[3, j], out[4, j], out[5, j], out[6, j] = a, b, dq[j] - a, dq[j] + a, 2.0 * b


@njit(cache=True, error_model="numpy", inline="always")
def minus_gain(G_diag, G_full, g, out):
    """out = −Γ g, Γ its diagonal ``G_diag`` (m,), or ``G_full`` (m, m) when G_diag is empty."""
    m = g.shape[0]
    if G_diag.shape[0]:
        for k in range(m):
            out[k] = -G_diag[k] * g[k]
    else:
        for k in range(m):
            acc = 0.0
            for r in range(m):
                acc += G_full[k, r] * g[r]
            out[k] = -acc


@njit(cache=True, error_model="numpy", inline="always")
def passivity_law(W, pf, Y, theta, s, K_D, G_diag, G_full, u, dtheta):
    """Slotine–Li's law given its regressor (module doc): u = Y θ̂ + y0 − K_D s with
    y0 = W[:, :pf.size] π_fixed, and θ̂̇ = −Γ Yᵀ s (:func:`minus_gain`)."""
    n, m = Y.shape
    for j in range(n):
        acc = 0.0
        for c in range(pf.shape[0]):
            acc += W[j, c] * pf[c]
        for k in range(m):
            acc += Y[j, k] * theta[k]
        for k in range(n):
            acc -= K_D[j, k] * s[k]
        u[j] = acc
    g = np.empty(m)
    for k in range(m):
        acc = 0.0
        for j in range(n):
            acc += Y[j, k] * s[j]
        g[k] = acc
    minus_gain(G_diag, G_full, g, dtheta)


@njit(cache=True, error_model="numpy")
def slotine_li_law(Wp, Wm, Wg, s, theta, cols_in, H_in, cols_g, H_g, pf, K_D, G_diag, G_full, lo, hi, W_in, Y, u, dtheta):
    """Slotine–Li (module doc): u = Y(q, q̇, v, v̇) θ̂ + y0 − K_D s and θ̂̇ = −Γ Yᵀ s, projected
    (3.34)–(3.36) onto [lo, hi] (empty: no box). Y from the polarization pair
    W_in = ¼ (Wp − Wm) = W(D v̇ + C v) and W_g, mapped onto θ = [inertial | gravity]
    (Y (nv, m) is left in ``Y``); y0 = (W_in + W_g) π_fixed. Γ: its diagonal ``G_diag``
    (m,), or ``G_full`` (m, m) when G_diag is empty."""
    n, p = Wg.shape
    for j in range(n):
        for c in range(p):
            W_in[j, c] = 0.25 * (Wp[j, c] - Wm[j, c])
    m_in = cols_in.shape[0] if H_in.shape[0] == 0 else H_in.shape[1]
    gather(W_in, cols_in, H_in, Y, 0, 1.0)
    gather(Wg, cols_g, H_g, Y, m_in, 1.0)
    for j in range(n):  # W_in + W_g, for y0 (W_in is not read again)
        for c in range(p):
            W_in[j, c] += Wg[j, c]
    passivity_law(W_in, pf, Y, theta, s, K_D, G_diag, G_full, u, dtheta)
    if lo.shape[0]:
        project(theta, dtheta, lo, hi)


@njit(cache=True, error_model="numpy")
def slotine_li_link_law(Wp, Wm, Wg, s, theta, cols, pf, K_D, G, W, Y, u, dtheta):
    """Slotine–Li on link parameters (module doc): θ̂ the adapted bodies' link parameters at
    ``cols``, Y = W[:, cols] with W = ¼ (Wp − Wm) + W_g = W(D v̇ + C v + φ), y0 = W π_fixed,
    u = Y θ̂ + y0 − K_D s and θ̂̇ = −Γ Yᵀ s (Γ = G, dense). No box: the caller projects
    θ̂ onto the consistent set (:func:`mmac.physical.project_bodies`)."""
    n, p = Wg.shape
    m = theta.shape[0]
    for j in range(n):
        for c in range(p):
            W[j, c] = 0.25 * (Wp[j, c] - Wm[j, c]) + Wg[j, c]
        for k in range(m):
            Y[j, k] = W[j, cols[k]]
    passivity_law(W, pf, Y, theta, s, K_D, G[:0, 0], G, u, dtheta)


def check_psd(M: np.ndarray, name: str) -> None:
    """Symmetric positive semidefinite (Γ may be 0: no adaptation)."""
    if M.size == 0:
        return
    asym = np.abs(M - M.T).max()
    if asym > 1e-12 * max(1.0, np.abs(M).max()):
        raise ConfigurationError(f"{name}: expected a symmetric positive semidefinite matrix, got an asymmetric one "
                                 f"(max |M − Mᵀ| = {asym:.3g})")
    lam = np.linalg.eigvalsh(M)
    if lam[0] < -1e-12 * max(1.0, abs(lam[-1])):
        raise ConfigurationError(f"{name}: expected a symmetric positive semidefinite matrix, got eigenvalues {lam}")


class SlotineLi(TrackingController):
    """The Slotine–Li adaptive controller (module doc) on θ of (3.3).

    Args:
        par: the parametrization (θ = [inertial | gravity] and its regressor Y; with friction
            columns also their coefficients, Y_f(q̇) written into Y at each evaluation, docs/friction.md).
        theta: θ̂(0) (default the URDF's θ*).
        Gamma: Γ, m × m symmetric positive semidefinite (0: no adaptation, θ̂ stays θ̂(0));
            diagonal with a box.
        K_D: K_D, nv × nv symmetric positive definite.
        Lambda: Λ of (3.1).
        theta_bounds: optional box (lower, upper) on θ̂, projection (3.34)–(3.36)
            (:func:`~mmac.control.kernels.project`); V stays non-increasing when θ* lies in it.
        physical: keep θ̂ physically consistent instead (docs/physical.md#slotineli): True
            (ε = :data:`mmac.physical.EPS`) or a margin ε > 0. θ̂ is then the link parameters
            of the adapted bodies of a ``parametrize(robot, D="links")`` parametrization (its
            θ_D, which is also θ̂(0)'s default and size), Γ a scalar γ or per body γ_b (applied
            as γ_b Q⁻¹, :func:`mmac.physical.link_gain`), and no box.
        dt, trajectory: as every :class:`~mmac.Controller`.

    State x = θ̂ (m, or m_D link parameters with ``physical``). Records ``theta`` (θ̂) and ``V`` = ½ sᵀ D s + ½ θ̃ᵀ Γ⁻¹ θ̃ with the plant's
    D(q) and θ* (as :meth:`AdaptiveController.lyapunov`; NaN with a note if the plant lies
    outside the parametrization, or if Γ is singular and θ̃(0) has a part outside its range).
    """

    def __init__(self, par: Parametrization, *, theta=None, Gamma=1.0, K_D=1.0, Lambda=1.0, theta_bounds=None,
                 physical=False, dt: float = 1e-3, trajectory=None):
        super().__init__(par, Lambda=Lambda, dt=dt, trajectory=trajectory)
        self.physical = margin(physical, "physical")
        if self.physical is not None:
            if par.theta_D_bodies is None or not par.theta_D_bodies:
                raise ConfigurationError("physical: Slotine–Li adapts link parameters then; build the parametrization "
                                         "with mmac.parametrize(robot, D=\"links\") and at least one body not known "
                                         "(docs/physical.md#slotineli)")
            if theta_bounds is not None:
                raise ConfigurationError("physical replaces the box on θ̂: give theta_bounds=None")
            if par.friction is not None:
                raise ConfigurationError("physical: Slotine–Li then adapts the link parameters of θ_D, which hold no "
                                         "friction columns; build the parametrization without friction (docs/friction.md)")
        n = self.nv
        m = par.m if self.physical is None else par.m_D
        self.Gamma = check_matrix(Gamma, (m, m), "Gamma")
        check_psd(self.Gamma, "Gamma")
        if self.physical is not None:  # γ_b Q⁻¹ per body: Γ⁻¹ is then the projection's metric
            self.Gamma = link_gain(self.Gamma, len(par.theta_D_bodies), "Gamma (physical)")
        self.K_D = check_matrix(K_D, (n, n), "K_D")
        check_spd(self.K_D, "K_D")
        self.theta_bounds = box(theta_bounds, m, "theta_bounds")
        if par.friction is not None and self.theta_bounds is not None:  # friction coefficients are non-negative
            friction_bounds(par.friction, [b[par.friction_slice] for b in self.theta_bounds], "theta_bounds")
        d = diagonals(self.Gamma[None])
        if self.theta_bounds is not None and d is None:
            raise ConfigurationError("Gamma must be diagonal when θ is projected (3.34)")
        self._G_diag, self._G_full = (d[0], _E2) if d is not None else (_E1, self.Gamma)
        default = par.theta if self.physical is None else par.theta_D
        theta0 = default.copy() if theta is None else check_vector(theta, m, "theta").copy()
        self._offsets = np.arange(0, m if self.physical is not None else 0, 10)
        if self._offsets.size:
            before = theta0.copy()
            if project_bodies(theta0, self._offsets, self.physical):
                lam = np.linalg.eigvalsh(pseudo_inertia(before.reshape(-1, 10)))[:, 0]
                warnings.warn(f"theta(0) is not physically consistent (smallest pseudo-inertia eigenvalue {lam.min():.3g}, "
                              f"body {int(np.argmin(lam)) + 1}); projected onto P ⪰ {self.physical:g}·1 "
                              "(docs/physical.md#slotineli)", stacklevel=2)
        if self.theta_bounds is not None:
            clipped = np.clip(theta0, *self.theta_bounds)
            if np.any(clipped != theta0):
                warnings.warn(f"theta(0) = {theta0} lies outside its projection box; clipped to {clipped} "
                              "(projection needs it inside: docs/conventions.md#clipping)", stacklevel=2)
            theta0 = clipped
        self._theta0 = theta0
        self._box = (_E1, _E1) if self.theta_bounds is None else self.theta_bounds
        self.calls = RegressorCalls(par, count=2)
        cols_in, H_in, pf = block_layout(par, "inertial")
        cols_g, H_g, _ = block_layout(par, "gravity")
        self._consts = (cols_in, H_in, cols_g, H_g, pf, self.K_D, self._G_diag, self._G_full, *self._box)
        if self.physical is not None:
            cols_D, _, pf_D = block_layout(par, "D")
            self._consts = (cols_D, pf_D, self.K_D, np.ascontiguousarray(self.Gamma))
        self._args = np.zeros((7, n))  # passivity_arguments
        self._m = m
        self._W_in, self._Y = np.empty((n, 10 * n)), np.zeros((n, m))
        f = par.friction  # θ's friction columns Y_f(q̇), written into Y before the law (docs/friction.md)
        self._friction = None if f is None else (np.ascontiguousarray(f.codes), f.eps, par.friction_slice.start)
        self._neg = np.empty(n)
        self.s = np.zeros(n)  # s of (3.1) at the last evaluation (record)
        self.reset()
        self.warm_up()

    # ---- state ------------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return self._theta0.copy()

    def state_bounds(self):
        """The projection box of θ̂, or None."""
        return self.theta_bounds

    def state_entry(self, k: int):
        return "theta", None

    def project_state(self, x: np.ndarray) -> None:
        """With ``physical``: every body of θ̂ onto P ⪰ ε 1₄ (:func:`mmac.physical.project_bodies`),
        the projection in the metric Γ⁻¹; nothing otherwise."""
        if self._offsets.size:
            project_bodies(x, self._offsets, self.physical)

    # ---- the law ------------------------------------------------------------------------
    def regressor_calls(self, q, dq, qd, dqd, ddqd):
        """Signals (3.1) into the argument rows, then the three Pinocchio calls of Y(q, q̇, v, v̇):
        (Y_π⁰(q, q̇ + v, 2 v̇), Y_π⁰(q, q̇ − v, −2 v̇), W_g(q)) (module doc)."""
        A = self._args
        passivity_arguments(q, dq, qd, dqd, ddqd, self.Lambda, A)
        np.negative(A[6], out=self._neg)
        calls = self.calls
        qp = calls.configuration(q)
        return calls.zero_gravity(qp, A[5], A[6], 0), calls.zero_gravity(qp, A[4], self._neg, 1), calls.gravity(qp)

    def evaluate(self, t, q, dq, x, *, clip=False, out=None, u_applied=None):
        """(u, θ̂̇) of Slotine–Li (:func:`slotine_li_law`) at (t, q, q̇, θ̂ = x). θ̂̇ does not
        depend on the torque: ``u_applied`` (the torque held over a period, at the RK4 stages
        of :meth:`~mmac.Controller.update`) is only returned as u."""
        if clip and self.theta_bounds is not None:
            np.clip(x, *self.theta_bounds, out=x)
        if clip and self._offsets.size:
            project_bodies(x, self._offsets, self.physical)
        Wp, Wm, Wg = self.regressor_calls(q, dq, *self._desired(t))
        if self._friction is not None:
            friction_into(dq, *self._friction[:2], self._Y, self._friction[2])
        u, dx = (np.empty(self.nv), np.empty(x.size)) if out is None else out
        law = slotine_li_law if self.physical is None else slotine_li_link_law
        law(Wp, Wm, Wg, self._args[4], x, *self._consts, self._W_in, self._Y, u, dx)
        self.s[...] = self._args[4]
        if u_applied is not None:
            u[...] = u_applied
        elif self.torque_limit is not None:
            u[...] = self.saturate(u)
        return u, dx

    # ---- what a run records -------------------------------------------------------------
    @property
    def signal_specs(self):
        return (Signal("theta", (self._m,), r"$\hat\theta$", kind="estimate"),
                Signal("s", (self.nv,), "$s$", kind="state"),
                Signal("V", (), "$V$", kind="lyapunov"))

    def record(self) -> tuple:
        return (self.s.copy(),)

    def truth(self, plant):
        """θ* of the plant in this parametrization (its link parameters with ``physical``; with
        friction columns, its URDF's friction), or None if it lies outside it."""
        try:
            return self.par.thetas_of(plant.dynamic_parameters(), self.par.urdf_friction(plant))[0 if self.physical is None else 1]
        except (ParametrizationError, MmacError):
            return None

    def notes(self, plant) -> dict:
        try:
            self.par.thetas_of(plant.dynamic_parameters(), self.par.urdf_friction(plant))
        except (ParametrizationError, MmacError) as exc:
            return {"V_note": f"V not evaluated: {exc}"}
        if self._lyapunov_metric(self.truth(plant)) is None:
            return {"V_note": "V not evaluated: Γ is singular and θ̂(0) − θ* has a part outside its range "
                              "(that part of ½ θ̃ᵀ Γ⁻¹ θ̃ is infinite)"}
        return {}

    def _lyapunov_metric(self, theta_true):
        """Γ⁻¹ (Γ⁺ for a singular Γ when θ̂(0) − θ* lies in its range: θ̂ moves only there), or None."""
        G = self.Gamma
        if G.size == 0:
            return G
        lam = np.linalg.eigvalsh(G)
        if lam[0] > 1e-12 * max(1.0, lam[-1]):
            return np.linalg.inv(G)
        Gp = np.linalg.pinv(G, hermitian=True)
        d = self._theta0 - theta_true
        off_range = d - G @ (Gp @ d)
        return Gp if np.abs(off_range).max() <= 1e-12 * max(1.0, np.abs(d).max()) else None

    def lyapunov(self, plant, q, s, theta) -> np.ndarray:
        """V = ½ sᵀ D(q) s + ½ θ̃ᵀ Γ⁻¹ θ̃ at every instant (T,), with the plant's D(q) and θ*
        (Slotine & Li 1987; the thesis's (2.22)); NaN where it is not defined (:meth:`notes`)."""
        theta_true = self.truth(plant)
        T = len(q)
        metric = None if theta_true is None else self._lyapunov_metric(theta_true)
        if metric is None:
            return np.full(T, np.nan)
        D = plant.mass_matrices(np.asarray(q).reshape(T, self.nv))
        d = theta - theta_true
        return 0.5 * (np.einsum("ti,tij,tj->t", s, D, s) + np.einsum("ti,ij,tj->t", d, metric, d))

    def signal_values(self, t, q, dq, X, records, plant) -> dict:
        T = len(t)
        theta = np.array(X, dtype=float).reshape(T, -1)[:, : self._m].copy()
        s = np.array([r[0] for r in records], dtype=float).reshape(T, self.nv)
        return {"theta": theta, "s": s, "V": self.lyapunov(plant, q, s, theta)}


def _slotine_li(spec) -> SlotineLi:
    """Slotine–Li: θ̂(0) and Γ from the one [[models]] table; K_D an option (default that model's K0); the θ box.
    With ``bounds.theta_D.physical``: θ̂ is the link parameters, θ̂(0) the model's θ_D (in link
    parameters then) and Γ = γ Q⁻¹ per body from the model's Gamma, which must be one number γ."""
    model = estimates_of(spec, "slotine-li", required=True)
    refuse_boxes(spec, "slotine-li", allowed=("theta", "theta_D_physical"))
    eps = spec.boxes.get("theta_D_physical")
    theta, Gamma = model.theta, model.Gamma
    if eps is not None:
        G = np.asarray(Gamma, dtype=float)
        if not np.array_equal(G, G[0, 0] * np.eye(G.shape[0])):
            raise ConfigurationError("gains.Gamma: with bounds.theta_D.physical, Slotine–Li adapts link parameters "
                                     "with Γ = γ Q⁻¹ per body: give Gamma as one number γ (docs/physical.md#slotineli)")
        theta, Gamma = model.theta_D, G[0, 0]
    return SlotineLi(spec.par, theta=theta, Gamma=Gamma, K_D=gain_option(spec, "K_D", model.K0),
                     Lambda=spec.Lambda, theta_bounds=spec.boxes.get("theta"), physical=eps or False, dt=spec.dt,
                     trajectory=spec.trajectory)


register("slotine-li", _slotine_li, options=("K_D",), needs_models=True, physical=True,
         summary="the Slotine–Li adaptive controller: u = Y θ̂ − K_D s, θ̂̇ = −Γ Yᵀ s, optional box on θ")

__all__ = ["SlotineLi", "check_psd", "passivity_arguments", "slotine_li_law", "slotine_li_link_law"]
