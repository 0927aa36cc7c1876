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

import numpy as np

from ..errors import ConfigurationError, check_scalar, check_vector
from . import registry
from .adaptive import AdaptiveController
from .base import Controller, Signal
from .kernels import signals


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
        self.workspace = self.par.create_workspace()
        self.reset()
        self.warm_up()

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

    def evaluate(self, t, q, dq, x, *, clip=False, out=None):
        """(u, ẋ): the control (4.13) at the combined estimates (module doc), the models' laws
        under it (:meth:`AdaptiveController.evaluate` with ``u_applied``), and the
        second-level law β̇ = −γ (EᵀE β + Eᵀ ε_N) (or its forgetting-factor form)."""
        if clip:
            np.clip(x, self._lo, self._hi, out=x)
        n, N = self.nv, self.N
        qd, dqd, ddqd = self._desired(t)
        _, _, v, dv, s = signals(q, dq, qd, dqd, ddqd, self.Lambda)
        theta, theta_D, theta_C, s_hat = self.combined(x)
        st = self.par.step(q, dq, v, dv)
        u = (st.Y @ theta + st.y0 - self.K0 @ (s - s_hat) - st.D_hat(theta_D) @ (self.Lambda1 @ s_hat)
             + st.C_hat(theta_C) @ s_hat)
        if self.torque_limit is not None:
            u = self.saturate(u)
        dx = np.empty(x.size) if out is None else out[1]
        self.inner.evaluate(t, q, dq, x[: self._n_in], u_applied=u, out=(np.empty(n), dx[: self._n_in]))
        eps = self.inner.record()[0]  # s̃_(i) = s − ŝ_(i), (N, nv)
        E = (eps[:-1] - eps[-1]).T  # (nv, N − 1)
        k = N - 1
        beta = x[self._n_in : self._n_in + k]
        EtE, Ete = E.T @ E, E.T @ eps[-1]
        if self.forgetting is None:
            dbeta = -self.gamma * (EtE @ beta + Ete)
        else:
            aux = x[self._n_in + k :]
            M, m = aux[: k * k].reshape(k, k), aux[k * k :]
            dbeta = -self.gamma * (M @ beta + m)
            daux = dx[self._n_in + k :]
            daux[: k * k] = (EtE - self.forgetting * M).ravel()
            daux[k * k :] = Ete - self.forgetting * m
        dx[self._n_in : self._n_in + k] = dbeta
        self._alpha[:-1] = beta
        self._alpha[-1] = 1.0 - beta.sum()
        if out is None:
            return u, dx
        out[0][...] = u
        return out

    @property
    def active_model(self) -> int:
        """The model of largest weight α_i (as σ in results and figures)."""
        return int(np.argmax(self._alpha))

    def inverted_matrices(self):
        return self.inner.inverted_matrices()

    def reset(self, *, trajectory=None) -> None:
        super().reset(trajectory=trajectory)
        self.inner.reset(trajectory=self.trajectory)  # the models follow this controller's trajectory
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
        return self.inner.record()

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
                                trajectory=spec.trajectory)
    forgetting = o.number("forgetting", positive=True) if o.has("forgetting") else None
    return SecondLevelController(models, gamma=o.number("gamma", 1.0, nonnegative=True), forgetting=forgetting)


registry.register("second-level", _build, multiple=True, options=("gamma", "forgetting"),
                  summary="second-level adaptation (Han & Narendra 2012) over the thesis's models: u of (4.13) at "
                          "Σ α_i θ_(i), α from the prediction errors s̃_(i)")

__all__ = ["SecondLevelController"]
