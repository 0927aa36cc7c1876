"""Link-parameter regressors from ``pin.computeJointTorqueRegressor`` (docs/conventions.md#polarization).

Pinocchio gives ``Y_π(q, w, a)`` with ``Y_π π = D(q) a + C(q, w) w + φ(q)``, where π
stacks every body's 10 dynamic parameters. Everything mmac needs is linear in π
and built from it, for any arm:

- gravity:  ``W_g(q) = Y_π(q, 0, 0)``                         (φ = W_g π)
- inertia:  ``W_D(q, a) = Y_π⁰(q, 0, a)``                      (D a = W_D π)
- Coriolis: ``W_C(q, w, b) = ¼ [Y_π⁰(q, w + b, 0) − Y_π⁰(q, w − b, 0)]``
  (C b = W_C π: the Christoffel ``C(q, w) b`` is symmetric bilinear in (w, b), so
  polarization of ``h(w) = C(q, w) w`` is exact)

with ``Y_π⁰`` the regressor of the same model under zero gravity. ``W_D(q, ·)`` and
``W_C(q, q̇, ·)`` are linear in their last argument, so one step evaluates them once
on the unit vectors (:func:`bases`) and every model's regressor is a contraction
of those bases (see :class:`~mmac.step_regressors.StepRegressors`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit

from .errors import fast_vector
from .robot import Robot


@njit(cache=True, error_model="numpy")
def polarized(plus: np.ndarray, minus: np.ndarray, out: np.ndarray) -> None:
    """Polarization (module doc): ``out[i] = W_C(q, q̇, b_i) = ¼ [Y⁰(q, q̇ + b_i, 0) −
    Y⁰(q, q̇ − b_i, 0)]`` from the two raw regressors ``plus[i]``, ``minus[i]`` (k, nv, p).
    (Compiled: the controllers' hot path calls it inside its own compiled step. It
    returns nothing: a returned array costs about 0.3 µs when called from Python.)"""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            for c in range(out.shape[2]):
                out[i, j, c] = 0.25 * (plus[i, j, c] - minus[i, j, c])


@njit(cache=True, error_model="numpy")
def _velocities(dq, D, V):
    """The polarization's velocities into V (r, nv): ``V[i] = q̇ + D[i]`` for the rows of
    D, then ``q̇ − D[i]`` for the rest (compiled: numpy's broadcast add cost 0.7 µs)."""
    k = D.shape[0]
    for r in range(V.shape[0]):
        for j in range(dq.shape[0]):
            V[r, j] = dq[j] + D[r, j] if r < k else dq[j] - D[r - k, j]


@njit(cache=True, error_model="numpy")
def _batch_state(qp, dq, Qc, Vc):
    """The batched call's inputs (:func:`copies`): every copy's configuration ``Qc[c] = q``,
    and the velocities ``Vc`` (2 nv, nv) of the polarization copies, q̇ + e_k then q̇ − e_k
    (one compiled call: numpy's row assignment and :func:`_velocities` cost 0.8 µs apart)."""
    for c in range(Qc.shape[0]):
        for j in range(qp.shape[0]):
            Qc[c, j] = qp[j]
    n = dq.shape[0]
    for r in range(Vc.shape[0]):  # the arithmetic of _velocities(dq, I, Vc), to the bit (+ 0.0 included)
        for j in range(n):
            Vc[r, j] = dq[j] + (1.0 if j == r else 0.0) if r < n else dq[j] - (1.0 if j == r - n else 0.0)


@njit(cache=True, error_model="numpy")
def _unbatch(Wb, W_D, plus, minus):
    """The diagonal blocks of the batched regressor (:func:`copies`: 3 nv copies of the
    arm, at (0, e_k), (q̇ + e_k, 0), (q̇ − e_k, 0)) into W_D, plus and minus (nv, nv, p)."""
    n, p = W_D.shape[1], W_D.shape[2]
    for c in range(3 * n):
        out = W_D[c] if c < n else (plus[c - n] if c < 2 * n else minus[c - 2 * n])
        for j in range(n):
            for k in range(p):
                out[j, k] = Wb[c * n + j, c * p + k]


#: Arms with at most this many joints evaluate a step's 3 nv zero-gravity regressors in
#: one Pinocchio call on a model of 3 nv independent copies of the arm (:func:`copies`):
#: for them the per-call overhead exceeds the work. Measured (docs/performance.md):
#: 2 joints 5.5 → 2.5 µs, 3 joints 11 → 8.6 µs, 4 joints 20 → 25 µs.
BATCH_MAX_NV = 3


def copies(model: pin.Model, count: int) -> pin.Model:
    """A model of ``count`` independent copies of ``model``'s kinematic tree, each on the
    universe, without gravity. Its joint-torque regressor is block diagonal, block c
    that of copy c at its own (q, v, a): one call evaluates ``count`` regressors."""
    big = pin.Model()
    big.gravity = pin.Motion.Zero()
    for c in range(count):
        ids = {0: 0}
        for j in range(1, model.njoints):
            ids[j] = big.addJoint(ids[model.parents[j]], model.joints[j], model.jointPlacements[j], f"copy{c}/{model.names[j]}")
            big.appendBodyToJoint(ids[j], model.inertias[j], pin.SE3.Identity())
    return big


@dataclass(frozen=True)
class LinkBases:
    """Link-parameter regressor bases at one (q, q̇).

    W_D: (nv, nv, p), ``W_D[k] = W_D(q, e_k)``  so ``D(q) a = Σ_k a_k W_D[k] π``.
    W_C: (nv, nv, p), ``W_C[k] = W_C(q, q̇, e_k)`` so ``C(q, q̇) b = Σ_k b_k W_C[k] π``.
    W_g: (nv, p), ``φ(q) = W_g π``.
    """

    W_D: np.ndarray
    W_C: np.ndarray
    W_g: np.ndarray


class LinkRegressor:
    """Evaluates the link-parameter regressors of one robot (scratch data inside)."""

    def __init__(self, robot: Robot, *, WDC: np.ndarray | None = None, Wg: np.ndarray | None = None):
        """``WDC`` (2 nv, nv, p), ``Wg`` (nv, p): optional buffers (views) for :meth:`evaluate`."""
        self.robot = robot
        self.nv = robot.nv
        self.p = 10 * robot.nv
        self._model = robot.model
        self._data = robot.model.createData()
        self._model0 = robot.model.copy()
        self._model0.gravity = pin.Motion.Zero()
        self._data0 = self._model0.createData()
        self._zero = np.zeros(self.nv)
        self._eye = np.eye(self.nv)
        # evaluate()'s reused buffers; q is passed to Pinocchio as it is when nq = nv
        self._WDC = np.empty((2 * self.nv, self.nv, self.p)) if WDC is None else WDC
        self._Wg = np.empty((self.nv, self.p)) if Wg is None else Wg
        self._identity_config = robot.model.nq == robot.nv
        self._pairs: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}  # raw (plus, minus) regressors
        self._tables: dict[tuple, tuple] = {}  # the call tables of fill() and coriolis()
        self._basis_table = None  # that of fill() with the Coriolis basis
        self._batch = self._batched() if self.nv <= BATCH_MAX_NV else None

    def _batched(self):
        """fill()'s batched form (:data:`BATCH_MAX_NV`): the copies model, its data and the
        (q, v, a) buffers of its 3 nv copies, with a = e_k preset; None if the copies do
        not reproduce the separate calls exactly at a sample state."""
        n, nq = self.nv, self._model.nq
        try:
            big = copies(self._model0, 3 * n)
        except (RuntimeError, ValueError):  # pragma: no cover - a joint type Pinocchio cannot copy this way
            return None
        Q, V, A = np.zeros(3 * n * nq), np.zeros(3 * n * n), np.zeros(3 * n * n)
        A[: n * n] = self._eye.ravel()
        batch = (big, big.createData(), Q, V, A, Q.reshape(3 * n, nq), V.reshape(3 * n, n)[n:]) + self.pairs(n)
        rng = np.random.default_rng(0)
        q, dq = self.robot.random_configuration(rng), rng.standard_normal(n)
        self._batch = None
        self.fill(q, dq)
        separate = (self._WDC[:n].copy(),) + tuple(b.copy() for b in self.pairs(n))
        self._batch = batch
        self.fill(q, dq)
        return batch if all(np.array_equal(a, b) for a, b in zip(separate, (self._WDC[:n],) + self.pairs(n))) else None

    def pairs(self, k: int, use: str = "step") -> tuple[np.ndarray, np.ndarray]:
        """The reused buffers (k, nv, p) of the raw regressors Y⁰(q, q̇ ± b_i, 0) of a
        polarization of k rows (:func:`polarized`): those of :meth:`fill` (``use="step"``)
        and of :meth:`coriolis` (``"models"``) are apart, as a step needs both."""
        buf = self._pairs.get((k, use))
        if buf is None:
            buf = self._pairs[k, use] = (np.empty((k, self.nv, self.p)), np.empty((k, self.nv, self.p)))
        return buf

    def _table(self, k: int, use: str) -> tuple[np.ndarray, list, tuple]:
        """The Pinocchio calls of :meth:`fill` (``use="step"``) or :meth:`coriolis`
        (``"models"``) for a polarization of k rows, made once: (V, calls, pairs), each
        call ``(out, model, data, v, a)`` for ``out[...] = Y(q, v, a)``; the v of the
        polarization are the rows of V (2 k, nv), q̇ + b_i then q̇ − b_i, filled in place;
        pairs: the raw regressors the calls fill (:meth:`pairs`).
        (A table of views: indexing the buffers at every call cost about 4 µs a step on
        the Panda.)"""
        table = self._tables.get((k, use))
        if table is None:
            m0, d0, zero = self._model0, self._data0, self._zero
            plus, minus = self.pairs(k, use)
            V = np.empty((2 * k, self.nv))
            calls = [(plus[i], m0, d0, V[i], zero) for i in range(k)] + [(minus[i], m0, d0, V[k + i], zero) for i in range(k)]
            if use == "step":  # gravity and the inertia basis first
                calls = [(self._Wg, self._model, self._data, zero, zero)] + [
                    (self._WDC[j], m0, d0, zero, self._eye[j]) for j in range(self.nv)
                ] + calls
            table = self._tables[k, use] = (V, calls, (plus, minus))
        return table

    def _Y0(self, qp, w, a) -> np.ndarray:
        # reshape: for nv = 1 Pinocchio returns the 1×p regressor as a 1-D array
        return pin.computeJointTorqueRegressor(self._model0, self._data0, qp, w, a).copy().reshape(self.nv, self.p)

    def evaluate(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """The per-step regressor work at (q, q̇), into reused buffers: ``(WDC, W_g)``.
        (q, q̇: float arrays of shape (nv,), already checked: this is the hot path.)

        ``WDC`` (2 nv, nv, p) stacks the inertia basis ``WDC[k] = W_D(q, e_k)`` and the
        Coriolis basis ``WDC[nv + k] = W_C(q, q̇, e_k)`` (polarization, module doc);
        ``W_g`` (nv, p) is the gravity regressor. That is 3 nv + 1 Pinocchio calls (2 for
        nv ≤ :data:`BATCH_MAX_NV`, :meth:`fill`).
        The arrays are overwritten by the next call: copy what must outlive it.
        """
        plus, minus = self.fill(q, dq)
        polarized(plus, minus, self._WDC[self.nv :])
        return self._WDC, self._Wg

    def fill(self, q, dq, B: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The Pinocchio calls of a step, nothing else: the inertia basis into
        ``WDC[:nv]``, W_g into its buffer, and the raw regressors of the polarization of
        the rows of B (N, nv) (``None``: the unit vectors, i.e. the Coriolis basis) into
        :meth:`pairs`, returned; :func:`polarized` of them is W_C(q, q̇, B[i]).
        nv + 1 + 2 N calls."""
        qp = q if self._identity_config else self.robot.configuration(q)
        reg = pin.computeJointTorqueRegressor
        if B is None and self._batch is not None:  # one call for the 3 nv regressors (BATCH_MAX_NV)
            self._Wg[...] = reg(self._model, self._data, qp, self._zero, self._zero)
            big, bd, Q, V, A, Qc, Vc, plus, minus = self._batch
            _batch_state(qp, dq, Qc, Vc)
            _unbatch(reg(big, bd, Q, V, A), self._WDC, plus, minus)
            return plus, minus
        if B is None:  # the Coriolis basis (its table kept at hand: the lookups cost 0.3 µs)
            table = self._basis_table
            if table is None:
                table = self._basis_table = self._table(self.nv, "step")
            _velocities(dq, self._eye, table[0])
            return self._calls(qp, table)
        return self._run(qp, dq, B, "step")

    def coriolis(self, q, dq, B: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out[i] = W_C(q, q̇, B[i])`` (polarization, module doc) for the rows of B (N, nv),
        into ``out`` (N, nv, p): 2 N Pinocchio calls."""
        qp = q if self._identity_config else self.robot.configuration(q)
        polarized(*self._run(qp, dq, B, "models"), out)
        return out

    def _run(self, qp, dq, B, use: str) -> tuple[np.ndarray, np.ndarray]:
        """The calls of :meth:`_table` at (q, q̇) for the rows of B; returns the raw
        polarization pair."""
        table = self._table(B.shape[0], use)
        _velocities(dq, B, table[0])
        return self._calls(qp, table)

    @staticmethod
    def _calls(qp, table) -> tuple[np.ndarray, np.ndarray]:
        """The Pinocchio calls of a :meth:`_table` at q (its velocities set); its pairs."""
        reg = pin.computeJointTorqueRegressor
        for out, model, data, v, a in table[1]:
            out[...] = reg(model, data, qp, v, a)
        return table[2]

    def _checked(self, q, dq):
        return fast_vector(q, self.nv, "q"), fast_vector(dq, self.nv, "dq")

    def gravity(self, q) -> np.ndarray:
        """W_g(q), (nv, p)."""
        qp = self.robot.configuration(q)
        return pin.computeJointTorqueRegressor(self._model, self._data, qp, self._zero, self._zero).copy().reshape(self.nv, self.p)

    def inertia_basis(self, q) -> np.ndarray:
        """W_D[k] = W_D(q, e_k), (nv, nv, p)."""
        qp = self.robot.configuration(q)
        return np.stack([self._Y0(qp, self._zero, self._eye[k]) for k in range(self.nv)])

    def coriolis_basis(self, q, dq) -> np.ndarray:
        """W_C[k] = W_C(q, q̇, e_k) by polarization, (nv, nv, p)."""
        return self.evaluate(*self._checked(q, dq))[0][self.nv :].copy()

    def bases(self, q, dq) -> LinkBases:
        """All three bases at (q, q̇): the per-step regressor work shared by every model."""
        W, Wg = self.evaluate(*self._checked(q, dq))
        return LinkBases(W[: self.nv].copy(), W[self.nv :].copy(), Wg.copy())

    # π-level regressors of the four blocks, for sampling and tests
    def inertial(self, q, dq, v, dv) -> np.ndarray:
        """Inertial block of (3.3): ``W(q, q̇, v, v̇) π = D v̇ + C(q, q̇) v``, (nv, p)."""
        return np.tensordot(dv, self.inertia_basis(q), 1) + np.tensordot(v, self.coriolis_basis(q, dq), 1)

    def D(self, q, a) -> np.ndarray:
        """``W_D(q, a) π = D(q) a``, (nv, p)."""
        qp = self.robot.configuration(q)
        return self._Y0(qp, self._zero, np.asarray(a, float))

    def C(self, q, dq, b) -> np.ndarray:
        """``W_C(q, q̇, b) π = C(q, q̇) b``, (nv, p) (:meth:`coriolis` of the one row b)."""
        dq, b = np.asarray(dq, float), np.asarray(b, float)
        return self.coriolis(np.asarray(q, float), dq, b[None], np.empty((1, self.nv, self.p)))[0]


#: The four regressor blocks of a parametrization, with the arguments of their
#: π-level regressor: Y = [inertial | gravity] for (3.3), D for (3.13), C for (3.10).
BLOCKS = ("inertial", "gravity", "D", "C")


def sample_block(reg: LinkRegressor, block: str, rng: np.random.Generator, count: int) -> np.ndarray:
    """Stack ``count`` π-level regressors of ``block`` at random states, ((count nv), p).

    q is uniform over the joint ranges; velocities and accelerations are standard normal.
    """
    rows = []
    robot = reg.robot
    n = reg.nv
    for _ in range(count):
        q = robot.random_configuration(rng)
        if block == "inertial":
            rows.append(reg.inertial(q, rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)))
        elif block == "gravity":
            rows.append(reg.gravity(q))
        elif block == "D":
            rows.append(reg.D(q, rng.standard_normal(n)))
        elif block == "C":
            rows.append(reg.C(q, rng.standard_normal(n), rng.standard_normal(n)))
        else:  # pragma: no cover - internal
            raise KeyError(block)
    return np.vstack(rows)
