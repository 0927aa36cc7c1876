"""How N models' candidate controls make the applied torque: selection rules.

A rule decides at the control instants, from the models' costs J_(i) (4.16), the
weights w (N,) of the applied torque u = Σ_i w_i u_(i) (:func:`mmac.control.step.apply`).
The compiled step takes the weights as they are, so a rule that mixes the models
instead of picking one is a new rule here, with no change to the step.

- :class:`Switching`: the thesis's rule (4.17), σ = argmin_k J_(k), with a dwell time and
  the ε0 stop of the proof of Theorem 4.1; its weights are one-hot at σ.
- :class:`SoftMin`: a mixing rule, w_i ∝ exp(−J_(i) / (τ min_k J_(k))), for comparison.

Conventions where the thesis is silent (docs/conventions.md#conventions): the applied
model starts as model 1 (index 0); the first switch is allowed at t = T_min and dwell
is counted in integer control ticks, round(T_min / dt); a switch needs a strictly
smaller J and ties go to the lowest index; once every J_(i) ≤ ε0 switching stops for
good (ε0 = 0, the default, never stops it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import ConfigurationError, check_scalar


@dataclass(frozen=True)
class Switch:
    """One switch of the applied model at control tick ``tick`` (time ``t``)."""

    t: float
    tick: int
    from_model: int
    to_model: int
    J: tuple[float, ...]

    def as_dict(self) -> dict:
        return {"t": self.t, "tick": self.tick, "from_model": self.from_model, "to_model": self.to_model, "J": list(self.J)}


class SelectionRule:
    """Base class of the rules: the weights of the models' candidate controls.

    A rule has ``weights`` (N,), read by the compiled step at every evaluation, and
    ``active``, the model reported as σ (the one of largest weight). :meth:`decide` is
    called at every control instant with the costs J (N,); :meth:`reset` at the start
    of a run. ``log`` is the list of the rule's decisions (dicts), saved with a result.
    """

    N: int = 0
    weights: np.ndarray
    active: int = 0

    def reset(self, N: int) -> None:
        """Back to the start of a run with N models."""
        self.N = N
        self.weights = np.zeros(N)
        self.weights[0] = 1.0
        self.active = 0
        self.log: list = []

    def decide(self, tick: int, t: float, J: np.ndarray) -> None:
        """Update ``weights`` and ``active`` at control tick ``tick`` (time t) from J (N,)."""
        raise NotImplementedError

    def bind(self, dt: float) -> None:
        """Called once by the controller with its control period dt (ticks from times)."""

    @property
    def stopped(self) -> bool:
        """Whether the rule has stopped deciding for good."""
        return False

    def decisions(self) -> list[dict]:
        """:attr:`log` as plain dicts (a :class:`Switch` as :meth:`Switch.as_dict`): what a
        controller's ``log`` gives and a result saves."""
        return [s.as_dict() if isinstance(s, Switch) else dict(s) for s in self.log]


@njit(cache=True, error_model="numpy")
def least_cost(J, sigma):
    """The choice of (4.17) from the costs J (N,): the model of least J (the first of
    equal ones) if its J is strictly below J_(σ), else σ; σ if any J is NaN. (Compiled:
    the numpy form, argmin and two scalar reads, costs about 0.6 µs a tick.)"""
    best, J_best = 0, J[0]
    for i in range(J.shape[0]):
        if math.isnan(J[i]):
            return sigma
        if J[i] < J_best:
            best, J_best = i, J[i]
    return best if J_best < J[sigma] else sigma


class Switching(SelectionRule):
    """The switching rule (4.17): u = u_(σ), σ = argmin_k J_(k)(t), decided at the control
    instants at least ``T_min`` after the last switch (or t = 0), and never again once
    every J_(i) ≤ ``eps0`` (proof of Theorem 4.1).

    Args:
        T_min: dwell time between switches, s (rounded to whole ticks of dt).
        eps0: switching stops for good once every J_(i) ≤ eps0 (0: never).
    """

    def __init__(self, T_min: float = 0.0, eps0: float = 0.0):
        self.T_min = check_scalar(T_min, "T_min (dwell time)", nonnegative=True)
        self.eps0 = check_scalar(eps0, "eps0", nonnegative=True)
        self.dwell_ticks = 0

    def bind(self, dt: float) -> None:
        dwell = self.T_min / dt
        if not dwell < 2**62:
            raise ConfigurationError(f"T_min: expected at most 2^62 control periods, got T_min / dt = {dwell:.3g}")
        self.dwell_ticks = round(dwell)

    def reset(self, N: int) -> None:
        super().reset(N)
        self._last_switch = 0
        self._stopped = False

    @property
    def stopped(self) -> bool:
        return self._stopped

    def decide(self, tick: int, t: float, J: np.ndarray) -> None:
        if self._stopped or self.N == 1:
            return
        if self.eps0 > 0 and np.all(J <= self.eps0):
            self._stopped = True
            return
        if tick - self._last_switch < self.dwell_ticks:
            return
        sigma = self.active
        best = least_cost(J, sigma)
        if best != sigma:
            self.log.append(Switch(t, tick, sigma, best, tuple(float(j) for j in J)))
            self.weights[sigma], self.weights[best] = 0.0, 1.0
            self.active = best
            self._last_switch = tick


class SoftMin(SelectionRule):
    """A mixing rule: u = Σ_i w_i u_(i) with w_i ∝ exp(−(J_(i) − J_min) / (τ J_min)), J_min =
    min_k J_(k), decided at every control instant (uniform weights while every J is 0).
    ``temperature`` τ > 0: small τ approaches the switching rule without dwell, large τ
    the average of the models. Not a rule of the thesis: a place to compare one with it.
    """

    def __init__(self, temperature: float = 0.1):
        self.temperature = check_scalar(temperature, "temperature", positive=True)

    def decide(self, tick: int, t: float, J: np.ndarray) -> None:
        if np.any(np.isnan(J)):
            return
        J_min = float(J.min())
        if J_min > 0:
            w = np.exp(-(J - J_min) / (self.temperature * J_min))
        else:
            w = (J == J_min).astype(float)
        self.weights[:] = w / w.sum()
        self.active = int(np.argmax(self.weights))


__all__ = ["SelectionRule", "SoftMin", "Switch", "Switching", "least_cost"]
