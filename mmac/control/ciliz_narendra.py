"""Ciliz & Narendra's multiple-model adaptive robot control (1996), as the thesis states it.

The thesis describes the scheme in Ch. 2.3.2 (one model, after Middleton & Goodwin 1988)
and Ch. 2.4.2 (N models, cited again in Ch. 4.1 as the multiple-model design it
improves on). With p = θ, the parameters of (3.3) at v = q̇, v̇ = q̈ (the arm's torque
D q̈ + C q̇ + φ = Y(q, q̇, q̇, q̈) θ* + y0), each model i has

- the filtered prediction τ̂_f(i) = Y_f(q, q̇) θ_(i) (2.53) and its error
  τ̃_f(i) = τ_f − τ̂_f(i) (2.54), τ_f = H(s)[u], H(s) = α/(s + α) (2.38);
- the gradient law θ̇_(i) = Γ_(i) Y_fᵀ τ̃_f(i) (2.55; the printed "−" contradicts
  V̇_(i) = −τ̃ᵀτ̃ of (2.58) and the single-model law (2.40), p̃̇ = −Γ Y_fᵀ e_I with
  p̃ = p − p̂: docs/ciliz_narendra.md);
- the control (2.56), u_(i) = D̂_(i)(q̈_d − K_v ė − K_p e) + Ĉ_(i) q̇ + φ̂_(i)
  + (1/α) Y_f θ̇_(i) − (1/α) D̂_(i) [d/dt D̂_(i)⁻¹] τ̃_f(i), e = q − q_d (the last sign
  as in (2.41): the one for which the error equation (2.48) holds; docs/ciliz_narendra.md);
- the performance index (2.60), J_(i) = γ |τ̃_f(i)|² + β ∫ e^{−λ(t−τ)} |τ̃_f(i)|² dτ
  (λ = 0 is (2.60) as printed; λ > 0 the forgetting of (2.51)), and the switching
  (2.62), σ = argmin J, by :class:`~mmac.control.switching.Switching` (dwell T_min, ε0).

The filtered regressor needs no q̈ (2.37): with Y_1 θ = D(q) q̇ and Y_2 θ = −Cᵀ(q, q̇) q̇
+ φ(q) (so that Y θ = d/dt(Y_1 θ) + Y_2 θ, as Ḋ = C + Cᵀ), Y_f = H[Y] = α Y_1 − Φ with
Φ̇ = −α Φ + α (α Y_1 − Y_2), Φ(0) = 0. Everything is formed from the inertia and
Coriolis bases and the gravity regressor of one :meth:`~mmac.workspace.Workspace.evaluate`
(link-parameter space, π̂_(i) = P θ_(i) + π_fixed).

State x: [τ_f (nv) | Φ (nv (m + 1), its last column the known remainder y0's) | per
model: θ_(i) (m), the integral I_(i) (1)].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import (
    ConfigurationError,
    MmacError,
    ParametrizationError,
    check_matrix,
    check_scalar,
    check_vector,
)
from ..parametrization import Parametrization
from . import registry
from .adaptive import AdaptiveModel
from .base import Controller, Signal
from .gains import box, check_spd
from .switching import Switching


def link_map(par: Parametrization) -> tuple[np.ndarray, np.ndarray]:
    """(P, π_fixed): [π_inertial; π_gravity] = P θ + π_fixed (2 p,), P (2 p, m), from the
    parametrization's block maps (Y_block = W[:, cols] H, :class:`~mmac.parametrization.BlockMap`)."""
    p = 10 * par.nv
    P = np.zeros((2 * p, par.m))
    for off, name, sl in ((0, "inertial", par.inertial), (p, "gravity", par.gravity)):
        b = par.blocks[name]
        P[off + b.cols, sl] = np.eye(b.m) if b.H is None else b.H
    bi, bg = par.blocks["inertial"], par.blocks["gravity"]
    return P, np.concatenate([bi.pi_fixed, bg.pi_fixed])


class CilizNarendraController(Controller):
    """N filtered-torque prediction models with switching (Ciliz & Narendra 1996; thesis
    (2.53)–(2.56), (2.60), (2.62)); N = 1 is the single-model scheme of Ch. 2.3.2.

    Args:
        par: the parametrization (its θ is the scheme's p: D̂, Ĉ, φ̂ all come from θ_(i)).
        models: one :class:`~mmac.AdaptiveModel` per model: its ``theta`` (θ_(i)(0)) and
            ``Gamma`` (Γ_(i)) are used; θ_D, θ_C, ŝ, K0, Λ1, Γ_D, Γ_C belong to the thesis's
            scheme and are not part of this one.
        Kp, Kv: the gains of (2.56) (nv × nv, symmetric positive definite).
        alpha: α > 0 of the filter H(s) = α/(s + α).
        gamma, beta: the weights γ ≥ 0, β ≥ 0 of the index (2.60) (not both zero).
        lam: the index's forgetting λ ≥ 0 (0: (2.60) as printed).
        theta_bounds: optional (lower, upper) box on θ, the projection (3.34)–(3.36)
            (the scheme itself has none; D̂_(i) must then stay invertible by itself).
        T_min, eps0: the switching rule's dwell and stop (:class:`~mmac.Switching`).

    The decision at a control instant needs |τ̃_f(i)|² there, which depends on (q, q̇):
    :meth:`decide` marks the instant and the first :meth:`evaluate` at that time (both
    loops make it next, at (t_k, q_k, q̇_k, x_k)) takes the decision before the torque.
    """

    def __init__(self, par: Parametrization, models: Sequence[AdaptiveModel], *, Kp=1.0, Kv=2.0, alpha: float = 10.0,
                 gamma: float = 1.0, beta: float = 1.0, lam: float = 0.0, theta_bounds=None, T_min: float = 0.0,
                 eps0: float = 0.0, dt: float = 1e-3, trajectory=None):
        if not isinstance(par, Parametrization):
            raise ConfigurationError(f"par must be a mmac Parametrization, got {type(par).__name__}")
        par.require_rigid(type(self).__name__)
        self.par = par
        super().__init__(par.nv, dt=dt, trajectory=trajectory)
        models = list(models) if not isinstance(models, AdaptiveModel) else [models]
        if not models or not all(isinstance(mo, AdaptiveModel) for mo in models):
            raise ConfigurationError("models: expected a non-empty sequence of AdaptiveModel")
        n, m = self.nv, par.m
        self.N = len(models)
        self.Kp = check_matrix(Kp, (n, n), "Kp")
        self.Kv = check_matrix(Kv, (n, n), "Kv")
        check_spd(self.Kp, "Kp")
        check_spd(self.Kv, "Kv")
        self.alpha = check_scalar(alpha, "alpha (filter H(s) = α/(s + α))", positive=True)
        self.gamma = check_scalar(gamma, "gamma (weight of |τ̃_f|² in (2.60))", nonnegative=True)
        self.beta = check_scalar(beta, "beta (weight of the integral in (2.60))", nonnegative=True)
        if self.gamma == 0 and self.beta == 0:
            raise ConfigurationError("gamma and beta of the index (2.60) are both 0: J would not tell the models apart")
        self.lam = check_scalar(lam, "lam (forgetting of the index)", nonnegative=True)
        self.theta_bounds = box(theta_bounds, m, "theta_bounds")
        self.Gamma = np.stack([check_matrix(mo.Gamma, (m, m), f"model {i + 1} Gamma") for i, mo in enumerate(models)])
        for i in range(self.N):
            check_spd(self.Gamma[i], f"model {i + 1} Gamma")
        theta0 = np.stack([check_vector(mo.theta, m, f"model {i + 1} theta") for i, mo in enumerate(models)])
        if self.theta_bounds is not None:
            theta0 = np.clip(theta0, *self.theta_bounds)
        self.rule = Switching(T_min, eps0)
        self.rule.bind(self.dt)
        P, self._pf = link_map(par)
        p = 10 * n
        self._P_in, self._P_g = P[:p], P[p:]
        self._n_filter = n + n * (m + 1)
        self._K = m + 1
        self._x0 = np.concatenate([np.zeros(self._n_filter), np.hstack([theta0, np.zeros((self.N, 1))]).ravel()])
        lo, hi = np.full(self._x0.size, -np.inf), np.full(self._x0.size, np.inf)
        rows_lo, rows_hi = lo[self._n_filter:].reshape(self.N, self._K), hi[self._n_filter:].reshape(self.N, self._K)
        rows_lo[:, m] = 0.0
        if self.theta_bounds is not None:
            rows_lo[:, :m], rows_hi[:, :m] = self.theta_bounds
        self._lo, self._hi = lo, hi
        events_lo = lo.copy()  # I_(i) ≥ 0 is no event
        events_lo[self._n_filter + m :: self._K] = -np.inf
        self.declare_state(self._x0, lo, hi, event_lower=events_lo)
        self.workspace = par.create_workspace()
        self._tau_tilde = np.zeros((self.N, n))
        self._J_now = np.zeros(self.N)
        self._D_hat = np.zeros((self.N, n, n))
        self.reset()
        self.warm_up()

    # ---- state ------------------------------------------------------------------------
    def unpack(self, x: np.ndarray):
        """Views (τ_f (nv,), Φ (nv, m + 1), θ (N, m), I (N,)) of a state (or (T, ·) of a stack)."""
        n, m, nf = self.nv, self.par.m, self._n_filter
        lead = x.shape[:-1]
        rows = x[..., nf:].reshape(lead + (self.N, self._K))
        return x[..., :n], x[..., n:nf].reshape(lead + (n, m + 1)), rows[..., :m], rows[..., m]

    def state_entry(self, k: int):
        k = int(k)
        if k < self.nv:
            return "tau_f", None
        if k < self._n_filter:
            return "Phi", None
        model, col = divmod(k - self._n_filter, self._K)
        return ("theta" if col < self.par.m else "J"), model

    # ---- the equations --------------------------------------------------------------------
    def evaluate(self, t, q, dq, x, *, clip=False, out=None, weights=None, u_applied=None):
        """(u, ẋ) of the N models at (t, q, q̇, x): (2.37)–(2.38) Y_f, (2.54) τ̃_f(i), (2.55)
        θ̇_(i), (2.56) u_(i), the index (2.60); a decision marked by :meth:`decide` at t is
        taken here, before the torque (class doc). ``u_applied``: the torque the filter
        (2.37) sees, if not the law's (the torque held over a period, at the RK4 stages of
        :meth:`~mmac.Controller.update`); u is then ``u_applied``."""
        if clip:
            np.clip(x, self._lo, self._hi, out=x)
        n, m, a = self.nv, self.par.m, self.alpha
        qd, dqd, ddqd = self._desired(t)
        W, Wg = self.workspace.evaluate(q, dq)
        W_D, W_C = W[:n], W[n:]
        tau_f, Phi, theta, I = self.unpack(x)
        P_in, P_g, pf = self._P_in, self._P_g, self._pf
        p = P_in.shape[0]
        W1 = np.einsum("k,kjc->jc", dq, W_D)  # D(q) q̇
        W2 = -np.einsum("j,kjc->kc", dq, W_C)  # −Cᵀ(q, q̇) q̇: row k is −q̇ᵀ C[:, k]
        Y1 = np.hstack([W1 @ P_in, (W1 @ pf[:p])[:, None]])
        Y2 = np.hstack([W2 @ P_in + Wg @ P_g, (W2 @ pf[:p] + Wg @ pf[p:])[:, None]])
        Yf_all = a * Y1 - Phi
        Yf, yf0 = Yf_all[:, :m], Yf_all[:, m]
        tau_tilde = self._tau_tilde
        tau_tilde[...] = tau_f - theta @ Yf.T - yf0  # (2.54)
        grad = tau_tilde @ Yf  # Y_fᵀ τ̃_f(i), (N, m)
        dtheta = np.einsum("nab,nb->na", self.Gamma, grad)  # (2.55)
        if self.theta_bounds is not None:
            lo, hi = self.theta_bounds
            dtheta[(theta <= lo) & (dtheta < 0)] = 0.0  # projection (3.34)–(3.36)
            dtheta[(theta >= hi) & (dtheta > 0)] = 0.0
        sq = np.einsum("ni,ni->n", tau_tilde, tau_tilde)
        self._J_now[...] = self.gamma * sq + self.beta * I
        if self._pending is not None and self._pending[1] == t:
            self.rule.decide(self._pending[0], t, self._J_now)
            self._pending = None
        pi_in = theta @ P_in.T + pf[:p]
        pi_g = theta @ P_g.T + pf[p:]
        D_hat = self._D_hat
        D_hat[...] = np.einsum("kjc,ic->ijk", W_D, pi_in)
        C_hat = np.einsum("kjc,ic->ijk", W_C, pi_in)
        phi_hat = pi_g @ Wg.T
        dD = C_hat + C_hat.transpose(0, 2, 1) + np.einsum("kjc,ic->ijk", W_D, dtheta @ P_in.T)  # d/dt D̂_(i)
        r = ddqd - self.Kv @ (dq - dqd) - self.Kp @ (q - qd)
        Dinv_tt = np.linalg.solve(D_hat, tau_tilde[..., None])[..., 0]
        # (2.56): −(1/α) D̂ [d/dt D̂⁻¹] τ̃ = (1/α) (d/dt D̂) D̂⁻¹ τ̃;  −(1/α) Y_f p̃̇ = (1/α) Y_f θ̇
        u_models = (D_hat @ r + C_hat @ dq + phi_hat + (dtheta @ Yf.T + np.einsum("nij,nj->ni", dD, Dinv_tt)) / a)
        w = self.rule.weights if weights is None else weights
        if u_applied is not None:
            u = u_applied
        else:
            u = w @ u_models
            if self.torque_limit is not None:
                u = self.saturate(u)
        dx = np.empty(x.size) if out is None else out[1]
        dtau, dPhi, dth, dI = self.unpack(dx)
        dtau[...] = a * (u - tau_f)
        dPhi[...] = a * (a * Y1 - Y2 - Phi)
        dth[...] = dtheta
        dI[...] = sq - self.lam * I
        if out is None:
            return u, dx
        out[0][...] = u
        return out

    def decide(self, tick: int, t: float, x: np.ndarray) -> None:
        """Marks a decision of (2.62) at this instant: taken by the next :meth:`evaluate` at t
        (the index needs τ̃_f(i) there, which needs q, q̇)."""
        self._pending = (tick, t)

    @property
    def active_model(self) -> int:
        return self.rule.active

    @property
    def log(self) -> list:
        return self.rule.decisions()

    def inverted_matrices(self):
        return "D̂", self._D_hat

    def reset(self, *, trajectory=None) -> None:
        super().reset(trajectory=trajectory)
        self.rule.reset(self.N)
        self._pending = None
        self._tau_tilde[...] = 0.0
        self._J_now[...] = 0.0

    # ---- what a run records -------------------------------------------------------------
    @property
    def signal_specs(self):
        N, n, m = self.N, self.nv, self.par.m
        return (
            Signal("J", (N,), "$J_{(i)}$", kind="cost", per_model=True),
            Signal("theta", (N, m), r"$\hat\theta_{(i)}$", kind="estimate", per_model=True),
            Signal("tau_f_tilde", (N, n), r"$\tilde\tau_{f(i)}$", unit="N m", kind="state", per_model=True),
            Signal("tau_f", (n,), r"$\tau_f$", unit="N m", kind="state"),
            Signal("V", (N,), "$V_{(i)}$", kind="lyapunov", per_model=True),
        )

    def record(self) -> tuple:
        return (self._tau_tilde.copy(), self._J_now.copy())

    def signal_values(self, t, q, dq, X, records, plant) -> dict:
        T = len(t)
        tau_f, _, theta, _ = self.unpack(X.reshape(T, self._x0.size))
        tt = np.array([r[0] for r in records], dtype=float).reshape(T, self.N, self.nv)
        J = np.array([r[1] for r in records], dtype=float).reshape(T, self.N)
        return {"J": J, "theta": theta.copy(), "tau_f_tilde": tt, "tau_f": tau_f.copy(), "V": self.lyapunov(plant, theta)}

    def lyapunov(self, plant, theta) -> np.ndarray:
        """V_(i) = ½ θ̃_(i)ᵀ Γ_(i)⁻¹ θ̃_(i) (2.57) with the plant's θ* (NaN outside the parametrization)."""
        try:
            th = self.par.thetas_of(plant.dynamic_parameters())[0]
        except (ParametrizationError, MmacError):
            return np.full(theta.shape[:2], np.nan)
        d = theta - th
        return 0.5 * np.einsum("tni,nij,tnj->tn", d, np.linalg.inv(self.Gamma), d)

    def notes(self, plant) -> dict:
        try:
            self.par.thetas_of(plant.dynamic_parameters())
        except (ParametrizationError, MmacError) as exc:
            return {"V_note": f"V not evaluated: {exc}"}
        return {}


def _build(spec: registry.BuildSpec) -> CilizNarendraController:
    """The [controller] kind "ciliz-narendra": Kp, Kv default Λ², 2Λ (the error dynamics
    (s + Λ)² e = 0 of (2.48) with τ̃_f = 0); λ of the index is [switching].lam."""
    o, L = spec.options, spec.Lambda
    Kp = o.number("Kp", positive=True) if o.has("Kp") else L @ L
    Kv = o.number("Kv", positive=True) if o.has("Kv") else 2.0 * L
    return CilizNarendraController(
        spec.par, spec.models, Kp=Kp, Kv=Kv, alpha=o.number("alpha", 10.0, positive=True),
        gamma=o.number("gamma", 1.0, nonnegative=True), beta=o.number("beta", 1.0, nonnegative=True), lam=spec.lam,
        theta_bounds=spec.boxes.get("theta"), T_min=spec.T_min, eps0=spec.eps0, dt=spec.dt, trajectory=spec.trajectory)


registry.register("ciliz-narendra", _build, multiple=True, options=("alpha", "Kp", "Kv", "gamma", "beta"),
                  summary="Ciliz & Narendra (1996): filtered-torque prediction models (2.53)–(2.56), index (2.60), "
                          "switching (2.62)")

__all__ = ["CilizNarendraController", "link_map"]
