"""The divergence guard of the simulation loops: every control tick is checked, and a
run that diverges stops with :class:`~mmac.errors.Diverged` naming the time, the signal
and the model (:data:`LIMITS`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .control.base import Controller

__all__ = ["LIMITS", "Guard"]


#: Divergence limits (SI units): beyond them a run stops with :class:`~mmac.errors.Diverged`.
#: ``dq``: joint speed; ``ddq``: plant acceleration; ``state``: any controller state
#: entry; ``cond``: condition number of any model's D̂_(i).
LIMITS = {"dq": 1e4, "ddq": 1e7, "state": 1e12, "cond": 1e12}


class Guard:
    """Runtime checks at every control tick; a failure names the time, the signal and
    the model (see :data:`LIMITS`)."""

    def __init__(self, controller: Controller, fail):
        self.c = controller
        self.fail = fail
        self._limits = np.array([LIMITS["dq"] ** 2, LIMITS["ddq"] ** 2, LIMITS["state"] ** 2, LIMITS["cond"]])
        self._none = np.zeros(0)

    def check(self, t, q, dq, u, x, ddq=None):
        """Raise :class:`Diverged` (through ``fail``) if a signal is non-finite or beyond
        :data:`LIMITS`, or a matrix the controller inverts (D̂_(i)) is near singular. Cheap
        when all is well (:func:`_all_well`); otherwise the checks below name the fault."""
        label, A = self.c.inverted_matrices()
        if _all_well(q, dq, u, self._none if ddq is None else ddq, x, A, self._limits):
            return
        sq = float(q.dot(q) + u.dot(u))
        v2 = float(dq.dot(dq))
        a2 = 0.0 if ddq is None else float(ddq.dot(ddq))
        if not (sq < np.inf and v2 <= LIMITS["dq"] ** 2 and a2 <= LIMITS["ddq"] ** 2):
            self._name_plant_fault(t, q, dq, u, ddq)
        if x.size and not float(x.dot(x)) <= LIMITS["state"] ** 2:
            self._name_state_fault(t, x)
        if A.shape[0]:
            lam = _eigvalsh(A)  # ascending
            if lam[:, 0].min() > 0 and (lam[:, -1] / lam[:, 0]).max() <= LIMITS["cond"]:
                return  # every matrix positive definite and well conditioned (the usual case)
            lam = np.abs(lam)
            cond = lam.max(axis=1) / lam.min(axis=1) if np.all(lam > 0) else np.full(len(lam), np.inf)
            if not np.all(cond <= LIMITS["cond"]):
                worst = int(np.argmax(np.where(np.isfinite(cond), cond, np.inf)))
                self.fail(f"{label} of model {worst + 1} is (near) singular: condition number {cond[worst]:.3g} > "
                          f"{LIMITS['cond']:g} (θ_D without a certified projection box?)", signal="D_hat", model=worst, t=t)

    def _name_plant_fault(self, t, q, dq, u, ddq):
        """The plant or the torque is at fault: named with the model that was applied."""
        sigma = self.c.active_model
        model = sigma if sigma >= 0 else None
        applied = self.c.applied_phrase()

        def fail(msg, signal):
            self.fail(msg + applied, signal=signal, model=model, t=t)

        for name, val in (("q", q), ("dq", dq), ("u", u), ("ddq", ddq)):
            if val is not None and not np.all(np.isfinite(val)):
                fail(f"non-finite {name} = {val}", name)
        if np.abs(dq).max() > LIMITS["dq"]:
            fail(f"joint speed |dq| = {np.abs(dq).max():.3g} rad/s exceeds {LIMITS['dq']:g}", "dq")
        if ddq is not None and np.abs(ddq).max() > LIMITS["ddq"]:
            fail(f"implausible plant acceleration |ddq| = {np.abs(ddq).max():.3g} rad/s² (limit {LIMITS['ddq']:g})", "ddq")
        fail(f"torque or joint state overflow (q = {q}, u = {u})", "u")

    def _name_state_fault(self, t, x):
        bad = ~np.isfinite(x) | (np.abs(x) > LIMITS["state"])
        k = int(np.flatnonzero(bad)[0]) if bad.any() else int(np.argmax(np.abs(x)))
        name, model = self.c.state_entry(k)
        which = "" if model is None else f" of model {model + 1}"
        self.fail(f"controller state {name}{which} is {x[k]:.3g} (non-finite or beyond {LIMITS['state']:g})",
                  signal=name, model=model, t=t)


@njit(cache=True, error_model="numpy")
def _all_well(q, dq, u, ddq, x, D_hat, limits):
    """Whether every check of :meth:`Guard.check` certainly passes: q, u finite, |q̇|²,
    |q̈|², |x|² within ``limits`` [dq², ddq², state², cond] and every D̂_(i) positive
    definite with a condition number within cond (a bound: False sends the tick to the
    exact checks, which name the fault if there is one)."""
    sq = q @ q + u @ u
    if not (sq < np.inf and dq @ dq <= limits[0] and (ddq.shape[0] == 0 or ddq @ ddq <= limits[1])):
        return False
    if x.shape[0] > 0 and not x @ x <= limits[2]:
        return False
    n = D_hat.shape[1]
    L, y = np.empty((n, n)), np.empty(n)
    for i in range(D_hat.shape[0]):
        # certainly positive definite with cond ≤ limit: the Cholesky factor L of D̂
        # exists, and λmax / λmin ≤ ‖D̂‖_F ‖D̂⁻¹‖_F ≤ ‖D̂‖_F ‖L⁻¹‖_F² (else the exact
        # test with eigenvalues decides); a non-finite D̂ fails here too
        A = D_hat[i]
        fro = 0.0
        for j in range(n):
            for k in range(j + 1):
                acc = A[j, k]
                for m in range(k):
                    acc -= L[j, m] * L[k, m]
                if j == k:
                    if not acc > 0.0:
                        return False
                    L[j, j] = np.sqrt(acc)
                else:
                    L[j, k] = acc / L[k, k]
            for k in range(n):
                fro += A[j, k] * A[j, k]
        inv = 0.0
        for k in range(n):  # column k of L⁻¹: L y = e_k
            for j in range(n):
                acc = 1.0 if j == k else 0.0
                for m in range(j):
                    acc -= L[j, m] * y[m]
                y[j] = acc / L[j, j]
                inv += y[j] * y[j]
        if not np.sqrt(fro) * inv <= limits[3]:
            return False
    return True


try:  # numpy's symmetric eigenvalue kernel without the Python wrapper
    from numpy.linalg._umath_linalg import eigvalsh_lo as _eigvalsh_lo

    def _eigvalsh(A):
        with np.errstate(invalid="ignore"):
            return _eigvalsh_lo(A)
except ImportError:  # pragma: no cover - other numpy versions
    def _eigvalsh(A):
        return np.linalg.eigvalsh(A) if np.isfinite(A).all() else np.full(A.shape[:-1], np.nan)
