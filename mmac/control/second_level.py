"""Second-level adaptation (Han & Narendra, IEEE TAC 57(1):78–89, 2012) on the thesis's models.

The N first-level models are the thesis's (an :class:`~mmac.AdaptiveController`: (4.1),
(4.9)–(4.11), projection (3.34)–(3.36)), all driven by the applied torque. Their
estimates are combined with weights α (Σ α_i = 1),

    θ̄ = Σ α_i θ_(i),  θ̄_D = Σ α_i θ_D(i),  θ̄_C = Σ α_i θ_C(i),  ŝ̄ = Σ α_i ŝ_(i),

and the combination drives the control: the thesis's control (4.13) at the combined
quantities, u = Y θ̄ − K0 (s − ŝ̄) − D̂(θ̄_D) Λ1 ŝ̄ + Ĉ(θ̄_C) ŝ̄ (K0, Λ1 shared by the
models). With α = e_k it is model k's control u_(k), so the scheme is then model k's
run alone.

The identification errors are the models' prediction errors ε_i = s̃_(i) = s − ŝ_(i)
(nv each): each is what model i gets wrong about the measured s, and (4.2) is its
error equation. With α_N = 1 − Σ_{i<N} α_i and E = [ε_1 − ε_N, …, ε_{N−1} − ε_N]
(nv × (N − 1)), Σ α_i ε_i = E β + ε_N for β = (α_1 … α_{N−1}), and the weights follow
the gradient of ½ |E β + ε_N|² (Han & Narendra's second-level law),

    β̇ = −γ (Eᵀ E β + Eᵀ ε_N),

or its forgetting-factor form Ṁ = −σ M + Eᵀ E, ṁ = −σ m + Eᵀ ε_N, β̇ = −γ (M β + m).

Han & Narendra's argument needs hull invariance: θ* = Σ α*_i θ_(i)(0) implies
Σ α*_i θ_(i)(t) = θ* for all t, which holds for linear models sharing one regressor
and one gain. Here (4.2) has model-specific terms (D̃_(i) ŝ̇_(i), C̃_(i) ŝ_(i): each
model's predictor is its own) and projection acts on each model alone, so it need not
hold: docs/second_level.md measures it.

State x: [the models' state (AdaptiveController layout) | β (N − 1) | M ((N − 1)²),
m (N − 1) (forgetting form only)].
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import ConfigurationError, check_scalar, check_vector
from . import registry
from .adaptive import AdaptiveController, AdaptiveModel
from .base import Controller, Signal


class SecondLevelController(Controller):
    """Second-level adaptation (Han & Narendra 2012) over the thesis's N models (module doc).

    Args:
        models: the first-level models, an :class:`~mmac.AdaptiveController` (its gains,
            boxes and estimates; its switching rule is not used). Every model must have
            the same K0 and Λ1 (the combined control (4.13) has one of each).
        gamma: γ ≥ 0 of the second-level law (0: α stays at ``alpha0``).
        alpha0: α(0) (N,), summing to 1 (default: 1/N each).
        forgetting: σ > 0 for the forgetting-factor form; None for the gradient form.
    """

    def __init__(self, models: AdaptiveController, *, gamma: float = 1.0, alpha0=None, forgetting: float | None = None):
        if not isinstance(models, AdaptiveController):
            raise ConfigurationError(f"models: expected a mmac AdaptiveController (the first-level models), "
                                     f"got {type(models).__name__}")
        self.inner = models
        self.par = models.par
        super().__init__(models.nv, dt=models.dt, trajectory=models.trajectory)
        self.N = N = models.N
        if N < 2:
            raise ConfigurationError("second-level adaptation combines at least 2 models, got N = 1")
        for name in ("K0", "Lambda1"):
            G = getattr(models, name)
            if np.abs(G - G[0]).max() > 0:
                raise ConfigurationError(f"second-level adaptation: every model needs the same {name} (the combined "
                                         f"control (4.13) has one), got different ones")
        self.K0, self.Lambda1, self.Lambda = models.K0[0], models.Lambda1[0], models.Lambda
        self.gamma = check_scalar(gamma, "gamma (second-level adaptation gain)", nonnegative=True)
        self.forgetting = None if forgetting is None else check_scalar(forgetting, "forgetting (σ of the forgetting-factor form)",
                                                                       positive=True)
        alpha0 = np.full(N, 1.0 / N) if alpha0 is None else check_vector(alpha0, N, "alpha0 (initial weights)")
        if abs(alpha0.sum() - 1.0) > 1e-12:
            raise ConfigurationError(f"alpha0: the weights must sum to 1 (α_N = 1 − Σ α_i), got a sum of {alpha0.sum():.15g}")
        self.alpha0 = alpha0
        self._n_in = models.state_size
        k = N - 1
        self._n_aux = k * k + k if self.forgetting is not None else 0
        self._x0 = np.concatenate([models.initial_state(), alpha0[:-1], np.zeros(self._n_aux)])
        box = models.state_bounds()
        self._lo = np.concatenate([box[0], np.full(k + self._n_aux, -np.inf)])
        self._hi = np.concatenate([box[1], np.full(k + self._n_aux, np.inf)])
        ev = models.event_bounds()
        self.declare_state(self._x0, self._lo, self._hi, event_lower=np.concatenate([ev[0], np.full(k + self._n_aux, -np.inf)]))
        self._alpha = alpha0.copy()
        self._ext = self._with_combination(models)
        self._x_ext = np.empty(self._ext.state_size)
        self._dx_ext = np.empty(self._ext.state_size)
        self._combined_weight = np.zeros(N + 1)
        self._combined_weight[N] = 1.0
        self.reset()
        self.warm_up()

    def _with_combination(self, models: AdaptiveController) -> AdaptiveController:
        """The first-level models and one more, model N + 1, whose state :meth:`evaluate` sets
        to the combination Σ α_i (ŝ_(i), θ_(i), θ_D(i), θ_C(i)) at every evaluation. Its
        candidate (4.13) is then the combined control, and applying it (weight e_(N+1)) drives
        the N models' predictors (4.1) with it: one compiled step and the models' Pinocchio
        calls do all (its own derivative is not used). Same gains, boxes and margin as
        ``models`` (whose box was certified already); model N + 1's Γ are model 1's."""
        N = models.N
        s_hat, theta, theta_D, theta_C, _ = models.unpack(models.initial_state())
        specs = [AdaptiveModel(theta[i], theta_D[i], theta_C[i], s_hat=s_hat[i], K0=models.K0[i], Lambda1=models.Lambda1[i],
                               Gamma=models.Gamma[i], Gamma_D=models.Gamma_D[i], Gamma_C=models.Gamma_C[i])
                 for i in range(N)]
        specs.append(specs[0])  # its state is overwritten before every use
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (the models' warnings were given when ``models`` was built)
            ext = AdaptiveController(self.par, specs, Lambda=models.Lambda, theta_D_bounds=models.theta_D_bounds,
                                     theta_bounds=models.theta_bounds, theta_C_bounds=models.theta_C_bounds,
                                     theta_D_physical=models.theta_D_physical or False, lam=models.lam, dt=models.dt,
                                     trajectory=models.trajectory, certify=False)
        return ext

    # ---- state --------------------------------------------------------------------------
    def alpha(self, x: np.ndarray) -> np.ndarray:
        """α (N,) (or (T, N) for a stack of states) of a state: [β, 1 − Σ β]."""
        beta = x[..., self._n_in : self._n_in + self.N - 1]
        return np.concatenate([beta, 1.0 - beta.sum(axis=-1, keepdims=True)], axis=-1)

    def state_entry(self, k: int):
        k = int(k)
        if k < self._n_in:
            return self.inner.state_entry(k)
        return ("alpha", k - self._n_in) if k < self._n_in + self.N - 1 else ("alpha_filter", None)

    # ---- the equations --------------------------------------------------------------------
    def combined(self, x: np.ndarray):
        """(θ̄, θ̄_D, θ̄_C, ŝ̄) = Σ α_i (θ_(i), θ_D(i), θ_C(i), ŝ_(i)) of a state."""
        a = self.alpha(x)
        s_hat, theta, theta_D, theta_C, _ = self.inner.unpack(x[: self._n_in])
        return a @ theta, a @ theta_D, a @ theta_C, a @ s_hat

    def evaluate(self, t, q, dq, x, *, clip=False, out=None, u_applied=None):
        """(u, ẋ): the control (4.13) at the combined estimates (module doc), the models' laws
        under it (or under ``u_applied``, the torque held over a period), and the second-level
        law β̇ = −γ (EᵀE β + Eᵀ ε_N) (or its forgetting-factor form). The first two are one
        :meth:`AdaptiveController.evaluate` of the models plus the combination as model
        N + 1, applied (:meth:`_with_combination`)."""
        if clip:  # RK stages: into the box, and the models onto their consistent set (as the models' own evaluate)
            np.clip(x, self._lo, self._hi, out=x)
            self.inner.project_state(x[: self._n_in])
        n, N, n_in = self.nv, self.N, self._n_in
        k = N - 1
        beta = x[n_in : n_in + k]
        a = self._alpha
        a[:-1] = beta
        a[-1] = 1.0 - beta.sum()
        xe = self._x_ext
        xe[:n_in] = x[:n_in]
        X = xe.reshape(N + 1, -1)
        np.dot(a, X[:N], out=X[N])  # [ŝ̄ | θ̄ | θ̄_D | θ̄_C | J̄]
        ext = self._ext
        ext.torque_limit = self.torque_limit
        u = np.empty(n) if out is None else out[0]
        ext.evaluate(t, q, dq, xe, out=(u, self._dx_ext), weights=self._combined_weight, u_applied=u_applied)
        self.saturated = ext.saturated
        dx = np.empty(x.size) if out is None else out[1]
        dx[:n_in] = self._dx_ext[:n_in]
        eps = ext.prediction_errors[:N]  # s̃_(i) = s − ŝ_(i), (N, nv)
        E = (eps[:-1] - eps[-1]).T  # (nv, N − 1)
        EtE, Ete = E.T @ E, E.T @ eps[-1]
        if self.forgetting is None:
            dbeta = -self.gamma * (EtE @ beta + Ete)
        else:
            aux = x[n_in + k :]
            M, m = aux[: k * k].reshape(k, k), aux[k * k :]
            dbeta = -self.gamma * (M @ beta + m)
            daux = dx[n_in + k :]
            daux[: k * k] = (EtE - self.forgetting * M).ravel()
            daux[k * k :] = Ete - self.forgetting * m
        dx[n_in : n_in + k] = dbeta
        return u, dx

    def project_state(self, x: np.ndarray) -> None:
        """The models' physically consistent θ_D onto {P ⪰ ε 1₄} (their controller's
        :meth:`~mmac.AdaptiveController.project_state`); nothing if the option is off."""
        self.inner.project_state(x[: self._n_in])

    def failure_hint(self, x: np.ndarray) -> str:
        return self.inner.failure_hint(x[: self._n_in])

    @property
    def active_model(self) -> int:
        """The model of largest weight α_i (as σ in results and figures)."""
        return int(np.argmax(self._alpha))

    def applied_phrase(self) -> str:
        """The applied control is (4.13) at the combination, not one model's candidate."""
        a = ", ".join(f"{w:.3g}" for w in self._alpha)
        return (f" (the combination of the models applied, α = ({a}); largest weight: model {self.active_model + 1})")

    def inverted_matrices(self):
        label, D_hat = self._ext.inverted_matrices()
        return label, D_hat[: self.N]  # the models' (the combination's D̂ is not inverted by the control)

    def reset(self, *, trajectory=None) -> None:
        super().reset(trajectory=trajectory)
        self.inner.reset(trajectory=self.trajectory)  # the models follow this controller's trajectory
        if hasattr(self, "_ext"):
            self._ext.reset(trajectory=self.trajectory)
        self._alpha[...] = self.alpha0

    # ---- what a run records -------------------------------------------------------------
    @property
    def signal_specs(self):
        par = self.par
        return self.inner.signal_specs + (
            Signal("alpha", (self.N,), r"$\alpha_i$", kind="state", per_model=True),
            Signal("theta_bar", (par.m,), r"$\bar\theta = \sum_i \alpha_i \hat\theta_{(i)}$", kind="state"),
        )

    def record(self) -> tuple:
        return (self._ext.prediction_errors[: self.N].copy(),)

    def truth(self, plant):
        return self.inner.truth(plant)

    def notes(self, plant) -> dict:
        return self.inner.notes(plant)

    def signal_values(self, t, q, dq, X, records, plant) -> dict:
        T = len(t)
        X = X.reshape(T, self._x0.size)
        out = self.inner.signal_values(t, q, dq, X[:, : self._n_in], records, plant)
        alpha = self.alpha(X)
        out["alpha"] = alpha
        out["theta_bar"] = np.einsum("tn,tnm->tm", alpha, out["theta"])
        return out


def _build(spec: registry.BuildSpec) -> SecondLevelController:
    """The [controller] kind "second-level": the thesis's models (as kind "mmac" builds them)
    combined by second-level adaptation with gain ``gamma`` and, if given, ``forgetting`` σ."""
    b, o = spec.boxes, spec.options
    models = AdaptiveController(spec.par, spec.models, Lambda=spec.Lambda, theta_D_bounds=b.get("theta_D"),
                                theta_bounds=b.get("theta"), theta_C_bounds=b.get("theta_C"), lam=spec.lam, dt=spec.dt,
                                theta_D_physical=b.get("theta_D_physical") or False, trajectory=spec.trajectory)
    forgetting = o.number("forgetting", positive=True) if o.has("forgetting") else None
    return SecondLevelController(models, gamma=o.number("gamma", 1.0, nonnegative=True), forgetting=forgetting)


registry.register("second-level", _build, multiple=True, options=("gamma", "forgetting"), physical=True,
                  summary="second-level adaptation (Han & Narendra 2012) over the thesis's models: u of (4.13) at "
                          "Σ α_i θ_(i), α from the prediction errors s̃_(i)")

__all__ = ["SecondLevelController"]
