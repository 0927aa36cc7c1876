"""Desired trajectories: ``trajectory(t) -> (q_d, q̇_d, q̈_d)``, each of shape (nv,).

Any callable with that signature works; :func:`as_trajectory` checks its output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigurationError, ShapeError, check_vector


@dataclass(frozen=True)
class SetPoint:
    """A constant q_d (thesis Case I: q_d = [π, π/2])."""

    q_d: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "q_d", np.atleast_1d(np.asarray(self.q_d, dtype=float)))

    def __call__(self, t: float):
        z = np.zeros_like(self.q_d)
        return self.q_d.copy(), z, z.copy()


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
        off = np.atleast_1d(np.asarray(self.offset, dtype=float))
        for name in ("amplitude", "omega", "phase"):
            val = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), off.shape).copy()
            object.__setattr__(self, name, val)
        object.__setattr__(self, "offset", off)

    def __call__(self, t: float):
        arg = self.omega * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return (
            self.offset + self.amplitude * s,
            self.amplitude * self.omega * c,
            -self.amplitude * self.omega**2 * s,
        )


@dataclass(frozen=True)
class MinimumJerk:
    """Smooth point-to-point motion from ``q_start`` to ``q_goal`` over ``duration``
    (quintic with zero velocity and acceleration at both ends), held afterwards."""

    q_start: np.ndarray
    q_goal: np.ndarray
    duration: float
    t0: float = 0.0

    def __post_init__(self):
        a = np.atleast_1d(np.asarray(self.q_start, dtype=float))
        b = np.atleast_1d(np.asarray(self.q_goal, dtype=float))
        if a.shape != b.shape:
            raise ShapeError(f"q_start {a.shape} and q_goal {b.shape} differ in shape")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ConfigurationError(f"duration must be positive, got {self.duration}")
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


class _Checked:
    """A user callable whose output is checked once per call (shape, finiteness)."""

    def __init__(self, f, nv: int):
        self.f = f
        self.nv = nv

    def __call__(self, t: float):
        try:
            out = self.f(t)
            qd, dqd, ddqd = out
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"trajectory(t) must return (q_d, dq_d, ddq_d): {exc}") from exc
        return (
            check_vector(qd, self.nv, f"trajectory q_d at t={t:g}"),
            check_vector(dqd, self.nv, f"trajectory dq_d at t={t:g}"),
            check_vector(ddqd, self.nv, f"trajectory ddq_d at t={t:g}"),
        )


def as_trajectory(trajectory, nv: int):
    """Validate ``trajectory`` for an arm with ``nv`` joints (its value at t = 0)."""
    if isinstance(trajectory, (SetPoint, Sinusoid, MinimumJerk)):
        for name, val in zip(("q_d", "dq_d", "ddq_d"), trajectory(0.0)):
            if val.shape != (nv,):
                raise ShapeError(f"trajectory {name}: expected shape ({nv},), got {val.shape}")
        return trajectory
    if not callable(trajectory):
        raise ConfigurationError(f"trajectory must be callable t -> (q_d, dq_d, ddq_d), got {trajectory!r}")
    checked = _Checked(trajectory, nv)
    checked(0.0)
    return checked
