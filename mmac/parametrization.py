"""Parameter vectors θ, θ_D, θ_C and their regressors Y, Y_D, Y_C, for any arm.

    D(q) v̇ + C(q, q̇) v + φ(q) = Y(q, q̇, v, v̇) θ*          (3.3)
    C(q, q̇) b                 = Y_C(q, q̇, b) θ_C*          (3.10)
    D(q) a                    = Y_D(q, a) θ_D*              (3.13)

Each block is linear in the link parameters π (see :mod:`mmac.regressors`). A
parametrization fixes, per block, a parameter vector ``θ_block = A π[free]`` and the
regressor ``Y_block(x) = W_block(x) N A⁺`` that satisfies ``Y_block θ_block =
W_block π`` exactly, where ``N`` selects the free link parameters. Link parameters
declared *known* stay at their URDF value and are folded in exactly as a known
remainder ``W_block(x) π_fixed`` (``y0``, ``D0``, ``C0``); parameters declared *zero*
are structurally zero.

As in the thesis (3.46), θ = [θ_inertial; θ_gravity]: the inertial block (D v̇ + C v)
and the gravity block (φ) carry separate parameters, each through its own map
from π (docs/conventions.md#block-maps: one map over both blocks would give a different, minimum-norm Y).

By default every block's θ is a set of identifiable (base) combinations of the free
link parameters, found by a rank-revealing (column-pivoted) QR of sampled
regressors; a user may instead declare named linear combinations per block, which
are validated: a declaration under which the identity fails is an error.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import scipy.linalg

from .combinations import (
    Combinations,
    base_combinations,
    declared_combinations,
    expand_names,
    link_columns,
    payload_columns,
)
from .errors import (
    ConfigurationError,
    ParametrizationError,
    check_scalar,
    check_vector,
    fast_vector,
)
from .friction_columns import FrictionColumns, friction_columns
from .regressors import BLOCKS, LinkBases, LinkRegressor, sample_block
from .robot import Robot
from .step_regressors import StepRegressors, known_part, stacked_index, stacked_map, stacked_regressor
from .workspace import Workspace


@dataclass(frozen=True)
class BlockMap:
    """One regressor block: ``θ = beta π`` and ``Y(x) = W(x) G``, known remainder ``W(x) pi_fixed``.

    names: (m,) names of the parameters.
    beta: (m, p) map from link parameters π to θ.
    G: (p, m) map from link-parameter regressor columns to θ-regressor columns.
    pi_fixed: (p,) the known part of π (zero if nothing is declared known).
    theta: (m,) true values for the loaded URDF.
    cols, H: the same regressor from fewer columns, ``W(x) G = W(x)[:, cols] H``
    (``H = None``: the identity). The block's regressor has rank m, so m link-parameter
    columns of it carry all of it (except the D block of ``parametrize(D="links")``: all
    ten columns of each adapted body, a rank-deficient selection). For base parameters (``G = S A⁺``, S selecting the
    free columns, ``W S = (W S)[:, idx] A`` with ``A[:, idx] = I``) these are the
    independent columns themselves and H is the identity: ``W G = (W S)[:, idx] A A⁺ =
    (W S)[:, idx]``. Every evaluation (:meth:`regressor`, the stacked gather, and the
    controllers' link-parameter form π = S_cols H θ) uses this form; G is kept as the
    map's definition.
    """

    names: tuple[str, ...]
    beta: np.ndarray
    G: np.ndarray
    pi_fixed: np.ndarray
    theta: np.ndarray
    cols: np.ndarray
    H: np.ndarray | None = None

    @property
    def m(self) -> int:
        return len(self.names)

    def regressor(self, W: np.ndarray) -> np.ndarray:
        """The block's regressor ``W G`` from link-parameter regressors W (..., p), as
        ``W[..., cols] H``: the one form every evaluation uses (hot path or not)."""
        Y = W[..., self.cols]
        return Y if self.H is None else Y @ self.H


class Parametrization:
    """θ, θ_D, θ_C of one robot and their regressors.

    Attributes:
        robot: the :class:`~mmac.robot.Robot`.
        blocks: the four :class:`BlockMap` (``inertial``, ``gravity``, ``D``, ``C``).
        theta, theta_D, theta_C: true parameter vectors for the loaded URDF.
        theta_names, theta_D_names, theta_C_names: their names.
        inertial, gravity: slices of θ for its inertial and gravity parts.
        friction, friction_slice: the adapted joint friction's columns of Y
            (:class:`~mmac.friction_columns.FrictionColumns`, None: none) and θ's slice of
            their coefficients [F_v; F_c], after the gravity part (docs/friction.md).
        free: names of the link parameters that are adapted (neither known nor zero).
    """

    def __init__(self, robot: Robot, blocks: Mapping[str, BlockMap], free: tuple[str, ...], free_map=None,
                 friction: FrictionColumns | None = None):
        self.robot = robot
        #: the adapted joint friction's columns of Y (mmac.friction_columns), None: none
        self.friction = friction
        self.blocks = dict(blocks)
        self.free = free
        #: the bodies (link indices) whose ten link parameters θ_D is, in order, when built
        #: with ``D="links"`` (docs/physical.md); None for combinations
        self.theta_D_bodies: tuple[int, ...] | None = None
        #: (10 nv, f): the free parameters ψ (named ``free``) enter the link parameters as
        #: π = π_fixed + free_map ψ (a column selection unless a payload is adapted)
        self.free_map = (np.eye(10 * robot.nv)[:, [robot.parameter_names.index(n) for n in free]]
                         if free_map is None else np.asarray(free_map, float))
        bi, bg = self.blocks["inertial"], self.blocks["gravity"]
        self.inertial = slice(0, bi.m)
        self.gravity = slice(bi.m, bi.m + bg.m)
        m_f = 0 if friction is None else friction.m
        #: θ's friction entries θ_f = [F_v; F_c] (docs/friction.md), after its gravity block
        self.friction_slice = slice(bi.m + bg.m, bi.m + bg.m + m_f)
        self.theta = np.concatenate([bi.theta, bg.theta, np.zeros(0) if friction is None else _urdf_friction(friction, robot)])
        self.theta_D = self.blocks["D"].theta.copy()
        self.theta_C = self.blocks["C"].theta.copy()
        self.theta_names = bi.names + bg.names + (() if friction is None else friction.names)
        self.theta_D_names = self.blocks["D"].names
        self.theta_C_names = self.blocks["C"].names
        self.has_known = any(np.any(b.pi_fixed != 0) for b in self.blocks.values())
        bd, bc = self.blocks["D"], self.blocks["C"]
        n = robot.nv
        zn, znn, zK = np.zeros(n), np.zeros((n, n)), np.zeros((n, 2 * n + 1))
        zn.flags.writeable = znn.flags.writeable = zK.flags.writeable = False  # shared by every step without a known part
        p = 10 * n
        S_size = 2 * n * n * p + 2 * n * p + 1  # the workspace's flat buffer (mmac.workspace)
        #: the columns of θ_all = [θ | θ_D | θ_C] in the link-parameter layout [π_in | π_g | π_D | π_C]
        #: (4 p), their map Hᵀ (empty: none) and the known link parameters π_fixed (4 p): what a
        #: controller's compiled step needs of the parametrization (mmac.control.step). θ's
        #: friction entries (after its gravity block) are the columns 4 p + code
        #: (FrictionColumns.codes), with the identity in Hᵀ; ``eps`` is their ε (1: none)
        cols = [self.blocks[k].cols + off for k, off in zip(BLOCKS, (0, p, 2 * p, 3 * p))]
        HT = stacked_map(self.blocks)
        if friction is not None:
            cols.insert(2, friction.codes + 4 * p)
            if HT.shape[0]:
                r = bi.cols.size + bg.cols.size
                HT = scipy.linalg.block_diag(HT[:r, :r], np.eye(m_f), HT[r:, r:])
        self.layout = SimpleNamespace(
            cols=np.concatenate(cols).astype(np.intp),
            HT=np.ascontiguousarray(HT),
            pi_fixed=np.concatenate([bi.pi_fixed, bg.pi_fixed, bd.pi_fixed, bc.pi_fixed]).astype(float),
            eps=1.0 if friction is None else friction.eps,
        )
        self._fast = SimpleNamespace(
            R_index=stacked_index(self.blocks, n, zero=S_size - 1), HT=stacked_map(self.blocks),
            pf_Y=np.concatenate([bi.pi_fixed, bg.pi_fixed]), pf_D=bd.pi_fixed, pf_C=bc.pi_fixed, zn=zn, znn=znn, zK=zK,
        )
        #: the workspace of this parametrization's own evaluations (step, Y, ...); each
        #: controller makes its own with :meth:`create_workspace`
        self.workspace = self.create_workspace()

    def with_friction(self, friction: str | None = "both", *, eps: float = 1e-3) -> Parametrization:
        """This parametrization with joint friction adapted too: θ gets the columns
        Y_f(q̇) of ``friction`` ("viscous": diag(q̇), "coulomb": diag(tanh(q̇/ε)), or
        "both") after its gravity block, and their coefficients θ_f = [F_v; F_c]
        (named ``F_v[joint]``, ``F_c[joint]``; true values from the URDF's ``<dynamics
        damping friction>``). Y_f is evaluated at the measured q̇: docs/friction.md. ε must
        be the plant's (mmac.Friction's ``eps``, default 1e-3) for its Coulomb term to lie
        in the model class. ``None``: without friction columns. Any friction columns this
        parametrization has are replaced."""
        new = Parametrization(self.robot, self.blocks, self.free, self.free_map, friction_columns(self.robot, friction, eps))
        new.theta_D_bodies = self.theta_D_bodies
        _verify(new, np.random.default_rng(1))
        return new

    def urdf_friction(self, robot: Robot):
        """The :class:`mmac.Friction` of ``robot``'s URDF ``<dynamics damping friction>`` at
        this parametrization's ε (what ``simulate(..., friction="urdf")`` applies), or None
        without friction columns: the truth θ_f* the controllers' V uses for a plant."""
        if self.friction is None:
            return None
        from .plant import Friction

        return Friction.from_urdf(robot, eps=self.friction.eps)

    def require_rigid(self, who: str) -> None:
        """Refuse friction columns in a law that does not take them (``who`` names it)."""
        if self.friction is not None:
            raise ConfigurationError(f"{who} does not take friction columns (θ's {', '.join(self.friction.names[:2])}, ...; "
                                     "docs/friction.md): build it on the parametrization without them, "
                                     "par.with_friction(None), or use AdaptiveController, SlotineLi, CompositeAdaptive or "
                                     "NominalController")

    def create_workspace(self) -> Workspace:
        """A new :class:`~mmac.workspace.Workspace` for this robot: the scratch of one
        evaluation, as Pinocchio's ``model.createData()``."""
        return Workspace(self.robot)

    @property
    def m(self) -> int:
        return self.theta.size

    @property
    def m_D(self) -> int:
        return self.theta_D.size

    @property
    def m_C(self) -> int:
        return self.theta_C.size

    @property
    def nv(self) -> int:
        return self.robot.nv

    # ---------------------------------------------------------- per-step work
    def step(self, q, dq, v, dv) -> StepRegressors:
        """Every regressor one control step needs, evaluated once for all models
        (independent arrays; also keeps the link-parameter bases for ``.D``, ``.C``)."""
        n = self.nv
        q, dq, v, dv = (fast_vector(a, n, name) for a, name in ((q, "q"), (dq, "dq"), (v, "v"), (dv, "dv")))
        st = self.step_fast(q, dq, v, dv)
        ws = self.workspace  # the buffers step_fast just filled
        st.bases = LinkBases(ws.W_D.copy(), ws.W_C.copy(), ws.Wcat[:, 10 * n :].copy())
        st.pi = self.robot_pi
        return st

    def step_fast(self, q, dq, v, dv) -> StepRegressors:
        """:meth:`step` without the link-parameter bases (and without checks).

        The step's Pinocchio calls (:meth:`LinkRegressor.evaluate`), one contraction
        W_in = Σ_k v̇_k W_D[k] + v_k W_C[k] (3.3), then one gather of the stacked regressor
        R (:class:`StepRegressors`) from W_in, W_g, W_D, W_C: the columns ``BlockMap.cols``,
        no product with G (and Hᵀ R for declared combinations).
        """
        n = self.nv
        f, ws = self._fast, self.workspace
        W, _ = ws.evaluate(q, dq)  # fills ws.S
        R = stacked_regressor(ws.S, W, W[n:], dv, v, f.R_index, f.HT)
        if self.friction is not None:  # θ_f's rows, after the gravity rows: Y_f(q̇) in the τ columns
            Yf = self.friction.regressor(dq)
            at = self.friction_slice.start
            rows = np.zeros((Yf.shape[1], R.shape[1]))
            rows[:, :: 2 * n + 1] = Yf.T
            R = np.vstack([R[:at], rows, R[at:]])
        if self.has_known:
            K = known_part(ws.S, W[:n], W[n:], f.pf_Y, f.pf_D, f.pf_C)
            y0, D0, C0 = K[:, 0], K[:, 1 : n + 1], K[:, n + 1 :]
        else:
            y0, D0, C0, K = f.zn, f.znn, f.znn, f.zK
        return StepRegressors(R, y0, D0, C0, self.m, self.m_D, K=K)

    @property
    def robot_pi(self) -> np.ndarray:
        if not hasattr(self, "_pi"):
            self._pi = self.robot.dynamic_parameters()
        return self._pi

    # ---------------------------------------------------------- single evaluations
    def _vectors(self, **named) -> list[np.ndarray]:
        """The arguments of a single evaluation, each checked as a finite (nv,) vector."""
        return [check_vector(x, self.nv, name) for name, x in named.items()]

    def Y(self, q, dq, v, dv) -> np.ndarray:
        """Y(q, q̇, v, v̇) of (3.3), (nv, m): ``Y θ* + y0 = D v̇ + C v + φ`` (+ the URDF's
        friction τ_f(q̇) with friction columns, docs/friction.md)."""
        q, dq, v, dv = self._vectors(q=q, dq=dq, v=v, dv=dv)
        blocks = [self.blocks["inertial"].regressor(self.workspace.regressor.inertial(q, dq, v, dv)),
                  self.blocks["gravity"].regressor(self.workspace.regressor.gravity(q))]
        if self.friction is not None:
            blocks.append(self.friction.regressor(dq))
        return np.hstack(blocks)

    def Y_D(self, q, a) -> np.ndarray:
        """Y_D(q, a) of (3.13), (nv, m_D): ``Y_D θ_D* + D0 a = D(q) a``."""
        q, a = self._vectors(q=q, a=a)
        return self.blocks["D"].regressor(self.workspace.regressor.D(q, a))

    def Y_C(self, q, dq, b) -> np.ndarray:
        """Y_C(q, q̇, b) of (3.10), (nv, m_C): ``Y_C θ_C* + C0 b = C(q, q̇) b``."""
        q, dq, b = self._vectors(q=q, dq=dq, b=b)
        return self.blocks["C"].regressor(self.workspace.regressor.C(q, dq, b))

    def known_torque(self, q, dq, v, dv) -> np.ndarray:
        """The known remainder y0 of (3.3) (zero unless parameters are declared known)."""
        q, dq, v, dv = self._vectors(q=q, dq=dq, v=v, dv=dv)
        return self.workspace.regressor.inertial(q, dq, v, dv) @ self.blocks["inertial"].pi_fixed + self.workspace.regressor.gravity(q) @ self.blocks["gravity"].pi_fixed

    def D_hat(self, q, theta_D) -> np.ndarray:
        """D̂(q, θ_D) of (3.14): the inertia matrix the estimate θ_D describes."""
        theta_D = check_vector(theta_D, self.m_D, "theta_D")
        (q,) = self._vectors(q=q)
        B = self.workspace.regressor.inertia_basis(q)
        bd = self.blocks["D"]
        return (bd.regressor(B) @ theta_D + B @ bd.pi_fixed).T

    def D_hat_terms(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(D0, [D_1 … D_mD]) with D̂(q, θ_D) = D0 + Σ_j θ_Dj D_j: shapes (nv, nv), (m_D, nv, nv)."""
        (q,) = self._vectors(q=q)
        B = self.workspace.regressor.inertia_basis(q)
        bd = self.blocks["D"]
        return (B @ bd.pi_fixed).T, np.transpose(bd.regressor(B), (2, 1, 0))

    # ---------------------------------------------------------- parameter maps
    def thetas_of(self, pi, friction=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(θ, θ_D, θ_C) of link parameters ``pi`` (e.g. a plant with a payload), and, with
        friction columns, of the joint friction ``friction`` (a :class:`mmac.Friction`;
        None: no friction, θ_f = 0).

        Raises :class:`ParametrizationError` if ``pi`` differs from the URDF in a
        parameter declared known or zero: such a plant is outside the model class.
        """
        pi = check_vector(pi, 10 * self.nv, "pi (link parameters)")
        Nf = self.free_map
        delta = pi - self.blocks["D"].pi_fixed
        diff = delta - Nf @ (np.linalg.pinv(Nf) @ delta)  # the part no free parameter ψ can take
        W = self._check_samples()
        if np.abs(W @ diff).max() > 1e-9 * max(1.0, np.abs(W @ pi).max()):
            k = int(np.argmax(np.abs(diff) * np.abs(W).max(axis=0)))
            raise ParametrizationError(
                f"link parameter {self.robot.parameter_names[k]} = {pi[k]:.6g} differs from its declared "
                f"known/zero value {self.blocks['D'].pi_fixed[k]:.6g}: the plant is outside this parametrization"
            )
        bi, bg = self.blocks["inertial"], self.blocks["gravity"]
        # θ = β (π − π_fixed): β = A N⁺ vanishes on π_fixed for a column selection N, not for a payload map
        theta_f = np.zeros(0) if self.friction is None else (
            np.zeros(self.friction.m) if friction is None else self.friction.truth(friction))
        return (
            np.concatenate([bi.beta @ delta, bg.beta @ delta, theta_f]),
            self.blocks["D"].beta @ delta,
            self.blocks["C"].beta @ delta,
        )

    def _check_samples(self) -> np.ndarray:
        """π-level regressors of all blocks at a few random states (for membership checks)."""
        if not hasattr(self, "_W_check"):
            rng = np.random.default_rng(1)
            self._W_check = np.vstack([sample_block(self.workspace.regressor, b, rng, 6) for b in BLOCKS])
        return self._W_check

    def describe(self) -> str:
        """A table of θ, θ_D and θ_C: each entry's index, figure symbol, block, true value,
        unit and name (with its link-parameter combination when the name is a label).

        It says why θ_D's (and θ_C's) order is not θ's: each is found from its own block,
        so the same combination can sit at another index; such coincidences are marked
        "≡ θ[k]". An inertial and a gravity entry that are multiples of one link-parameter
        combination (the thesis's θ3 = l1 m2 lc2 and θ5 = g m2 lc2) are one physical
        quantity estimated twice, and are marked so (see :func:`mmac.parameter_table.parameter_rows`)."""
        from .parameter_table import parameter_rows

        rows = parameter_rows(self)
        head = {
            "theta": (f"theta ({self.m}): θ = [θ inertial ({self.inertial.stop}); θ gravity ({self.gravity.stop - self.gravity.start})"
                      + ("" if self.friction is None else f"; θ friction ({self.friction.m}): F_v q̇ + F_c tanh(q̇/ε), "
                                                            f"ε = {self.friction.eps:g}, docs/friction.md")
                      + "] (3.46); the two blocks carry separate parameters, so a combination in both is estimated twice (marked)"),
            "theta_D": (f"theta_D ({self.m_D}): D(q) v̇ = Y_D(q, v̇) θ_D (3.13), found from D(q) alone, so its entries and "
                        "their order are its own, not θ's; \"≡ θ[k]\" marks an entry that is θ's entry k"),
            "theta_C": (f"theta_C ({self.m_C}): C(q, q̇) b = Y_C(q, q̇, b) θ_C (3.10), found from C alone, in its own "
                        "order; \"≡ θ[k]\" as above"),
        }
        lines = []
        for vector in ("theta", "theta_D", "theta_C"):
            lines.append(head[vector] + ":")
            table = [(f"[{r.index}]", r.symbol, r.block, f"{r.value: .6g}", r.unit,
                      r.name if r.name == r.combination or "." in r.name else f"{r.name} = {r.combination}", r.note)
                     for r in rows if r.vector == vector]
            cols = ("index", "symbol", "block", "value", "unit", "name", "")
            widths = [max(len(x[c]) for x in [cols, *table]) for c in range(5)]
            for x in [cols, *table]:
                lines.append("  " + "  ".join(f"{v:<{w}}" for v, w in zip(x[:5], widths)) + "  " + x[5]
                             + (f"   [{x[6]}]" if x[6] else ""))
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"Parametrization({self.robot.name!r}, m={self.m}, m_D={self.m_D}, m_C={self.m_C})"




def _urdf_friction(columns: FrictionColumns, robot: Robot) -> np.ndarray:
    """θ_f* of the URDF's ``<dynamics damping friction>`` (mmac.Friction.from_urdf)."""
    from .plant import Friction

    return columns.truth(Friction.from_urdf(robot, eps=columns.eps))


# ====================================================================== building
def parametrize(
    robot: Robot,
    *,
    known=(),
    zero=(),
    inertial: Combinations | None = None,
    gravity: Combinations | None = None,
    D: Combinations | str | None = None,
    C: Combinations | None = None,
    samples: int = 40,
    seed: int = 0,
    rtol: float = 1e-9,
    payload: tuple | None = None,
    friction: str | None = None,
    friction_eps: float = 1e-3,
) -> Parametrization:
    """Parameter vectors θ, θ_D, θ_C and regressors Y, Y_D, Y_C for ``robot``.

    Args:
        robot: a loaded :class:`~mmac.robot.Robot`.
        known: link parameters (``"link7.m"``) or whole links (``"link7"``) fixed at
            their URDF values and folded into known remainders; e.g. every link but a
            payload link, to adapt the payload only.
        zero: link parameters that are structurally zero (e.g. ``"link2.my"`` for a
            centre of mass on the link axis). The URDF must agree.
        inertial, gravity, D, C: optional declarations, per block, of named linear
            combinations of link parameters, ``{"theta1": {"link1.Izz": 1.0, ...}}``.
            A block left out gets identifiable base combinations computed numerically.
            ``D="links"``: θ_D is instead every link parameter of each adapted body, ten
            per body in Pinocchio's order, with no base reduction (Y_D is then rank
            deficient, which the gradient laws tolerate): what a projection onto
            physically consistent estimates needs (mmac.physical, docs/physical.md).
            Parameters declared zero are adapted there too (their truth is 0); a body must
            be wholly known or have no known parameter.
        samples: random states sampled per block for the rank-revealing decomposition.
        seed: seed of that sampling.
        rtol: relative rank tolerance on the column-normalized sample matrix.
        payload: ``(link, T)``: also adapt a payload's 10 inertial parameters ψ (named
            ``payload.m`` … ``payload.Izz``, Pinocchio's order, in the payload's own grasp
            frame), which add to that link's parameters as π_link += T ψ (T (10, 10):
            a rigid body's parameters in another frame are a fixed linear map of them,
            :func:`mmac.payload.transport_map`). The link itself must be declared known
            (its URDF part is then the known remainder); see
            :func:`mmac.payload.payload_parametrization`.
        friction, friction_eps: also adapt joint friction, "viscous", "coulomb" or "both"
            (:meth:`Parametrization.with_friction`, docs/friction.md), with ε of the
            Coulomb columns' tanh(q̇/ε).

    Raises:
        ParametrizationError: an unknown name, a "zero" parameter that the URDF sets,
            dependent declared combinations, or a declaration under which
            ``Y θ ≠ D v̇ + C v + φ`` (resp. D a, C b).
    """
    if not isinstance(robot, Robot):
        raise ConfigurationError(f"robot: expected a mmac Robot (mmac.load_robot(...)), got {type(robot).__name__}")
    samples = check_scalar(samples, "samples", positive=True, integer=True)
    seed = check_scalar(seed, "seed", nonnegative=True, integer=True)
    rtol = check_scalar(rtol, "rtol", positive=True)
    p = 10 * robot.nv
    names = robot.parameter_names
    pi = robot.dynamic_parameters()
    known_idx = expand_names(robot, known, "known")
    zero_idx = expand_names(robot, zero, "zero")
    both = set(known_idx) & set(zero_idx)
    if both:
        raise ParametrizationError(f"link parameter {names[min(both)]} is declared both known and zero")
    scale = max(1.0, np.abs(pi).max())
    for k in zero_idx:
        if abs(pi[k]) > 1e-9 * scale:
            raise ParametrizationError(
                f"link parameter {names[k]} is declared structurally zero but the URDF gives {pi[k]:.6g}"
            )
    free = [k for k in range(p) if k not in set(known_idx) | set(zero_idx)]
    pi_fixed = np.zeros(p)
    pi_fixed[known_idx] = pi[known_idx]
    N = np.eye(p)[:, free]
    free_names = [names[k] for k in free]
    support = np.asarray(free, dtype=np.intp)  # the link-parameter columns W N is made of
    if payload is not None:
        if any(c is not None for c in (inertial, gravity, D, C)):
            raise ParametrizationError("payload: declared combinations are not supported with an adapted payload "
                                       "(its blocks get base combinations of ψ)")

        N, free_names, support = payload_columns(robot, payload, N, free_names, set(known_idx))

    reg = LinkRegressor(robot)
    rng = np.random.default_rng(seed)
    declared = {"inertial": inertial, "gravity": gravity, "D": D, "C": C}
    blocks = {}
    links = isinstance(D, str)
    if links:
        if D != "links":
            raise ParametrizationError(f"D: expected combinations or \"links\", got {D!r}")
        D = None
    for block in BLOCKS:
        W = sample_block(reg, block, rng, samples)  # also for D="links": the C block's samples stay the same
        if block == "D" and links:
            cols, bodies = link_columns(robot, known_idx)  # every parameter of each adapted body, H = I
            sel = np.eye(p)[cols]
            names = tuple(robot.parameter_names[c] for c in cols)
            blocks[block] = BlockMap(names, sel, sel.T.copy(), pi_fixed, pi[cols].copy(), cols, None)
            continue
        Wn = W @ N
        combos = declared[block]
        if combos is None:
            A, bnames, idx = base_combinations(Wn, free_names, rtol)
        else:
            A, bnames = declared_combinations(robot, combos, free, block)
            if A.shape[0] and np.linalg.matrix_rank(A, tol=1e-12 * max(1.0, np.abs(A).max())) < A.shape[0]:
                raise ParametrizationError(f"{block}: the declared combinations are linearly dependent")
            A_pinv = np.linalg.pinv(A) if A.shape[0] else np.zeros((len(free), 0))
            resid = Wn - Wn @ A_pinv @ A
            ref = max(np.linalg.norm(Wn), 1e-300)
            if np.linalg.norm(resid) > 1e-9 * ref:
                worst = int(np.argmax(np.linalg.norm(resid, axis=0)))
                raise ParametrizationError(
                    f"{block}: the declared parameters {bnames} do not parametrize this block: "
                    f"Y·θ would differ from the robot's dynamics (relative residual "
                    f"{np.linalg.norm(resid) / ref:.3g}; the link parameter '{free_names[worst]}' is "
                    "not covered). Declare it known or zero, or add it to a combination."
                )
        A_pinv = np.linalg.pinv(A) if A.shape[0] else np.zeros((len(free_names), 0))
        G = N @ A_pinv
        beta = A @ np.linalg.pinv(N) if payload is not None else A @ N.T
        if payload is not None:  # W N = W[:, S] M, W[:, S] = W[:, S[idx]] B: W G = W[:, S[idx]] (B M A⁺)
            B, _, idx = base_combinations(W[:, support], [names[k] for k in support], rtol)
            H = B @ N[support] @ A_pinv
        elif combos is None:  # W N = W N[:, idx] A and A A⁺ = I: W G = W[:, free[idx]]
            H = None
        else:  # W N = W N[:, idx] B over the independent columns idx: W G = W[:, free[idx]] (B A⁺)
            B, _, idx = base_combinations(Wn, free_names, rtol)
            H = B @ A_pinv
        cols = support[idx]
        blocks[block] = BlockMap(tuple(bnames), beta, G, pi_fixed, beta @ (pi - pi_fixed), cols, H)

    par = Parametrization(robot, blocks, tuple(free_names), N if payload is not None else None,
                          friction_columns(robot, friction, friction_eps))
    if links:
        par.theta_D_bodies = bodies
    _verify(par, np.random.default_rng(seed + 1))
    return par


def _verify(par: Parametrization, rng: np.random.Generator, count: int = 4) -> None:
    """Check the identities (3.3), (3.10), (3.13) against the robot's own D, C, φ."""
    robot = par.robot
    n = robot.nv
    for _ in range(count):
        q = robot.random_configuration(rng)
        dq, v, dv, b = (rng.standard_normal(n) for _ in range(4))
        D, Cm, phi = robot.mass_matrix(q), robot.coriolis(q, dq), robot.gravity(q)
        st = par.step(q, dq, v, dv)
        torque = None if par.friction is None else par.urdf_friction(robot).torque(n)
        tau_f = 0.0 if torque is None else torque(dq)  # the plant's own τ_f (mmac.Friction), not Y_f
        checks = (
            ("Y θ + y0 = D v̇ + C v + φ (+ τ_f) (3.3)", st.Y @ par.theta + st.y0, D @ dv + Cm @ v + phi + tau_f),
            ("Y_D θ_D + D0 a = D a (3.13)", st.Y_D(dv) @ par.theta_D + st.D0 @ dv, D @ dv),
            ("Y_C θ_C + C0 b = C b (3.10)", st.Y_C(b) @ par.theta_C + st.C0 @ b, Cm @ b),
        )
        for label, lhs, rhs in checks:
            err = np.abs(lhs - rhs).max()
            if not err <= 1e-8 * max(1.0, np.abs(rhs).max()):
                raise ParametrizationError(f"identity {label} fails by {err:.3g} on {robot.name}")
