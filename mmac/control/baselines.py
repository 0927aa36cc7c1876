"""What the baseline controllers share (computed torque, PD + gravity, Slotine–Li, composite).

- :class:`RegressorCalls`: the few Pinocchio calls each law makes, ``Y_π⁰(q, w, a)`` of
  the arm without gravity (``Y_π⁰ π = D(q) a + C(q, w) w``) and ``W_g(q)`` (``W_g π = φ``),
  each into its own Pinocchio data (the arrays Pinocchio returns live there);
- :func:`theta_blocks`: a link-parameter regressor mapped onto a block of θ, θ_D or θ_C
  through the parametrization's :class:`~mmac.parametrization.BlockMap` (``Y = W[:, cols] H``),
  compiled, with the known remainder ``W π_fixed``;
- :func:`gain_option`, :func:`estimates_of`: how their [controller] options and
  [[models]] tables become gains and estimates (docs/config.md).

The laws and their derivations: docs/baselines.md.
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
from numba import njit

from ..config_values import number
from ..errors import ConfigurationError, check_matrix
from ..parametrization import Parametrization

_E2 = np.zeros((0, 0))


class RegressorCalls:
    """Pinocchio's joint-torque regressor of one arm, as the baseline laws call it.

    ``zero_gravity(q, w, a, k)`` is ``Y_π⁰(q, w, a)`` (nv, p) of the arm without gravity,
    into the k-th of ``count`` Pinocchio data (two calls whose results are both needed
    use two); ``gravity(q)`` is ``W_g(q) = Y_π(q, 0, 0)``. The returned arrays are
    Pinocchio's and are overwritten by the next call on the same data. (q, w, a: float
    arrays of shape (nv,), already checked: hot path.)
    """

    def __init__(self, par: Parametrization, count: int = 2):
        robot = par.robot
        self.robot, self.nv, self.p = robot, robot.nv, 10 * robot.nv
        self.model = robot.model
        self.data = robot.model.createData()
        self.model0 = robot.model.copy()
        self.model0.gravity = pin.Motion.Zero()
        self.data0 = [self.model0.createData() for _ in range(count)]
        self.plain_q = robot.model.nq == robot.nv  # Pinocchio's q is q itself (no continuous joints)
        self.zero = np.zeros(robot.nv)

    def configuration(self, q):
        return q if self.plain_q else self.robot.configuration(q)

    def zero_gravity(self, qp, w, a, k: int = 0) -> np.ndarray:
        """Y_π⁰(q, w, a) at Pinocchio's configuration qp (:meth:`configuration`)."""
        W = pin.computeJointTorqueRegressor(self.model0, self.data0[k], qp, w, a)
        return W if W.ndim == 2 else W.reshape(self.nv, self.p)  # nv = 1: Pinocchio returns a 1-D row

    def gravity(self, qp) -> np.ndarray:
        """W_g(q) at Pinocchio's configuration qp."""
        W = pin.computeJointTorqueRegressor(self.model, self.data, qp, self.zero, self.zero)
        return W if W.ndim == 2 else W.reshape(self.nv, self.p)


def block_layout(par: Parametrization, name: str):
    """(cols, H, pi_fixed) of the parametrization's block ``name`` as the compiled maps
    take them: ``H`` empty (0, 0) for a plain column selection."""
    b = par.blocks[name]
    H = _E2 if b.H is None else np.ascontiguousarray(b.H, dtype=float)
    return np.ascontiguousarray(b.cols, dtype=np.intp), H, np.ascontiguousarray(b.pi_fixed, dtype=float)


@njit(cache=True, error_model="numpy", inline="always")
def gather(W, cols, H, out, off, scale):
    """out[:, off : off + m_b] = scale · W[:, cols] H (H empty: the identity): the block
    regressor ``BlockMap.regressor`` of a link-parameter regressor W (nv, p)."""
    n = W.shape[0]
    if H.shape[0] == 0:
        for j in range(n):
            for k in range(cols.shape[0]):
                out[j, off + k] = scale * W[j, cols[k]]
    else:
        for j in range(n):
            for k in range(H.shape[1]):
                acc = 0.0
                for r in range(cols.shape[0]):
                    acc += W[j, cols[r]] * H[r, k]
                out[j, off + k] = scale * acc


@njit(cache=True, error_model="numpy")
def theta_blocks(W, cols, H, pf, theta):
    """(Y_b θ_b + W π_fixed) (nv,) for one block b of the parametrization: the torque its
    estimate θ_b gives from the link-parameter regressor W (nv, p) (e.g. D̂(q) a of (3.14)
    from W = W_D(q, a), with θ_D)."""
    n = W.shape[0]
    Y = np.empty((n, theta.shape[0]))
    gather(W, cols, H, Y, 0, 1.0)
    out = np.zeros(n)
    for j in range(n):
        acc = 0.0
        for k in range(theta.shape[0]):
            acc += Y[j, k] * theta[k]
        for c in range(pf.shape[0]):
            acc += W[j, c] * pf[c]
        out[j] = acc
    return out


_D_DIAG = re.compile(r"^\s*(.+?)\s*\*\s*diag\(\s*D\(\s*q0\s*\)\s*\)\s*$")


def gain_option(spec, key: str, default) -> np.ndarray:
    """The [controller] option ``key`` as an nv × nv gain: a number k (k I), a list (the
    diagonal), a matrix (a list of rows) or ``"k*diag(D(q0))"`` (as the [gains] table's
    joint-space gains, docs/config.md#values); ``default`` (a number or a matrix) when absent."""
    options, n = spec.options, spec.par.nv
    where = options.where(key)
    if not options.has(key):
        return check_matrix(default, (n, n), where)
    value = options.get(key)
    if isinstance(value, str):
        m = _D_DIAG.match(value)
        if not m:
            raise ConfigurationError(f"{where}: expected a number, a list (diagonal), a matrix, or \"<k>*diag(D(q0))\", "
                                     f"got {value!r}")
        return number(m.group(1), where) * np.diag(np.diag(spec.robot.mass_matrix(spec.q0)))
    if isinstance(value, list):
        value = [[number(x, where) for x in row] if isinstance(row, list) else number(row, where) for row in value]
    else:
        value = number(value, where)
    return check_matrix(value, (n, n), where)


def estimates_of(spec, kind: str, *, required: bool):
    """The first [[models]] table of a one-model kind (its estimates and gains), or None
    without one (``required``: then an error). More than one table is refused: the law
    has one set of estimates."""
    if len(spec.models) > 1:
        raise ConfigurationError(f"kind {kind!r} has one set of estimates: expected at most one [[models]] table, "
                                 f"got {len(spec.models)}")
    if not spec.models:
        if required:
            raise ConfigurationError(f"kind {kind!r} needs one [[models]] table (its initial estimate θ and gain Γ)")
        return None
    return spec.models[0]


def refuse_boxes(spec, kind: str, allowed=()) -> None:
    """A ConfigurationError for a [bounds] box the kind does not use (it would be ignored)."""
    for name, b in spec.boxes.items():
        if b is not None and name not in allowed:
            raise ConfigurationError(f"bounds.{name}: kind {kind!r} does not use a box on {name}"
                                     + (f" (only on {', '.join(allowed)})" if allowed else ""))


__all__ = ["RegressorCalls", "block_layout", "estimates_of", "gain_option", "gather", "refuse_boxes", "theta_blocks"]
