"""Desired trajectories: ``trajectory(t) -> (q_d, q̇_d, q̈_d)``, each of shape (nv,).

Any callable with that signature works; :func:`as_trajectory` checks its output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import (
    ConfigurationError,
    MmacError,
    ShapeError,
    check_scalar,
    check_vector,
)


def _joint_vector(x, name: str) -> np.ndarray:
    """A finite 1-D float array (any length: the arm is not known yet)."""
    got = f"{type(x).__name__} {x!r}"
    if x is None or isinstance(x, (str, bytes)):
        raise ShapeError(f"{name}: expected a vector of joint values, got {got}")
    try:
        a = np.atleast_1d(np.asarray(x, dtype=float))
    except (TypeError, ValueError, OverflowError) as exc:
        raise ShapeError(f"{name}: expected a vector of joint values, got {got}") from exc
    if a.ndim != 1:
        raise ShapeError(f"{name}: expected a vector of joint values, got shape {a.shape}")
    return check_vector(a, a.size, name)


@dataclass(frozen=True)
class SetPoint:
    """A constant q_d (thesis Case I: q_d = [π, π/2])."""

    q_d: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "q_d", _joint_vector(self.q_d, "SetPoint q_d"))
        q, z = self.q_d.copy(), np.zeros_like(self.q_d)
        q.flags.writeable = z.flags.writeable = False
        object.__setattr__(self, "_out", (q, z, z))  # read-only, made once: the call is in the hot path

    def __call__(self, t: float):
        return self._out


@dataclass(frozen=True)
class Sinusoid:
    """q_d(t) = offset + amplitude · sin(ω t + phase), per joint.

    Thesis Case II is ``Sinusoid([π/3, π/6], [1, 1], 1.0, [0, π/2])``:
    q_d = [π/3 + sin t, π/6 + cos t].
    """

    offset: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray = 0.0

    def __post_init__(self):
        off = _joint_vector(self.offset, "Sinusoid offset")
        for name in ("amplitude", "omega", "phase"):
            val = _joint_vector(getattr(self, name), f"Sinusoid {name}")
            if val.size == 1:
                val = np.full(off.shape, val[0])
            elif val.shape != off.shape:
                raise ShapeError(f"Sinusoid {name}: expected a scalar or shape {off.shape} (as offset), got shape {val.shape}")
            object.__setattr__(self, name, val)
        object.__setattr__(self, "offset", off)
        # the rows of _sinusoid's P, made once (the call is in the hot path), with the
        # derivative gains a ω and −a ω²
        rows = (self.offset, self.amplitude, self.omega, self.phase, self.amplitude * self.omega, -self.amplitude * self.omega**2)
        object.__setattr__(self, "_P", np.array(rows))

    def __call__(self, t: float):
        out = np.empty((3, self._P.shape[1]))  # new arrays at every call
        _sinusoid(float(t), self._P, out)
        return out[0], out[1], out[2]


@njit(cache=True, error_model="numpy")
def _sinusoid(t, P, out):
    """:class:`Sinusoid` at t, into the rows of ``out`` (3, nv): q_d = offset + a sin(ω t + φ),
    q̇_d = a ω cos(ω t + φ), q̈_d = −a ω² sin(ω t + φ), from the rows [offset, a, ω, φ,
    a ω, −a ω²] of P. Compiled: numpy's eight operations on (nv,) arrays cost about
    2.5 µs a call, this about 1.1 µs (the same operations in the same order; into a
    given array, as a returned one costs about 0.3 µs)."""
    for j in range(P.shape[1]):
        arg = P[2, j] * t + P[3, j]
        s = np.sin(arg)
        out[0, j] = P[0, j] + P[1, j] * s
        out[1, j] = P[4, j] * np.cos(arg)
        out[2, j] = P[5, j] * s


@dataclass(frozen=True)
class MinimumJerk:
    """Smooth point-to-point motion from ``q_start`` to ``q_goal`` over ``duration``
    (quintic with zero velocity and acceleration at both ends), held afterwards."""

    q_start: np.ndarray
    q_goal: np.ndarray
    duration: float
    t0: float = 0.0

    def __post_init__(self):
        a = _joint_vector(self.q_start, "MinimumJerk q_start")
        b = _joint_vector(self.q_goal, "MinimumJerk q_goal")
        if a.shape != b.shape:
            raise ShapeError(f"MinimumJerk q_goal: expected shape {a.shape} (as q_start), got shape {b.shape}")
        object.__setattr__(self, "duration", check_scalar(self.duration, "MinimumJerk duration", positive=True))
        object.__setattr__(self, "t0", check_scalar(self.t0, "MinimumJerk t0"))
        object.__setattr__(self, "q_start", a)
        object.__setattr__(self, "q_goal", b)

    def __call__(self, t: float):
        T = self.duration
        tau = min(max((t - self.t0) / T, 0.0), 1.0)
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
        d = self.q_goal - self.q_start
        return self.q_start + s * d, ds * d, dds * d


def _label(f) -> str:
    """How a trajectory is named in messages: its class or function name."""
    name = getattr(f, "__qualname__", None) or type(f).__name__
    return f"trajectory {name}"


class _Checked:
    """A user callable whose output is checked once per call (shape, finiteness)."""

    def __init__(self, f, nv: int):
        self.f = f
        self.nv = nv
        self.label = _label(f)

    def __call__(self, t: float):
        try:
            out = self.f(t)
        except MmacError:
            raise
        except Exception as exc:  # a user function's own failure, named with its time
            raise ConfigurationError(f"{self.label}({t:g}) raised {type(exc).__name__}: {exc}") from exc
        if not isinstance(out, (tuple, list)) or len(out) != 3:
            got = f"a {len(out)}-tuple" if isinstance(out, (tuple, list)) else f"{type(out).__name__}"
            raise ConfigurationError(f"{self.label}({t:g}): expected a tuple (q_d, dq_d, ddq_d), got {got}")
        qd, dqd, ddqd = out
        return (
            check_vector(qd, self.nv, f"{self.label} q_d at t={t:g}"),
            check_vector(dqd, self.nv, f"{self.label} dq_d at t={t:g}"),
            check_vector(ddqd, self.nv, f"{self.label} ddq_d at t={t:g}"),
        )


def as_trajectory(trajectory, nv: int):
    """Validate ``trajectory`` for an arm with ``nv`` joints (once, by its value at t = 0).

    The built-in trajectories are returned as they are (their parameters are checked
    when they are made); any other callable is wrapped to check every value it returns.
    """
    if isinstance(trajectory, (SetPoint, Sinusoid, MinimumJerk)):
        label = _label(trajectory)
        for name, val in zip(("q_d", "dq_d", "ddq_d"), trajectory(0.0)):
            check_vector(val, nv, f"{label} {name} at t=0 (for an arm with nv={nv})")
        return trajectory
    if isinstance(trajectory, _Checked) and trajectory.nv == nv:
        return trajectory
    if not callable(trajectory):
        raise ConfigurationError(f"trajectory: expected a callable t -> (q_d, dq_d, ddq_d), got {type(trajectory).__name__} {trajectory!r}")
    checked = _Checked(trajectory, nv)
    checked(0.0)
    return checked
