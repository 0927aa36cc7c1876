"""The thesis controllers, generic over any arm and any parametrization.

- :class:`NominalController`: the known-parameter controller (3.5).
- :class:`AdaptiveController`: N dynamic-prediction-error adaptive models (4.1) with
  projection (3.34)–(3.36), the cost (4.16) and the switching rule (4.17). The
  single-model scheme of Ch. 3 is N = 1 of the same code.

Signals (3.1), with the erratum "u s = q̇ − v" read as s = q̇ − v (SPEC §6):

    e = q − q_d,   v = q̇_d − Λ e,   v̇ = q̈_d − Λ ė,   s = q̇ − v = ė + Λ e

All N models share one :class:`~mmac.parametrization.StepRegressors` per evaluation
(Y is the same for every model; Y_D and Y_C are contractions of shared bases), and
the per-model algebra is batched over a leading model axis: there is no per-model
Python loop in :meth:`AdaptiveController.rhs`.

Conventions where the thesis is silent (SPEC §5): the applied model starts as
model 1 (index 0); J_(i)(0) = 0; the first switch is allowed at t = T_min, and
dwell is counted in integer control ticks, round(T_min / dt); a θ_D(0) outside its
box is clipped into it with a warning; once every J_(i) ≤ ε0 switching stops for
good (ε0 = 0, the default, never stops it); ties in argmin go to the lowest index,
and a switch happens only if another model's J is strictly smaller.

Real-time use: :meth:`update` is called once per control instant t_k = t_0 + k dt
with the measured (q, q̇) and returns the torque to hold until the next instant. It
advances the controller's continuous states from t_{k−1} to t_k by one Heun
(trapezoidal) step driven by the two measurements and the torque that was actually
applied, decides the switch at tick k, and evaluates the control law.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .errors import ConfigurationError, check_matrix, check_vector
from .parametrization import Parametrization, StepRegressors
from .trajectories import as_trajectory


@dataclass(frozen=True)
class AdaptiveModel:
    """Initial estimates and gains of one adaptive model i (thesis 4.1, 4.9–4.13).

    Gains may be scalars (times identity), diagonals, or full matrices.

    theta: (m,) θ_(i)(0);  theta_D: (m_D,) θ_D(i)(0);  theta_C: (m_C,) θ_C(i)(0).
    s_hat: (nv,) ŝ_(i)(0) (default zero).
    K0: (nv, nv) predictor gain K0(i) = K0(i)ᵀ > 0.  Lambda1: (nv, nv), −Λ1(i) stable.
    Gamma: (m, m), Gamma_D: (m_D, m_D) diagonal (projection needs it), Gamma_C: (m_C, m_C).
    """

    theta: Sequence[float]
    theta_D: Sequence[float]
    theta_C: Sequence[float]
    s_hat: Sequence[float] | None = None
    K0: object = 1.0
    Lambda1: object = 1.0
    Gamma: object = 1.0
    Gamma_D: object = 1.0
    Gamma_C: object = 1.0


@dataclass(frozen=True)
class Switch:
    """One switch of the applied model at control tick ``tick`` (time ``t``)."""

    t: float
    tick: int
    from_model: int
    to_model: int
    J: tuple[float, ...]


@dataclass
class ControllerState:
    """The evolving state of an :class:`AdaptiveController` (a snapshot, copies).

    theta: (N, m), theta_D: (N, m_D), theta_C: (N, m_C) estimates of the N models.
    s_hat: (N, nv) predictor states ŝ_(i);  s_tilde: (N, nv) s̃_(i) = s − ŝ_(i) at the last instant.
    J: (N,) costs (4.16);  sigma: the applied model (0-based);  tick: last control tick.
    switches: the switch log.
    """

    t: float | None
    tick: int
    sigma: int
    theta: np.ndarray
    theta_D: np.ndarray
    theta_C: np.ndarray
    s_hat: np.ndarray
    s_tilde: np.ndarray
    J: np.ndarray
    u: np.ndarray | None
    switches: list[Switch] = field(default_factory=list)


def _check_stable(M: np.ndarray, name: str) -> None:
    if np.any(np.linalg.eigvals(M).real <= 0):
        raise ConfigurationError(f"{name}: eigenvalues must have positive real parts, got {np.linalg.eigvals(M)}")


def _check_spd(M: np.ndarray, name: str) -> None:
    if M.size == 0:
        return
    if np.abs(M - M.T).max() > 1e-12 * max(1.0, np.abs(M).max()):
        raise ConfigurationError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(M)[0] <= 0:
        raise ConfigurationError(f"{name} must be positive definite, eigenvalues {np.linalg.eigvalsh(M)}")


def _bounds(bounds, m: int, name: str):
    if bounds is None:
        return None
    try:
        lo, hi = bounds
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name} must be a pair (lower, upper)") from exc
    lo = check_vector(np.broadcast_to(np.asarray(lo, float), (m,)), m, f"{name} lower")
    hi = check_vector(np.broadcast_to(np.asarray(hi, float), (m,)), m, f"{name} upper")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        raise ConfigurationError(f"{name}: lower > upper at index {bad[0]} ({lo[bad[0]]} > {hi[bad[0]]})")
    return lo, hi


def project(x: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Projected adaptive law (3.34)–(3.36), componentwise: returns ẋ = g + f.

    f_i = 0 inside (a_i, b_i), or at a_i with g_i ≥ 0, or at b_i with g_i ≤ 0 (SPEC §6
    erratum: the text says ≥ at the upper bound); otherwise f_i = −g_i, so the
    estimate stops at the bound. A component at or beyond a bound counts as on it
    (RK stages may step slightly past). Needs a diagonal Γ for (3.37)–(3.38).
    """
    blocked = ((x <= lo) & (g < 0)) | ((x >= hi) & (g > 0))
    return np.where(blocked, 0.0, g)


def _bmv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product: (N, a, b) @ (N, b) -> (N, a)."""
    return np.einsum("nij,nj->ni", A, x)


class _Base:
    """What every controller shares: trajectory binding, the signals (3.1), the real-time loop."""

    par: Parametrization
    N: int

    def __init__(self, par: Parametrization, *, Lambda, dt: float, trajectory=None):
        if not isinstance(par, Parametrization):
            raise ConfigurationError(f"par must be a mmac Parametrization, got {type(par).__name__}")
        self.par = par
        self.nv = par.nv
        self.Lambda = check_matrix(Lambda, (self.nv, self.nv), "Lambda")
        _check_stable(self.Lambda, "Lambda")
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"dt must be positive, got {dt}")
        self.dt = float(dt)
        self.trajectory = None if trajectory is None else as_trajectory(trajectory, self.nv)

    def signals(self, t: float, q: np.ndarray, dq: np.ndarray):
        """(e, ė, v, v̇, s) of (3.1) at time t."""
        if self.trajectory is None:
            raise ConfigurationError("no trajectory: pass trajectory= or call reset(trajectory=...)")
        qd, dqd, ddqd = self.trajectory(t)
        e = q - qd
        de = dq - dqd
        v = dqd - self.Lambda @ e
        dv = ddqd - self.Lambda @ de
        return e, de, v, dv, dq - v

    # ---- real-time interface ------------------------------------------------------
    def reset(self, *, trajectory=None) -> None:
        """Back to the initial state (and optionally bind a new trajectory)."""
        if trajectory is not None:
            self.trajectory = as_trajectory(trajectory, self.nv)
        self._x = self.initial_state()
        self._t = None
        self._tick = -1
        self._sigma = self.initial_sigma()
        self._last_switch = 0
        self._stopped = False
        self._switches: list[Switch] = []
        self._u = None
        self._f = None
        self._m = None
        self._s_tilde = np.zeros((self.N, self.nv))

    def update(self, t: float, q, dq) -> np.ndarray:
        """One control instant: measurements (q, q̇) at time t in, torque u out.

        Call at a fixed rate: t = t_0 + k·dt. The returned torque is meant to be held
        until the next call.
        """
        q = check_vector(q, self.nv, "q")
        dq = check_vector(dq, self.nv, "dq")
        t = float(t)
        if self._t is not None:
            step = t - self._t
            if abs(step - self.dt) > 1e-9 * max(1.0, abs(t)):
                raise ConfigurationError(
                    f"update() is called at a fixed rate dt={self.dt:g}: expected t={self._t + self.dt:.9g}, got {t:.9g}"
                )
            # Heun step of the continuous states over [t_{k-1}, t_k], with the held torque
            x0 = self._x
            x_pred = self.clip(x0 + step * self._f)
            _, f1, _ = self.rhs(t, q, dq, x_pred, self._sigma, u_applied=self._u)
            self._x = self.clip(x0 + 0.5 * step * (self._f + f1))
        self._tick += 1
        self._t = t
        self.decide(self._tick, t)
        u, f, s_tilde = self.rhs(t, q, dq, self._x, self._sigma)
        self._u, self._f, self._s_tilde = u, f, s_tilde
        return u.copy()

    # ---- hooks ------------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def initial_sigma(self) -> int:
        return -1

    def clip(self, x: np.ndarray) -> np.ndarray:
        return x

    def decide(self, tick: int, t: float) -> None:
        """Switching decision at a control tick (none for a fixed controller)."""

    def rhs(self, t, q, dq, x, sigma, u_applied=None):
        raise NotImplementedError


class NominalController(_Base):
    """Nominal controller (3.5) with the known θ*: u = C s + Y θ* − D Λ1 s.

    It gives D(q)(ṡ + Λ1 s) = 0 (3.6). D, C and θ* are those of the parametrization's
    robot (its URDF); it has no continuous state.
    """

    N = 0

    def __init__(self, par: Parametrization, *, Lambda=1.0, Lambda1=1.0, dt: float = 1e-3, trajectory=None):
        super().__init__(par, Lambda=Lambda, dt=dt, trajectory=trajectory)
        self.Lambda1 = check_matrix(Lambda1, (self.nv, self.nv), "Lambda1")
        _check_stable(self.Lambda1, "Lambda1")
        self.reset()

    def rhs(self, t, q, dq, x, sigma, u_applied=None):
        """Nominal controller (3.5): u = C s + Y θ* − D Λ1 s."""
        e, de, v, dv, s = self.signals(t, q, dq)
        st = self.par.step(q, dq, v, dv)
        u = st.C @ s + st.Y @ self.par.theta + st.y0 - st.D @ (self.Lambda1 @ s)
        return u, x, np.zeros((0, self.nv))

    @property
    def state(self) -> ControllerState:
        z = np.zeros((0, 0))
        return ControllerState(self._t, self._tick, -1, z, z, z, np.zeros((0, self.nv)), np.zeros((0, self.nv)), np.zeros(0), self._u, [])


class AdaptiveController(_Base):
    """N dynamic-prediction-error adaptive models with switching (Ch. 4); N = 1 is Ch. 3.

    Args:
        par: the parametrization (θ, θ_D, θ_C and their regressors).
        models: one :class:`AdaptiveModel` per model (initial estimates and gains).
        Lambda: Λ of the signals (3.1), shared by all models.
        theta_D_bounds: (lower, upper) of the projection (3.34)–(3.36); they should
            satisfy Assumption 3.1 (see :func:`mmac.certificate.certify_inertia_box`).
            ``None`` disables projection (D̂ may then become singular).
        theta_bounds, theta_C_bounds: optional boxes on θ and θ_C (same projection).
        lam: forgetting factor λ ≥ 0 of the cost (4.16).
        T_min: dwell time between switches (rounded to whole ticks of dt).
        eps0: switching stops for good once every J_(i) ≤ eps0.
        dt: control period (one tick).
        trajectory: the desired trajectory (may also be bound by :meth:`reset`).
    """

    def __init__(
        self,
        par: Parametrization,
        models: Sequence[AdaptiveModel],
        *,
        Lambda=1.0,
        theta_D_bounds=None,
        theta_bounds=None,
        theta_C_bounds=None,
        lam: float = 0.5,
        T_min: float = 0.0,
        eps0: float = 0.0,
        dt: float = 1e-3,
        trajectory=None,
    ):
        super().__init__(par, Lambda=Lambda, dt=dt, trajectory=trajectory)
        models = list(models)
        if not models or not all(isinstance(mo, AdaptiveModel) for mo in models):
            raise ConfigurationError("models must be a non-empty sequence of AdaptiveModel")
        n, m, mD, mC = self.nv, par.m, par.m_D, par.m_C
        self.N = len(models)
        if not (np.isfinite(lam) and lam >= 0):
            raise ConfigurationError(f"lam (λ of the cost 4.16) must be ≥ 0, got {lam}")
        if not (np.isfinite(T_min) and T_min >= 0):
            raise ConfigurationError(f"T_min must be ≥ 0, got {T_min}")
        if not (np.isfinite(eps0) and eps0 >= 0):
            raise ConfigurationError(f"eps0 must be ≥ 0, got {eps0}")
        self.lam, self.T_min, self.eps0 = float(lam), float(T_min), float(eps0)
        self.dwell_ticks = int(round(self.T_min / self.dt))
        self.theta_D_bounds = _bounds(theta_D_bounds, mD, "theta_D_bounds")
        self.theta_bounds = _bounds(theta_bounds, m, "theta_bounds")
        self.theta_C_bounds = _bounds(theta_C_bounds, mC, "theta_C_bounds")

        def stack(attr, shape, label):
            return np.stack([check_matrix(getattr(mo, attr), shape, f"model {i + 1} {label}") for i, mo in enumerate(models)])

        self.K0 = stack("K0", (n, n), "K0")
        self.Lambda1 = stack("Lambda1", (n, n), "Lambda1")
        self.Gamma = stack("Gamma", (m, m), "Gamma")
        self.Gamma_D = stack("Gamma_D", (mD, mD), "Gamma_D")
        self.Gamma_C = stack("Gamma_C", (mC, mC), "Gamma_C")
        for i in range(self.N):
            _check_spd(self.K0[i], f"model {i + 1} K0")
            _check_stable(self.Lambda1[i], f"model {i + 1} Lambda1")
            for G, label, box in (
                (self.Gamma[i], "Gamma", self.theta_bounds),
                (self.Gamma_D[i], "Gamma_D", self.theta_D_bounds),
                (self.Gamma_C[i], "Gamma_C", self.theta_C_bounds),
            ):
                _check_spd(G, f"model {i + 1} {label}")
                if box is not None and np.abs(G - np.diag(np.diag(G))).max() > 0:
                    raise ConfigurationError(f"model {i + 1} {label} must be diagonal when its estimate is projected (3.34)")

        theta0 = np.stack([check_vector(mo.theta, m, f"model {i + 1} theta") for i, mo in enumerate(models)])
        thetaD0 = np.stack([check_vector(mo.theta_D, mD, f"model {i + 1} theta_D") for i, mo in enumerate(models)])
        thetaC0 = np.stack([check_vector(mo.theta_C, mC, f"model {i + 1} theta_C") for i, mo in enumerate(models)])
        shat0 = np.stack([
            np.zeros(n) if mo.s_hat is None else check_vector(mo.s_hat, n, f"model {i + 1} s_hat") for i, mo in enumerate(models)
        ])
        for arr, box, label in ((thetaD0, self.theta_D_bounds, "theta_D"), (theta0, self.theta_bounds, "theta"), (thetaC0, self.theta_C_bounds, "theta_C")):
            if box is None:
                continue
            clipped = np.clip(arr, box[0], box[1])
            for i in np.flatnonzero(np.any(clipped != arr, axis=1)):
                warnings.warn(
                    f"model {i + 1}: {label}(0) = {arr[i]} lies outside its projection box; clipped to {clipped[i]} "
                    "(projection needs it inside, SPEC §5 convention)",
                    stacklevel=2,
                )
            arr[...] = clipped

        # flat continuous state: [s_hat (N n) | theta (N m) | theta_D (N mD) | theta_C (N mC) | J (N)]
        sizes = [self.N * n, self.N * m, self.N * mD, self.N * mC, self.N]
        edges = np.concatenate([[0], np.cumsum(sizes)])
        self._slices = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
        self._shapes = [(self.N, n), (self.N, m), (self.N, mD), (self.N, mC), (self.N,)]
        self._x0 = np.concatenate([shat0.ravel(), theta0.ravel(), thetaD0.ravel(), thetaC0.ravel(), np.zeros(self.N)])
        self.reset()

    # ---- state layout ---------------------------------------------------------------
    def unpack(self, x: np.ndarray):
        """Views (s_hat, theta, theta_D, theta_C, J) into a flat state vector."""
        return tuple(x[s].reshape(shape) for s, shape in zip(self._slices, self._shapes))

    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    def initial_sigma(self) -> int:
        return 0

    def clip(self, x: np.ndarray) -> np.ndarray:
        """Keep projected estimates inside their boxes (RK stages may overshoot slightly)."""
        s_hat, theta, theta_D, theta_C, J = self.unpack(x)
        for arr, box in ((theta_D, self.theta_D_bounds), (theta, self.theta_bounds), (theta_C, self.theta_C_bounds)):
            if box is not None:
                np.clip(arr, box[0], box[1], out=arr)
        np.maximum(J, 0.0, out=J)
        return x

    # ---- the equations ------------------------------------------------------------
    def rhs(self, t, q, dq, x, sigma, u_applied=None):
        """Candidate controls, predictors, adaptive laws and costs of all N models.

        Returns (u, ẋ, s̃): the applied torque u = u_(σ) (4.17) (or ``u_applied`` if
        given: the predictors (4.1) are driven by the torque actually applied), the
        time derivative of the flat state, and s̃ (N, nv).
        """
        e, de, v, dv, s = self.signals(t, q, dq)
        st = self.par.step(q, dq, v, dv)
        s_hat, theta, theta_D, theta_C, J = self.unpack(x)
        s_tilde = s[None, :] - s_hat
        D_hat = st.D_hat(theta_D)  # (N, n, n), (3.14)
        YC = st.Y_C(s_hat)  # (N, n, mC)
        C_hat_s = np.einsum("nim,nm->ni", YC, theta_C) + s_hat @ st.C0.T  # Ĉ ŝ, (4.15)
        Y_theta = theta @ st.Y.T + st.y0  # (N, n)
        u_models = self.candidate_controls(Y_theta, s_tilde, D_hat, s_hat, C_hat_s)
        u = u_models[sigma] if u_applied is None else u_applied
        ds_hat = self.predictor(u, Y_theta, s_tilde, D_hat, C_hat_s)
        dtheta, dtheta_D, dtheta_C = self.adaptive_laws(st, s_tilde, ds_hat, YC, theta, theta_D, theta_C)
        dJ = self.cost_rate(J, s_tilde)
        dx = np.concatenate([ds_hat.ravel(), dtheta.ravel(), dtheta_D.ravel(), dtheta_C.ravel(), dJ])
        return u, dx, s_tilde

    def candidate_controls(self, Y_theta, s_tilde, D_hat, s_hat, C_hat_s):
        """Control signals (4.13) of all models (erratum: Ĉ is Ĉ_(i)); (3.40) for N = 1:
        u_(i) = Y θ_(i) − K0(i) s̃_(i) − D̂_(i) Λ1(i) ŝ_(i) + Ĉ_(i) ŝ_(i)."""
        return Y_theta - _bmv(self.K0, s_tilde) - _bmv(D_hat, _bmv(self.Lambda1, s_hat)) + C_hat_s

    def predictor(self, u, Y_theta, s_tilde, D_hat, C_hat_s):
        """Adaptive predictors (4.1) (3.7 for N = 1), solved for dŝ_(i)/dt with each model's
        own D̂_(i)⁻¹: D̂_(i) dŝ_(i) + Ĉ_(i) ŝ_(i) = u − Y θ_(i) + K0(i) s̃_(i). For the
        applied model this reduces to dŝ/dt = −Λ1 ŝ (3.41)–(3.42)."""
        rhs = u[None, :] - Y_theta + _bmv(self.K0, s_tilde) - C_hat_s
        return np.linalg.solve(D_hat, rhs[..., None])[..., 0]

    def adaptive_laws(self, st: StepRegressors, s_tilde, ds_hat, YC, theta, theta_D, theta_C):
        """Adaptive laws (4.9)–(4.11) (3.19–3.21 and 3.34 for N = 1):
        θ̇_D(i) = −Γ_D(i) Y_D(q, dŝ_(i))ᵀ s̃_(i) + f_D(i),  θ̇_C(i) = −Γ_C(i) Y_C(q, q̇, ŝ_(i))ᵀ s̃_(i),
        θ̇_(i) = −Γ_(i) Yᵀ s̃_(i)."""
        g_D = -_bmv(self.Gamma_D, np.einsum("nim,ni->nm", st.Y_D(ds_hat), s_tilde))  # (3.35)
        g_C = -_bmv(self.Gamma_C, np.einsum("nim,ni->nm", YC, s_tilde))
        g = -_bmv(self.Gamma, s_tilde @ st.Y)
        if self.theta_D_bounds is not None:
            g_D = project(theta_D, g_D, *self.theta_D_bounds)
        if self.theta_C_bounds is not None:
            g_C = project(theta_C, g_C, *self.theta_C_bounds)
        if self.theta_bounds is not None:
            g = project(theta, g, *self.theta_bounds)
        return g, g_D, g_C

    def cost_rate(self, J, s_tilde):
        """Cost (4.16) as an ODE: J̇_(i) = −λ J_(i) + s̃_(i)ᵀ s̃_(i), J_(i)(0) = 0."""
        return -self.lam * J + np.einsum("ni,ni->n", s_tilde, s_tilde)

    def decide(self, tick: int, t: float) -> None:
        """Switching (4.17) at a control tick: σ = argmin_k J_(k), at least ``dwell_ticks``
        after the last switch (or t = 0), never once every J_(i) ≤ ε0."""
        J = self.unpack(self._x)[4]
        if self._stopped or self.N == 1:
            return
        if self.eps0 > 0 and np.all(J <= self.eps0):
            self._stopped = True
            return
        if tick - self._last_switch < self.dwell_ticks:
            return
        best = int(np.argmin(J))
        if best != self._sigma and J[best] < J[self._sigma]:
            self._switches.append(Switch(t, tick, self._sigma, best, tuple(float(j) for j in J)))
            self._sigma = best
            self._last_switch = tick

    # ---- inspection -----------------------------------------------------------------
    @property
    def state(self) -> ControllerState:
        """A snapshot of the evolving state (copies)."""
        s_hat, theta, theta_D, theta_C, J = (a.copy() for a in self.unpack(self._x))
        return ControllerState(
            t=self._t,
            tick=self._tick,
            sigma=self._sigma,
            theta=theta,
            theta_D=theta_D,
            theta_C=theta_C,
            s_hat=s_hat,
            s_tilde=self._s_tilde.copy(),
            J=J,
            u=None if self._u is None else self._u.copy(),
            switches=list(self._switches),
        )

    @property
    def switching_stopped(self) -> bool:
        return self._stopped
