"""Composite adaptive control (Slotine & Li 1989, "Composite adaptive control of robot
manipulators", Automatica 25(4); gradient form): the Slotine–Li law driven by the
tracking error s and by the prediction error ε of a filtered torque.

    u = Y(q, q̇, v, v̇) θ̂ + y0 − K_D s,        θ̂̇ = −Γ (Yᵀ s + W_fᵀ R ε),        ε = W_f θ̂ − τ_f

τ_f is the applied torque through λ_f / (p + λ_f); W_f is the matching filtered regressor,
τ_f = W_f θ* exactly, built without q̈ from the momentum form of (2.3),
u = d/dt (D q̇) − C(q, q̇)ᵀ q̇ + φ(q) (Ḋ = C + Cᵀ, (2.6)):

    W_f = λ_f (M − M_f) + N_f,   M θ = D q̇,   N θ = −Cᵀ q̇ + φ,   (·)_f = λ_f / (p + λ_f) [·],

with M_f(0) = M(q(0), q̇(0)) (the filter of d/dt (D q̇) starts at the first measurement)
and N_f(0) = 0, τ_f(0) = 0. With V = ½ sᵀ D s + ½ θ̃ᵀ Γ⁻¹ θ̃ this gives V̇ = −sᵀ K_D s −
εᵀ R ε ≤ 0. The derivation: docs/baselines.md#composite.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ConfigurationError, check_matrix, check_scalar
from ..friction_columns import friction_into
from ..parametrization import Parametrization
from .base import Signal
from .baselines import estimates_of, gain_option, gather, refuse_boxes
from .gains import check_spd
from .kernels import project
from .registry import register
from .slotine_li import SlotineLi, minus_gain


@njit(cache=True, error_model="numpy")
def composite_law(WDC, Wg, dq, v, dv, s, x, cols_in, H_in, cols_g, H_g, pf, K_D, G_diag, G_full, lo, hi, R, lam, decay,
                  M0, W, Y, M, N, u, dx, eps):
    """The composite law (module doc) at one instant, from the bases WDC = [W_D[k] | W_C[k]]
    (2 nv, nv, p) and W_g (nv, p) at (q, q̇) (:class:`~mmac.workspace.Workspace`):

    W(D v̇ + C v) = Σ_k v̇_k W_D[k] + v_k W_C[k]  (3.3),   W(D q̇) = Σ_k q̇_k W_D[k],
    W(Cᵀ q̇)[k] = Σ_j q̇_j W_C[k][j]  (C b = Σ_k b_k W_C[k] π),

    mapped onto θ = [inertial | gravity] (and a last column W π_fixed for the known links):
    Y, M = [W(D q̇) | 0 | ·], N = [−W(Cᵀ q̇) | W_g | ·]. With x = [θ̂ | Z | τ_f]:
    W_f = λ_f M + Z − λ_f ``decay`` M0, ε = W_f [θ̂; 1] − τ_f, u = Y θ̂ + y0 − K_D s,
    θ̂̇ = −Γ (Yᵀ s + W_fᵀ R ε) projected (3.34)–(3.36), Ż = λ_f (N − λ_f M − Z),
    τ̇_f = λ_f (u − τ_f). Scratch W (3, nv, p); Y (nv, m), M, N (nv, m + 1) are left filled."""
    n, p = Wg.shape
    m = Y.shape[1]
    m1 = m + 1
    for j in range(n):
        for c in range(p):
            a = 0.0
            b = 0.0
            ct = 0.0
            for k in range(n):
                a += dv[k] * WDC[k, j, c] + v[k] * WDC[n + k, j, c]
                b += dq[k] * WDC[k, j, c]
                ct += dq[k] * WDC[n + j, k, c]
            W[0, j, c], W[1, j, c], W[2, j, c] = a, b, ct
    m_in = cols_in.shape[0] if H_in.shape[0] == 0 else H_in.shape[1]
    gather(W[0], cols_in, H_in, Y, 0, 1.0)
    gather(Wg, cols_g, H_g, Y, m_in, 1.0)
    M[:, :] = 0.0
    gather(W[1], cols_in, H_in, M, 0, 1.0)
    gather(W[2], cols_in, H_in, N, 0, -1.0)
    gather(Wg, cols_g, H_g, N, m_in, 1.0)
    for j in range(n):
        y0 = 0.0
        mk = 0.0
        nk = 0.0
        for c in range(pf.shape[0]):
            y0 += (W[0, j, c] + Wg[j, c]) * pf[c]
            mk += W[1, j, c] * pf[c]
            nk += (Wg[j, c] - W[2, j, c]) * pf[c]
        M[j, m], N[j, m] = mk, nk
        acc = y0
        for k in range(m):
            acc += Y[j, k] * x[k]
        for k in range(n):
            acc -= K_D[j, k] * s[k]
        u[j] = acc
    off = m + n * m1
    Wf = np.empty((n, m1))
    for j in range(n):
        acc = -x[off + j]
        for c in range(m1):
            w = lam * M[j, c] + x[m + j * m1 + c] - lam * decay * M0[j, c]
            Wf[j, c] = w
            acc += w * (x[c] if c < m else 1.0)
        eps[j] = acc
    Re = np.empty(n)
    for j in range(n):
        acc = 0.0
        for k in range(n):
            acc += R[j, k] * eps[k]
        Re[j] = acc
    g = np.empty(m)
    for k in range(m):
        acc = 0.0
        for j in range(n):
            acc += Y[j, k] * s[j] + Wf[j, k] * Re[j]
        g[k] = acc
    th = x[:m]
    d_th = dx[:m]
    minus_gain(G_diag, G_full, g, d_th)
    if lo.shape[0]:
        project(th, d_th, lo, hi)
    for j in range(n):
        for c in range(m1):
            dx[m + j * m1 + c] = lam * (N[j, c] - lam * M[j, c] - x[m + j * m1 + c])
        dx[off + j] = lam * (u[j] - x[off + j])


class CompositeAdaptive(SlotineLi):
    """Composite adaptive control (module doc): Slotine–Li plus the filtered-torque prediction error.

    Args (beyond :class:`~mmac.control.slotine_li.SlotineLi`'s):
        lambda_f: λ_f > 0 (rad/s) of the first-order filter λ_f / (p + λ_f).
        R: the prediction error's weight, nv × nv symmetric positive definite.

    State x = [θ̂ (m) | Z (nv (m + 1)) | τ_f (nv)], with Z = N_f − λ_f M_f, filtered from
    zero, over θ's m columns and one column for the known remainder (``y0``'s links):
    Ż = λ_f (N − λ_f M − Z), τ̇_f = λ_f (u − τ_f). The part of M_f(0) that Z does not hold,
    −λ_f e^{−λ_f (t − t₀)} M(q(t₀), q̇(t₀)), comes from the first evaluation after
    :meth:`reset` (the run's first measurement, at t₀), which the controller keeps.
    Records ``theta``, ``s``, ``V`` (as Slotine–Li) and ``epsilon`` (ε).

    The ε term makes the adaptation stiff: its rate is about Γ R ‖W_f‖², which the step
    dt must resolve (RK4: Γ R ‖W_f‖² dt < 2.7).
    """

    def __init__(self, par: Parametrization, *, theta=None, Gamma=1.0, K_D=1.0, Lambda=1.0, theta_bounds=None,
                 lambda_f: float = 10.0, R=1.0, dt: float = 1e-3, trajectory=None):
        if not isinstance(par, Parametrization):
            raise ConfigurationError(f"par must be a mmac Parametrization, got {type(par).__name__}")
        n, m = par.nv, par.m
        self.lambda_f = check_scalar(lambda_f, "lambda_f (filter bandwidth, rad/s)", positive=True)
        self.R = check_matrix(R, (n, n), "R")
        check_spd(self.R, "R")
        self.workspace = par.create_workspace()
        self._start = None  # (t₀, M(q(t₀), q̇(t₀))) of the run's first evaluation
        self.epsilon = np.zeros(n)
        self._mZ = (m, m + 1)
        self._W = np.empty((3, n, 10 * n))
        self._M, self._N = np.empty((n, m + 1)), np.zeros((n, m + 1))
        super().__init__(par, theta=theta, Gamma=Gamma, K_D=K_D, Lambda=Lambda, theta_bounds=theta_bounds, dt=dt,
                         trajectory=trajectory)

    # ---- state ------------------------------------------------------------------------
    def unpack(self, x: np.ndarray):
        """Views (θ̂ (m), Z (nv, m + 1), τ_f (nv)) of a state x (or (T, ·) views of a stack)."""
        n, (m, m1) = self.nv, self._mZ
        lead = x.shape[:-1]
        return x[..., :m], x[..., m : m + n * m1].reshape(lead + (n, m1)), x[..., m + n * m1 :]

    def initial_state(self) -> np.ndarray:
        n, m1 = self.nv, self._mZ[1]
        return np.concatenate((self._theta0, np.zeros(n * m1 + n)))

    def state_bounds(self):
        """θ̂'s projection box (the filter states free), or None."""
        if self.theta_bounds is None:
            return None
        free = np.full(self.nv * (self._mZ[1] + 1), np.inf)
        return np.concatenate((self.theta_bounds[0], -free)), np.concatenate((self.theta_bounds[1], free))

    def state_entry(self, k: int):
        m, m1 = self._mZ
        return ("theta" if k < m else "Z (filtered regressor)" if k < m + self.nv * m1 else "tau_f (filtered torque)"), None

    def reset(self, *, trajectory=None) -> None:
        super().reset(trajectory=trajectory)
        self._start = None
        self.epsilon[...] = 0.0

    # ---- the law ------------------------------------------------------------------------
    def evaluate(self, t, q, dq, x, *, clip=False, out=None, u_applied=None):
        """(u, ẋ) of the composite law (module doc) at (t, q, q̇, x): the workspace's bases
        (:meth:`~mmac.workspace.Workspace.evaluate`), then :func:`composite_law`.
        ``u_applied``: the torque the filter τ_f sees, if not the law's (the torque held over
        a period, at the RK4 stages of :meth:`~mmac.Controller.update`); u is then it."""
        if clip and self.theta_bounds is not None:  # the filter states are free
            theta = x[: self._mZ[0]]
            np.clip(theta, *self.theta_bounds, out=theta)
        _, _, v, dv, s = self.signals(t, q, dq)
        WDC, Wg = self.workspace.evaluate(q, dq)
        if self._friction is not None:  # θ's friction columns Y_f(q̇) in Y and in N (τ_f(q̇) is no d/dt term: M has none)
            codes, eps, off = self._friction
            friction_into(dq, codes, eps, self._Y, off)
            friction_into(dq, codes, eps, self._N, off)
        u, dx = (np.empty(self.nv), np.empty(x.size)) if out is None else out
        first = self._start is None  # the run's first measurement: M_f(t₀) = M(q(t₀), q̇(t₀)), M itself there
        decay = 1.0 if first else math.exp(-self.lambda_f * (t - self._start[0]))
        composite_law(WDC, Wg, dq, v, dv, s, x, *self._consts, self.R, self.lambda_f, decay,
                      self._M if first else self._start[1], self._W, self._Y, self._M, self._N, u, dx, self.epsilon)
        if first:
            self._start = (float(t), self._M.copy())
        if u_applied is not None or self.torque_limit is not None:
            u[...] = self.saturate(u) if u_applied is None else u_applied
            tau_f = x[x.size - self.nv :]
            dx[x.size - self.nv :] = self.lambda_f * (u - tau_f)  # the filter sees the applied torque
        self.s[...] = s
        return u, dx

    # ---- what a run records -------------------------------------------------------------
    @property
    def signal_specs(self):
        return (*super().signal_specs, Signal("epsilon", (self.nv,), r"$\varepsilon$", unit="N·m", kind="state"))

    def record(self) -> tuple:
        return (self.s.copy(), self.epsilon.copy())

    def signal_values(self, t, q, dq, X, records, plant) -> dict:
        out = super().signal_values(t, q, dq, X, records, plant)
        out["epsilon"] = np.array([r[1] for r in records], dtype=float).reshape(len(t), self.nv)
        return out


def _composite(spec) -> CompositeAdaptive:
    """Composite adaptation: as "slotine-li", plus options lambda_f (default 10 rad/s) and R (default 1)."""
    model = estimates_of(spec, "composite", required=True)
    refuse_boxes(spec, "composite", allowed=("theta",))
    return CompositeAdaptive(spec.par, theta=model.theta, Gamma=model.Gamma, K_D=gain_option(spec, "K_D", model.K0),
                             Lambda=spec.Lambda, theta_bounds=spec.boxes.get("theta"),
                             lambda_f=spec.options.number("lambda_f", 10.0, positive=True), R=gain_option(spec, "R", 1.0),
                             dt=spec.dt, trajectory=spec.trajectory)


register("composite", _composite, options=("K_D", "lambda_f", "R"), needs_models=True,
         summary="composite adaptation (Slotine & Li 1989): Slotine–Li driven by s and a filtered-torque prediction error")

__all__ = ["CompositeAdaptive"]
