"""The thesis's adaptive controller: N dynamic-prediction-error models with switching.

:class:`AdaptiveController` runs N adaptive models (4.1), each with its own estimates
θ_(i), θ_D(i), θ_C(i), predictor ŝ_(i) and cost J_(i) (4.16), all driven by the applied
torque; a selection rule (:mod:`mmac.control.switching`, by default the switching of
(4.17)) decides which candidate control (4.13) is applied. The single-model scheme of
Ch. 3 is N = 1 of the same code.

All N models share one evaluation's Pinocchio calls (:meth:`~mmac.workspace.Workspace.fill`):
the inertia basis, gravity and the Coriolis basis (or each model's Coriolis regressor,
when that is fewer calls). Everything else is one compiled call,
:func:`~mmac.control.step.adaptive_step`, in link-parameter space: each model's estimates
θ_all = [θ | θ_D | θ_C] become link-parameter vectors, so Y θ_(i), D̂_(i) and Ĉ_(i) are
products with Pinocchio's regressor blocks and the adaptive-law gradients are
Hᵀ (Wᵀ s̃)[cols] (:class:`~mmac.parametrization.BlockMap`: Y = W[:, cols] H). The flat
state is laid out model by model, rows [ŝ | θ | θ_D | θ_C | J] of ``x.reshape(N, K)``
(:meth:`AdaptiveController.unpack`).

Conventions where the thesis is silent (docs/conventions.md#conventions): J_(i)(0) = 0; a θ_D(0)
outside its box is clipped into it with a warning; the switching conventions are the
rule's (:mod:`mmac.control.switching`).
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..certificate import certify_inertia_box
from ..errors import (
    ConfigurationError,
    MmacError,
    ParametrizationError,
    check_matrix,
    check_scalar,
    check_vector,
    fast_vector,
)
from ..friction_columns import check_friction_gain, theta_box_with_friction
from ..parametrization import Parametrization
from ..physical import EPS, lambda_min, link_gain, project_bodies, pseudo_inertia
from .base import Signal
from .gains import box, check_spd, check_stable, diagonals
from .kernels import reference_velocity
from .step import StepBinding, adaptive_step
from .switching import SelectionRule, Switch, Switching
from .tracking import TrackingController

_E1 = np.zeros(0)
_E3 = np.zeros((0, 0, 0))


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




@dataclass
class ControllerState:
    """The evolving state of an :class:`AdaptiveController` (a snapshot, copies).

    theta: (N, m), theta_D: (N, m_D), theta_C: (N, m_C) estimates of the N models.
    s_hat: (N, nv) predictor states ŝ_(i);  s_tilde: (N, nv) s̃_(i) = s − ŝ_(i) at the last instant.
    J: (N,) costs (4.16);  sigma: the applied model (0-based);  tick: last control tick.
    switches: the switch log (:class:`~mmac.control.switching.Switch`).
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


class _Fixed:
    """A setting of :class:`AdaptiveController` that its compiled step holds from the
    construction on (:class:`~mmac.control.step.StepConstants`, or what the constructor
    derives from it): read freely; assigning it later raises instead of being silently ignored."""

    def __set_name__(self, owner, name):
        self.name, self.slot = name, "_fixed_" + name

    def __get__(self, obj, objtype=None):
        return self if obj is None else obj.__dict__[self.slot]

    def __set__(self, obj, value):
        if "_bindings" in obj.__dict__:
            raise ConfigurationError(
                f"{self.name} is fixed once the controller is built (its compiled step holds it): "
                f"build a new {type(obj).__name__} with the new {self.name}"
            )
        obj.__dict__[self.slot] = value


class AdaptiveController(TrackingController):
    """N dynamic-prediction-error adaptive models with switching (Ch. 4); N = 1 is Ch. 3.

    Args:
        par: the parametrization (θ, θ_D, θ_C and their regressors).
        models: one :class:`AdaptiveModel` per model (initial estimates and gains).
        Lambda: Λ of the signals (3.1), shared by all models.
        theta_D_bounds: (lower, upper) of the projection (3.34)–(3.36); they should
            satisfy Assumption 3.1 (see :func:`mmac.certificate.certify_inertia_box`).
            ``None`` disables projection (D̂ may then become singular).
        theta_bounds, theta_C_bounds: optional boxes on θ and θ_C (same projection). With
            friction columns (:meth:`~mmac.Parametrization.with_friction`) θ's friction
            coefficients are projected onto [0, ∞) when theta_bounds is None, and a
            theta_bounds must keep them non-negative (docs/friction.md).
        lam: forgetting factor λ ≥ 0 of the cost (4.16).
        T_min: dwell time between switches (rounded to whole ticks of dt) of the default
            rule, :class:`~mmac.control.switching.Switching`.
        eps0: switching stops for good once every J_(i) ≤ eps0 (default rule).
        rule: the selection rule (:mod:`mmac.control.switching`), instead of T_min and eps0.
        dt: control period (one tick).
        trajectory: the desired trajectory (may also be bound by :meth:`reset`).
        theta_D_physical: keep every adapted body's estimate physically consistent,
            P ⪰ ε 1₄ for its pseudo-inertia P, instead of a box on θ_D (docs/physical.md):
            True (ε = :data:`mmac.physical.EPS`) or ε > 0. Needs a parametrization with
            θ_D in link parameters (``parametrize(robot, D="links")``) and no
            theta_D_bounds. Each model's Γ_D is then read per body: a diagonal constant
            over a body's ten entries, γ_b, is applied as γ_b Q⁻¹ (:func:`mmac.physical.body_gain`,
            the metric that makes the projection the Γ_D one); a Γ_D already of that form
            is kept; any other is refused. θ_D(0) outside the set is projected onto it
            (with a warning, as a box clips it).
        certify: check Assumption 3.1 on ``theta_D_bounds``
            (:func:`mmac.certificate.certify_inertia_box`, default settings, cached per
            parametrization and box) and refuse a box that fails it; ``False`` builds the
            controller without the check.

    The gains, boxes, Λ and λ are fixed at construction (the compiled step binds them
    once): assigning one later raises :class:`ConfigurationError`; build a new
    controller to change them.
    """

    Lambda, K0, Lambda1, Gamma, Gamma_D, Gamma_C = (_Fixed() for _ in range(6))
    theta_D_bounds, theta_bounds, theta_C_bounds, lam = (_Fixed() for _ in range(4))

    def __init__(
        self,
        par: Parametrization,
        models: Sequence[AdaptiveModel],
        *,
        Lambda=1.0,
        theta_D_bounds=None,
        theta_bounds=None,
        theta_C_bounds=None,
        theta_D_physical=False,
        lam: float = 0.5,
        T_min: float = 0.0,
        eps0: float = 0.0,
        rule: SelectionRule | None = None,
        dt: float = 1e-3,
        trajectory=None,
        certify: bool = True,
    ):
        super().__init__(par, Lambda=Lambda, dt=dt, trajectory=trajectory)
        if isinstance(models, AdaptiveModel):
            raise ConfigurationError("models: expected a sequence of AdaptiveModel, got one AdaptiveModel (use [model])")
        try:
            models = list(models)
        except TypeError as exc:
            raise ConfigurationError(f"models: expected a sequence of AdaptiveModel, got {type(models).__name__}") from exc
        if not models:
            raise ConfigurationError("models: expected at least one AdaptiveModel, got none (N = 0)")
        for i, mo in enumerate(models):
            if not isinstance(mo, AdaptiveModel):
                raise ConfigurationError(f"models[{i}] (model {i + 1}): expected an AdaptiveModel, got {type(mo).__name__}")
        n, m, mD, mC = self.nv, par.m, par.m_D, par.m_C
        self.N = len(models)
        self.lam = check_scalar(lam, "lam (λ of the cost 4.16)", nonnegative=True)
        if rule is None:
            rule = Switching(T_min, eps0)
        elif not isinstance(rule, SelectionRule):
            raise ConfigurationError(f"rule: expected a mmac SelectionRule (e.g. mmac.Switching(T_min)), got {type(rule).__name__}")
        elif (T_min, eps0) != (0.0, 0.0):
            raise ConfigurationError("T_min and eps0 are settings of the switching rule: give them to mmac.Switching, not with rule=")
        rule.bind(self.dt)
        self.rule = rule
        self.theta_D_bounds = box(theta_D_bounds, mD, "theta_D_bounds")
        self.theta_bounds = box(theta_bounds, m, "theta_bounds")
        friction_box = theta_box_with_friction(par, self.theta_bounds)  # with friction columns: theirs checked, [0, ∞) by default
        self.theta_C_bounds = box(theta_C_bounds, mC, "theta_C_bounds")
        def stack(attr, shape, label):
            return np.stack([check_matrix(getattr(mo, attr), shape, f"model {i + 1} {label}") for i, mo in enumerate(models)])

        self.K0 = stack("K0", (n, n), "K0")
        self.Lambda1 = stack("Lambda1", (n, n), "Lambda1")
        self.Gamma = stack("Gamma", (m, m), "Gamma")
        self.Gamma_D = stack("Gamma_D", (mD, mD), "Gamma_D")
        self.Gamma_C = stack("Gamma_C", (mC, mC), "Gamma_C")
        self._physical_eps, bodies = self._physical_setting(theta_D_physical, par)
        self._certify(par, certify)
        if bodies:  # Γ_D(i) per body as γ_b Q⁻¹ (docs/physical.md)
            self.Gamma_D = np.stack([self._physical_gain(self.Gamma_D[i], len(bodies), i) for i in range(self.N)])
        for i in range(self.N):
            check_spd(self.K0[i], f"model {i + 1} K0")
            check_stable(self.Lambda1[i], f"model {i + 1} Lambda1")
            if friction_box is not None:
                check_friction_gain(par, self.Gamma[i], f"model {i + 1} Gamma")
            for G, label, bounds in (
                (self.Gamma[i], "Gamma", self.theta_bounds),
                (self.Gamma_D[i], "Gamma_D", self.theta_D_bounds),
                (self.Gamma_C[i], "Gamma_C", self.theta_C_bounds),
            ):
                check_spd(G, f"model {i + 1} {label}")
                if bounds is not None and np.abs(G - np.diag(np.diag(G))).max() > 0:
                    raise ConfigurationError(f"model {i + 1} {label} must be diagonal when its estimate is projected (3.34)")

        theta0 = np.stack([check_vector(mo.theta, m, f"model {i + 1} theta") for i, mo in enumerate(models)])
        thetaD0 = np.stack([check_vector(mo.theta_D, mD, f"model {i + 1} theta_D") for i, mo in enumerate(models)])
        thetaC0 = np.stack([check_vector(mo.theta_C, mC, f"model {i + 1} theta_C") for i, mo in enumerate(models)])
        shat0 = np.stack([
            np.zeros(n) if mo.s_hat is None else check_vector(mo.s_hat, n, f"model {i + 1} s_hat") for i, mo in enumerate(models)
        ])
        for arr, bounds, label in ((thetaD0, self.theta_D_bounds, "theta_D"), (theta0, self.theta_bounds, "theta"), (thetaC0, self.theta_C_bounds, "theta_C")):
            if bounds is None:
                continue
            clipped = np.clip(arr, bounds[0], bounds[1])
            for i in np.flatnonzero(np.any(clipped != arr, axis=1)):
                warnings.warn(
                    f"model {i + 1}: {label}(0) = {arr[i]} lies outside its projection box; clipped to {clipped[i]} "
                    "(projection needs it inside: docs/conventions.md#clipping)",
                    stacklevel=2,
                )
            arr[...] = clipped
        if bodies:
            for i in range(self.N):
                before = thetaD0[i].copy()
                if project_bodies(thetaD0[i], np.arange(0, 10 * len(bodies), 10), self._physical_eps):
                    lam_min = np.linalg.eigvalsh(pseudo_inertia(before.reshape(-1, 10)))[:, 0]
                    warnings.warn(
                        f"model {i + 1}: theta_D(0) is not physically consistent (smallest pseudo-inertia eigenvalue "
                        f"{lam_min.min():.3g}, body {int(np.argmin(lam_min)) + 1} of θ_D); projected onto P ⪰ "
                        f"{self._physical_eps:g}·1 (docs/physical.md)", stacklevel=2)

        # flat continuous state, model by model: x.reshape(N, K) has rows
        # [s_hat (n) | theta (m) | theta_D (mD) | theta_C (mC) | J (1)], K = n + m + mD + mC + 1;
        # θ_all = [θ | θ_D | θ_C] is the row order of the stacked regressor (StepRegressors)
        self._K = K = n + m + mD + mC + 1
        edges = np.cumsum([0, n, m, mD, mC, 1])
        self._cols = tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(edges))
        self._J = slice(K - 1, None, K)  # J of every model in the flat state
        self._x0 = np.hstack([shat0, theta0, thetaD0, thetaC0, np.zeros((self.N, 1))]).ravel()
        # each model's Y_C(q, q̇, ŝ_(i)) from Pinocchio (2 N calls) instead of the Coriolis
        # basis (2 nv calls, of which W_in needs 2 anyway) when that saves at least 6 calls,
        # N + 3 < nv: below that the per-model bookkeeping (about 2 µs a model) eats the
        # saving (measured on the Panda and the UR5, docs/performance.md)
        self._coriolis_basis = self.N + 3 >= n
        # Γ_all = blockdiag(Γ, Γ_D, Γ_C) per model, by its diagonals when every one is
        # diagonal (adaptive_laws): the other is an empty placeholder
        G_all = np.stack([scipy.linalg.block_diag(self.Gamma[i], self.Gamma_D[i], self.Gamma_C[i])
                          for i in range(self.N)]).reshape(self.N, m + mD + mC, m + mD + mC)
        d = diagonals(G_all)
        self._G_diag, self._G_full = (d, np.zeros((0, 0, 0))) if d is not None else (np.zeros((0, 0)), G_all)
        if bodies and d is None and diagonals(self.Gamma) is not None and diagonals(self.Gamma_C) is not None:
            # Γ_D by bodies of ten (adaptive_laws): the diagonals, and Γ_D's rows within their body's block
            self._G_diag = np.ascontiguousarray(np.diagonal(G_all, axis1=1, axis2=2))
            self._G_full = np.ascontiguousarray(np.stack([
                np.concatenate([self.Gamma_D[i][10 * b : 10 * b + 10, 10 * b : 10 * b + 10] for b in range(len(bodies))])
                for i in range(self.N)]))
        # the boxes of θ_all (±inf where a block is free), empty without any box
        boxes = (self.theta_bounds if friction_box is None else friction_box, self.theta_D_bounds, self.theta_C_bounds)
        self._theta_box = (np.zeros(0), np.zeros(0))  # no box: empty
        if any(b is not None for b in boxes):
            self._theta_box = tuple(
                np.concatenate([np.full(size, side * np.inf) if b is None else b[k] for b, size in zip(boxes, (m, mD, mC))])
                for k, side in ((0, -1), (1, 1))
            )
        # the box of the flat state: projection boxes (3.34), J ≥ 0, everything else free
        row_lo, row_hi = np.full(K, -np.inf), np.full(K, np.inf)
        if self._theta_box[0].size:
            row_lo[n : K - 1], row_hi[n : K - 1] = self._theta_box
        row_lo[K - 1] = 0.0
        self.state_lower, self.state_upper = np.tile(row_lo, self.N), np.tile(row_hi, self.N)
        events_lo = self.state_lower.copy()  # the events: the projection boxes only, not J ≥ 0 (J never reaches 0 from above)
        events_lo[K - 1 :: K] = -np.inf
        self.declare_state(self._x0, self.state_lower, self.state_upper, event_lower=events_lo)
        self._D_hat = np.zeros((self.N, n, n))  # D̂_(i) of the last evaluation (inverted_matrices)
        self._s_tilde = np.zeros((self.N, n))  # s̃_(i) of the last evaluation (record)
        self._v_row = np.empty((1, n))  # v of (3.1) for W_C(q, q̇, v) without the Coriolis basis
        self._one_hot = np.zeros(self.N)  # rhs(sigma=...)'s weights
        # the compiled step's constants, with and without the Coriolis basis, bound to this
        # controller's own workspace (the gains, boxes and D̂ are bound once: fixed from here on)
        self.workspace = par.create_workspace()
        arrays = dict(Lambda=self.Lambda, K0=self.K0, L1=self.Lambda1, G_diag=self._G_diag, G_full=self._G_full,
                      lo=self._theta_box[0], hi=self._theta_box[1], lam=self.lam, D_hat=self._D_hat)
        self._bindings = {basis: StepBinding(self.workspace, basis, par.layout, arrays) for basis in (True, False)}
        # where each adapted body's ten parameters start in the flat state (project_state)
        self._physical_offsets = np.array([i * K + n + m + 10 * j for i in range(self.N) for j in range(len(bodies))],
                                          dtype=np.intp)
        self.reset()
        self.warm_up()

    _rebound = ("_step_consts", "_hot_basis", "_hot_inertia")

    # ---- settings of the rule -------------------------------------------------------
    @property
    def T_min(self) -> float:
        """The dwell time of the switching rule (:class:`~mmac.control.switching.Switching`)."""
        return getattr(self.rule, "T_min", 0.0)

    @T_min.setter
    def T_min(self, value) -> None:
        self._refuse("T_min")

    @property
    def eps0(self) -> float:
        """The ε0 stop of the switching rule."""
        return getattr(self.rule, "eps0", 0.0)

    @eps0.setter
    def eps0(self, value) -> None:
        self._refuse("eps0")

    def _refuse(self, name: str) -> None:
        raise ConfigurationError(f"{name} is fixed once the controller is built (its switching rule holds it): "
                                 f"build a new {type(self).__name__} with the new {name}")

    @property
    def dwell_ticks(self) -> int:
        return getattr(self.rule, "dwell_ticks", 0)

    # ---- state layout ---------------------------------------------------------------
    def unpack(self, x: np.ndarray):
        """Views (s_hat (N, n), theta (N, m), theta_D (N, m_D), theta_C (N, m_C), J (N,))
        into a flat state vector (also of a (T, N K) stack of them: (T, N, ·) views)."""
        X = x.reshape(x.shape[:-1] + (self.N, self._K))
        parts = tuple(X[..., sl] for sl in self._cols)
        return parts[:4] + (parts[4][..., 0],)

    @property
    def theta_D_physical(self) -> float | None:
        """ε of the physically consistent θ_D (P ⪰ ε 1₄ for every adapted body), None if off."""
        return self._physical_eps if self._physical_offsets.size else None

    def failure_hint(self, x: np.ndarray) -> str:
        """What may have made a run fail: :meth:`_margin_hint`, and, in the sampled loop with
        the two-step rule and models not applied, the integrator that keeps them stable."""
        hint = self._margin_hint(x)
        if self.loop.t is not None and self.integrator == "ab2" and self.N > 1:
            hint += (". In the sampled loop, update()'s two-step rule (integrator 'ab2') can make a model not applied "
                     "diverge where its D̂ nears singular; integrator = \"rk4\" (in a config; Controller.integrator) "
                     "keeps every model's V_(i) non-increasing (Lemma 4.1), at four evaluations a tick "
                     "(docs/performance.md#the-sampled-loops-integrator)")
        return hint

    def _margin_hint(self, x: np.ndarray) -> str:
        """With physically consistent θ_D: the models whose link parameters had reached the
        margin ε (λ_min(P̂_b) ≤ 100 ε) in the last recorded state. There D̂_(i) may be nearly
        singular, and the predictor (4.1) inverts it: the set {P ⪰ ε 1₄} bounds D̂ away from
        singular only through ε (docs/physical.md#margin)."""
        if not self._physical_offsets.size:
            return ""
        eps, b = self._physical_eps, self._physical_offsets.size // self.N
        theta_D = self.unpack(np.asarray(x, dtype=float))[2]
        lam = lambda_min(theta_D[..., : 10 * b], b).min(axis=-1)
        low = [i for i in range(self.N) if lam[i] <= 100 * eps]
        if not low:
            return ""
        urdf = float(lambda_min(self.par.theta_D[: 10 * b], b).min())
        starts = float(lambda_min(self.unpack(self._x0)[2][..., : 10 * b], b).min())
        which = ", ".join(f"model {i + 1} (λ_min(P̂) = {lam[i]:.2g})" for i in low)
        hint = 0.3 * min(urdf, starts)  # the shipped Panda file's margin is 22% of it; 34% ran a noisy Kinova (docs)
        example = f", e.g. {hint:.2g}, 30% of the smaller," if hint > eps else ""
        return (f". The physically consistent θ_D of {which} had reached the margin ε = {eps:g} (the projection "
                "keeps λ_min(P̂) ≥ ε/2), where D̂ may be "
                "nearly singular for the predictor (4.1): a larger margin ([bounds.theta_D] physical = ε, or "
                f"theta_D_physical=ε) below the plant's λ_min(P) (the URDF's is {urdf:.2g}) and the models' starts "
                f"({starts:.2g}){example} keeps D̂ away from singular (docs/physical.md#margin)")

    def project_state(self, x: np.ndarray) -> None:
        """Every model's adapted bodies onto {P ⪰ ε 1₄} (:func:`mmac.physical.project_bodies`):
        the projection in the metric of Γ_D⁻¹ (docs/physical.md); nothing if the option is off."""
        if self._physical_offsets.size:
            project_bodies(x, self._physical_offsets, self._physical_eps)

    def _certify(self, par: Parametrization, certify) -> None:
        """Refuse a θ_D box that fails Assumption 3.1 (:func:`~mmac.certificate.certify_inertia_box`,
        cached per parametrization and box), unless ``certify`` is False."""
        if not isinstance(certify, (bool, np.bool_)):
            raise ConfigurationError(f"certify: expected True or False, got {certify!r}")
        if certify and self.theta_D_bounds is not None:
            cert = certify_inertia_box(par, *self.theta_D_bounds)
            if not cert.passed:
                fmt = lambda a: "[" + ", ".join(f"{x:.4g}" for x in a) + "]"
                raise ConfigurationError(
                    f"theta_D_bounds fail Assumption 3.1 ({cert.verdict}): the smallest λ_min(D̂(q, θ_D)) found is "
                    f"{cert.min_eigenvalue:.4g} ≤ {cert.margin:g}, at q = {fmt(cert.q_worst)} and θ_D = "
                    f"{fmt(cert.theta_D_worst)}" + (f" (a lower bound; {cert.attained_min:.4g} at an actual box point)"
                                                    if cert.conservative else "")
                    + ": D̂ may turn singular under projection. Narrow the box (mmac check-bounds reports on it), keep "
                    "the estimates physically consistent instead (theta_D_physical=True; in a config [bounds.theta_D] "
                    "physical = true, docs/physical.md), or build the controller anyway (certify=False; in a config "
                    "[controller] certify = false)")


    def _physical_setting(self, value, par):
        """(ε, the adapted bodies) of ``theta_D_physical`` (``(EPS, ())`` when off), checked."""
        if value is False or value is None:
            return EPS, ()
        eps = EPS if value is True else check_scalar(value, "theta_D_physical (ε of P ⪰ ε·1)", positive=True)
        if par.theta_D_bodies is None:
            raise ConfigurationError("theta_D_physical: θ_D must be link parameters, not combinations: build the "
                                     "parametrization with mmac.parametrize(robot, D=\"links\") (docs/physical.md)")
        if self.theta_D_bounds is not None:
            raise ConfigurationError("theta_D_physical replaces the box on θ_D: give theta_D_bounds=None")
        if not par.theta_D_bodies:
            raise ConfigurationError("theta_D_physical: no body is adapted (every link is declared known)")
        return eps, par.theta_D_bodies

    @staticmethod
    def _physical_gain(G, bodies: int, i: int) -> np.ndarray:
        """Γ_D of model i as blockdiag(γ_b Q⁻¹) over its bodies (:func:`mmac.physical.link_gain`)."""
        return link_gain(G, bodies, f"model {i + 1} Gamma_D (theta_D_physical)")

    def state_entry(self, k: int):
        model, col = divmod(int(k), self._K)
        name = ("s_hat", "theta", "theta_D", "theta_C", "J")[next(i for i, sl in enumerate(self._cols) if sl.start <= col < sl.stop)]
        return name, model

    # ---- the equations ------------------------------------------------------------
    def evaluate(self, t, q, dq, x, *, clip=False, out=None, u_applied=None, weights=None):
        """(u, ẋ) of all N models at (t, q, q̇, x): the step's Pinocchio calls
        (:meth:`~mmac.workspace.Workspace.fill`, shared by every model), then one compiled
        call (:func:`~mmac.control.step.adaptive_step`) for the equations (4.13), (4.1),
        (4.9)–(4.11), (4.16). ``u`` is the rule's combination of the candidates (u_(σ) for
        the switching (4.17)), or ``u_applied`` if given (the predictors (4.1) are driven by
        the torque actually applied); ``weights`` (N,) overrides the rule's. s̃_(i) and D̂_(i)
        are kept for :meth:`record` and :meth:`inverted_matrices`."""
        qd, dqd, ddqd = self._desired(t)
        ws = self.workspace
        basis = self._coriolis_basis
        if basis:
            ws.fill(q, dq)
            W_Cm = _E3
        else:  # v first, for W_C(q, q̇, v); then each model's W_C(q, q̇, ŝ_(i)) (3.10)
            reference_velocity(q, dq, qd, dqd, ddqd, self.Lambda, self._v_row)
            ws.fill(q, dq, self._v_row)
            W_Cm = ws.coriolis_rows(q, dq, x.reshape(self.N, self._K)[:, : self.nv])
        u, dx = (np.empty(self.nv), np.empty(x.size)) if out is None else out
        x_lo, x_hi = (self.state_lower, self.state_upper) if clip else (_E1, _E1)
        if clip and self._physical_offsets.size:  # RK stages: onto the consistent set, then (in the step) the box
            project_bodies(x, self._physical_offsets, self._physical_eps)
        saturated = adaptive_step(
            q, dq, qd, dqd, ddqd, self._bindings[basis].constants, x, W_Cm, self.rule.weights if weights is None else weights,
            _E1 if u_applied is None else fast_vector(u_applied, self.nv, "u_applied"),
            _E1 if self.torque_limit is None else self.torque_limit, 0, x_lo, x_hi, u, dx, self._s_tilde,
        )
        if saturated >= 0:
            self.saturated = bool(saturated)
        return u, dx

    def rhs(self, t, q, dq, x, sigma=None, u_applied=None):
        """(u, ẋ, s̃) at (t, q, q̇, x), checked, with model σ applied (None: the rule's
        weights), or the torque ``u_applied``: :meth:`evaluate` for a caller outside the loops."""
        q, dq = fast_vector(q, self.nv, "q"), fast_vector(dq, self.nv, "dq")
        x = fast_vector(x, self.state_size, "x (controller state)")
        self.require_trajectory()
        weights = None
        if sigma is not None:
            sigma = check_scalar(sigma, "sigma (applied model)", nonnegative=True, integer=True)
            if sigma >= self.N:
                raise ConfigurationError(f"sigma (applied model): expected 0 … {self.N - 1}, got {sigma}")
            weights = np.zeros(self.N)
            weights[sigma] = 1.0
        u, dx = self.evaluate(float(t), q, dq, x, u_applied=u_applied, weights=weights)
        return u, dx, self._s_tilde.copy()

    def decide(self, tick: int, t: float, x: np.ndarray) -> None:
        """The rule's decision at a control tick from the costs J_(i) in x (the switching (4.17))."""
        self.rule.decide(tick, t, x[self._J])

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
        self._s_tilde[...] = 0.0

    # ---- what a run records ---------------------------------------------------------
    @property
    def signal_specs(self):
        n, N, par = self.nv, self.N, self.par
        return (
            Signal("J", (N,), "$J_{(i)}$", kind="cost", per_model=True),
            Signal("theta", (N, par.m), r"$\hat\theta_{(i)}$", kind="estimate", per_model=True),
            Signal("theta_D", (N, par.m_D), r"$\hat\theta_{D(i)}$", kind="estimate", per_model=True),
            Signal("theta_C", (N, par.m_C), r"$\hat\theta_{C(i)}$", kind="estimate", per_model=True),
            Signal("s_hat", (N, n), r"$\hat s_{(i)}$", kind="state", per_model=True),
            Signal("s_tilde", (N, n), r"$\tilde s_{(i)}$", kind="state", per_model=True),
            Signal("V", (N,), "$V_{(i)}$", kind="lyapunov", per_model=True),
        )

    @property
    def prediction_errors(self) -> np.ndarray:
        """s̃_(i) = s − ŝ_(i) (N, nv) of the last evaluation: a read-only view, overwritten
        by the next evaluation (copy what must outlive it)."""
        view = self._s_tilde.view()
        view.flags.writeable = False
        return view

    def record(self) -> tuple:
        return (self._s_tilde.copy(),)

    def truth(self, plant) -> tuple | None:
        """(θ*, θ_D*, θ_C*) of the plant (its link parameters in this parametrization, and
        with friction columns its URDF's friction, :meth:`~mmac.Parametrization.urdf_friction`),
        or None with the reason in :meth:`notes` if the plant lies outside it."""
        try:
            return self.par.thetas_of(plant.dynamic_parameters(), self.par.urdf_friction(plant))
        except (ParametrizationError, MmacError):
            return None

    def notes(self, plant) -> dict:
        try:
            self.par.thetas_of(plant.dynamic_parameters(), self.par.urdf_friction(plant))
        except (ParametrizationError, MmacError) as exc:
            return {"V_note": f"V not evaluated: {exc}"}
        return {}

    def signal_values(self, t, q, dq, X, records, plant) -> dict:
        T = len(t)
        s_hat, theta, theta_D, theta_C, J = self.unpack(X.reshape(T, self._x0.size))
        s_tilde = np.array([r[0] for r in records], dtype=float).reshape(T, self.N, self.nv)
        return {"J": J.copy(), "theta": theta.copy(), "theta_D": theta_D.copy(), "theta_C": theta_C.copy(),
                "s_hat": s_hat.copy(), "s_tilde": s_tilde, "V": self.lyapunov(plant, q, s_tilde, theta, theta_D, theta_C)}

    def lyapunov(self, plant, q, s_tilde, theta, theta_D, theta_C) -> np.ndarray:
        """V_(i) of (3.22)/(4.18) at every instant, (T, N): ½(s̃ᵀ D s̃ + θ̃_Dᵀ Γ_D⁻¹ θ̃_D +
        θ̃_Cᵀ Γ_C⁻¹ θ̃_C + θ̃ᵀ Γ⁻¹ θ̃), with the plant's D(q) and true parameters (NaN if the
        plant lies outside the parametrization)."""
        truth = self.truth(plant)
        if truth is None:
            return np.full(s_tilde.shape[:2], np.nan)
        par = self.par
        Gi = np.linalg.inv(self.Gamma) if par.m else self.Gamma
        GDi = np.linalg.inv(self.Gamma_D) if par.m_D else self.Gamma_D
        GCi = np.linalg.inv(self.Gamma_C) if par.m_C else self.Gamma_C
        th, thD, thC = truth
        D = plant.mass_matrices(q.reshape(len(q), self.nv))
        dt_, dD, dC = theta - th, theta_D - thD, theta_C - thC

        def quad(M, x):
            return np.einsum("tni,nij,tnj->tn", x, M, x)

        return 0.5 * (np.einsum("tni,tij,tnj->tn", s_tilde, D, s_tilde) + quad(GDi, dD) + quad(GCi, dC) + quad(Gi, dt_))

    # ---- inspection -----------------------------------------------------------------
    @property
    def state(self) -> ControllerState:
        """A snapshot of the evolving state (copies)."""
        loop = self.loop
        s_hat, theta, theta_D, theta_C, J = (a.copy() for a in self.unpack(loop.x))
        return ControllerState(
            t=loop.t, tick=loop.tick, sigma=self.rule.active, theta=theta, theta_D=theta_D, theta_C=theta_C,
            s_hat=s_hat, s_tilde=self._s_tilde.copy(), J=J, u=None if loop.u is None else loop.u.copy(),
            switches=list(self.rule.log),
        )

    @property
    def sigma(self) -> int:
        """The applied model σ (0-based): cheap, for a loop that reads it every tick."""
        return self.rule.active

    def estimates(self, model: int | None = None):
        """(θ, θ_D, θ_C) of a model (default: the applied one) at the last tick, as
        read-only views of the state: cheap, for a loop that reads them every tick (copy
        what must outlive the next tick)."""
        i = self.rule.active if model is None else int(model)
        if not 0 <= i < self.N:
            raise ConfigurationError(f"model: expected 0 … {self.N - 1}, got {model}")
        row = self.loop.x[i * self._K : (i + 1) * self._K]
        out = tuple(row[sl] for sl in self._cols[1:4])
        for a in out:
            a.flags.writeable = False
        return out

    @property
    def switching_stopped(self) -> bool:
        return self.rule.stopped


__all__ = ["AdaptiveController", "AdaptiveModel", "ControllerState"]
