"""What the simulated plant adds to the rigid arm (2.3): events, friction, sensors.

The arm of (2.3) is fixed for a run unless the plant is given **events**: at a
control instant its parameters jump (the thesis's robot that grasps and carries
objects, Ch. 1 and Ch. 2.4):

- :class:`PlantEvent` ``(t, payload=Payload(...))``: a payload is picked up (its mass,
  centre of mass and inertia join a link; :meth:`~mmac.robot.Robot.with_payload`);
- ``PlantEvent(t, drop=True)``: every payload picked up by an earlier event is put
  down (the plant given to :func:`~mmac.simulate` itself is never dropped);
- ``PlantEvent(t, scale={"link2": 1.1, "link1.m": 0.9})`` or ``scale=1.2``: the arm's
  link parameters are multiplied (a whole link's 10, one named parameter, or all).

An event at time t acts at the control tick k = round(t / dt): the plant integrated
over [t_k, t_{k+1}) is the new one (:class:`PlantPhases`).

**Friction** (:class:`Friction`) adds a joint torque that opposes the motion,

    D(q) q̈ + C(q, q̇) q̇ + φ(q) + F_v q̇ + F_c tanh(q̇ / ε) = u,

viscous F_v and Coulomb F_c per joint, the Coulomb term smoothed by tanh with the
velocity scale ε (default 1e-3 rad/s or m/s; as ε → 0 it tends to F_c sign(q̇)). From
the URDF's ``<dynamics damping friction>`` (Pinocchio's ``model.damping`` and
``model.friction``) or given. **Sensors** (:class:`Sensor`): the controller sees q and
q̇ a whole number of ticks late and with seeded Gaussian noise; the plant integrates
the true state, which the result records.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import (
    ConfigurationError,
    MmacError,
    URDFError,
    check_scalar,
    check_vector,
    is_scalar,
    nearest,
    without_path,
)
from .robot import Robot

__all__ = ["Friction", "Noise", "Payload", "PlantEvent", "PlantPhases", "Sensor", "friction_of", "scaled"]


@dataclass(frozen=True)
class Payload:
    """A rigid payload: ``mass`` (kg), ``com`` its centre of mass in the joint frame of
    ``link`` (default: the last moving link), ``inertia`` its 3×3 tensor about the
    centre of mass (None: a point mass)."""

    mass: float
    com: tuple = (0.0, 0.0, 0.0)
    inertia: object = None
    link: str | None = None

    def on(self, robot: Robot) -> Robot:
        """``robot`` carrying this payload."""
        return robot.with_payload(self.mass, com=self.com, inertia=self.inertia, link=self.link)

    def describe(self, robot: Robot) -> dict:
        link = robot.link_names[-1] if self.link is None else self.link
        out = {"mass": float(self.mass), "com": [float(c) for c in np.asarray(self.com, dtype=float)], "link": link}
        if self.inertia is not None:
            out["inertia"] = np.asarray(self.inertia, dtype=float).tolist()
        return out


@dataclass(frozen=True)
class PlantEvent:
    """At time ``t`` the plant's parameters jump: exactly one of ``payload`` (picked up),
    ``drop=True`` (the payloads picked up so far are put down) or ``scale`` (factors on
    the arm's link parameters: a number, or {link or "link.param": factor})."""

    t: float
    payload: Payload | None = None
    drop: bool = False
    scale: object = None

    def __post_init__(self):
        given = [self.payload is not None, bool(self.drop), self.scale is not None]
        if sum(given) != 1:
            raise ConfigurationError(f"PlantEvent(t={self.t!r}): give exactly one of payload=Payload(...), drop=True or "
                                     f"scale=..., got {sum(given)}")
        if self.payload is not None and not isinstance(self.payload, Payload):
            raise ConfigurationError(f"PlantEvent(t={self.t!r}): payload must be a mmac.Payload, got "
                                     f"{type(self.payload).__name__}")

    @property
    def what(self) -> str:
        return "pick-up" if self.payload is not None else ("put-down" if self.drop else "scale")


def scaled(robot: Robot, scale, where: str = "scale", *, number=check_scalar) -> Robot:
    """``robot`` with its link parameters multiplied: ``scale`` is one number (every
    parameter) or {link: factor} (its 10 parameters) / {"link.param": factor};
    ``number(value, where)`` reads each factor (a run config's reader takes expressions).
    An arm that is no longer physical is blamed on ``where``, not on the URDF."""
    pi = robot.dynamic_parameters()
    names = robot.parameter_names
    if isinstance(scale, dict):
        for key, val in scale.items():
            f = number(val, f"{where}.{key}")
            if key in names:
                pi[names.index(key)] *= f
            elif key in robot.link_names:
                k = robot.link_names.index(key)
                pi[10 * k:10 * k + 10] *= f
            else:
                raise ConfigurationError(f"{where}: unknown link or link parameter '{key}'"
                                         f"{nearest(key, [*robot.link_names, *names])}; links: {', '.join(robot.link_names)}")
    else:
        pi = pi * number(scale, where)
    try:
        return robot.with_parameters(pi)
    except MmacError as exc:
        raise ConfigurationError(f"{where}: the scaled arm is not physical: {without_path(exc, robot.urdf_path)}") from exc


class PlantPhases:
    """The plant of every control tick: the initial ``robot`` and, after each event (in
    time order), the arm as it is from that event's tick on.

    ``ticks[i]`` is the first tick of phase i (0 for the first), ``robots[i]`` its plant;
    ``records`` the events as the result's ``info["events"]`` lists them.
    """

    def __init__(self, robot: Robot, events, dt: float, steps: int):
        if isinstance(events, PlantEvent) or not isinstance(events, (list, tuple, type(None))):
            raise ConfigurationError(f"events: expected a list of mmac.PlantEvent, got {type(events).__name__} {events!r}")
        events = [] if events is None else list(events)
        for e in events:
            if not isinstance(e, PlantEvent):
                raise ConfigurationError(f"events: expected mmac.PlantEvent items, got {type(e).__name__} {e!r}")
        times = [check_scalar(e.t, "PlantEvent.t", nonnegative=True) for e in events]
        self.ticks, self.robots, self.records = [0], [robot], []
        arm, carried = robot, []
        for t, e in sorted(zip(times, events), key=lambda te: te[0]):
            tick = round(t / dt)
            if tick > steps:
                raise ConfigurationError(f"PlantEvent at t={t:g} lies after the run's end t_final={steps * dt:g}")
            where = f"PlantEvent(t={t:g})"
            try:
                if e.payload is not None:
                    e.payload.on(arm)  # checked now: a wrong link or mass is named with the event
                    carried.append(e.payload)
                    detail = e.payload.describe(arm)
                elif e.drop:
                    if not carried:
                        raise ConfigurationError(f"{where}: drop=True but no payload was picked up before")
                    detail = {"dropped": len(carried)}
                    carried = []
                else:
                    arm = scaled(arm, e.scale, f"{where}.scale")
                    detail = {"scale": {str(k): float(v) for k, v in e.scale.items()} if isinstance(e.scale, dict)
                              else float(e.scale)}
                plant = arm
                for p in carried:
                    plant = p.on(plant)
            except MmacError as exc:  # the event is at fault, not the URDF: named without the file
                text = str(exc)
                prefix = f"{robot.urdf_path}: "
                text = text[len(prefix):] if robot.urdf_path is not None and text.startswith(prefix) else text
                physical = e.payload is not None and isinstance(exc, URDFError) and "unknown" not in text
                what = "the arm carrying this payload is not physical: " if physical else ""
                raise ConfigurationError(text if text.startswith(where) else f"{where}: {what}{text}") from exc
            if tick == self.ticks[-1] and len(self.ticks) > 1:  # two events at one tick: one phase
                self.robots[-1] = plant
            elif tick == 0:
                self.robots[0] = plant
            else:
                self.ticks.append(tick)
                self.robots.append(plant)
            self.records.append({"t": tick * dt, "tick": tick, "what": e.what, **detail})

    def __len__(self) -> int:
        return len(self.robots)

    def segments(self, ticks: np.ndarray):
        """(phase, index slice) of recorded ``ticks`` (ascending): the rows in each phase."""
        out, start = [], 0
        for i in range(len(self.ticks)):
            end = len(ticks) if i + 1 == len(self.ticks) else int(np.searchsorted(ticks, self.ticks[i + 1], side="left"))
            if end > start:
                out.append((i, slice(start, end)))
            start = max(start, end)
        return out


@dataclass(frozen=True)
class Friction:
    """Joint friction τ_f = F_v q̇ + F_c tanh(q̇ / ε) (see the module doc), opposing q̇.

    ``viscous`` F_v and ``coulomb`` F_c: one non-negative value per joint (or a scalar for
    every joint); ``eps`` the tanh velocity scale ε.
    """

    viscous: object = 0.0
    coulomb: object = 0.0
    eps: float = 1e-3

    @classmethod
    def from_urdf(cls, robot: Robot, eps: float = 1e-3) -> Friction:
        """The URDF's ``<dynamics damping="F_v" friction="F_c">`` of each joint (Pinocchio's
        ``model.damping``, ``model.friction``)."""
        return cls(np.asarray(robot.model.damping, dtype=float).copy(), np.asarray(robot.model.friction, dtype=float).copy(), eps)

    def vectors(self, nv: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(F_v, F_c, ε) checked for an arm of ``nv`` joints."""
        out = []
        for name, val in (("viscous", self.viscous), ("coulomb", self.coulomb)):
            v = np.full(nv, check_scalar(val, f"friction.{name}", nonnegative=True)) if is_scalar(val) else \
                check_vector(val, nv, f"friction.{name}")
            if not np.all(v >= 0):
                raise ConfigurationError(f"friction.{name}: expected non-negative values (friction opposes the motion), got {v}")
            out.append(v)
        return out[0], out[1], check_scalar(self.eps, "friction.eps", positive=True)

    def torque(self, nv: int):
        """τ_f(q̇) as a function, or None when every coefficient is zero."""
        Fv, Fc, eps = self.vectors(nv)
        if not (Fv.any() or Fc.any()):
            return None
        if not Fc.any():
            return lambda dq: Fv * dq
        return lambda dq: Fv * dq + Fc * np.tanh(dq / eps)

    def describe(self, nv: int) -> dict:
        Fv, Fc, eps = self.vectors(nv)
        return {"viscous": Fv.tolist(), "coulomb": Fc.tolist(), "eps": eps, "model": "F_v dq + F_c tanh(dq/eps)"}


def friction_of(value, robot: Robot) -> Friction | None:
    """A :class:`Friction` from ``simulate(friction=...)``: None, "urdf" or a Friction."""
    if value is None or isinstance(value, Friction):
        return value
    if isinstance(value, str) and value == "urdf":
        return Friction.from_urdf(robot)
    raise ConfigurationError(f"friction: expected None, \"urdf\" or a mmac.Friction, got {value!r}")


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise: standard deviations ``q`` and ``dq`` (scalars or one
    per joint), drawn from ``numpy.random.default_rng(seed)``: the same seed, the same
    noise."""

    q: object = 0.0
    dq: object = 0.0
    seed: int = 0


class Sensor:
    """What the controller measures (:meth:`measure`): the true q and q̇ ``delay`` ticks
    late (the initial state during the first ``delay`` ticks), plus ``noise``."""

    def __init__(self, noise, delay, nv: int):
        if isinstance(noise, dict):
            unknown = sorted(set(noise) - {"q", "dq", "seed"})
            if unknown:
                raise ConfigurationError(f"noise: unknown key '{unknown[0]}'{nearest(unknown[0], ['q', 'dq', 'seed'])}; "
                                         "expected q, dq, seed")
            noise = Noise(**noise)
        noise = Noise() if noise is None else noise
        if not isinstance(noise, Noise):
            raise ConfigurationError(f"noise: expected a mmac.Noise (or a dict q, dq, seed), got {type(noise).__name__}")
        self.noise = noise
        self.delay = check_scalar(delay, "delay (ticks)", nonnegative=True, integer=True)
        self._sq = _sigma(noise.q, nv, "noise.q")
        self._sdq = _sigma(noise.dq, nv, "noise.dq")
        self._seed = check_scalar(noise.seed, "noise.seed", nonnegative=True, integer=True)
        self._rng = np.random.default_rng(int(self._seed))
        self._noisy = bool(np.any(self._sq) or np.any(self._sdq))
        self._history: list = []

    @property
    def active(self) -> bool:
        """Whether the measurement differs from the true state at all."""
        return bool(self.delay) or self._noisy

    def measure(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measurement at this tick of the true (q, q̇) (call it once per tick)."""
        self._history.append((q.copy(), dq.copy()))
        if len(self._history) > self.delay + 1:
            self._history.pop(0)
        mq, mdq = self._history[0]
        if not self._noisy:
            return mq.copy(), mdq.copy()
        return mq + self._rng.standard_normal(q.shape) * self._sq, mdq + self._rng.standard_normal(dq.shape) * self._sdq

    def describe(self) -> dict:
        return {"q": self._sq.tolist(), "dq": self._sdq.tolist(), "seed": int(self._seed), "delay": int(self.delay)}


def _sigma(val, nv: int, name: str) -> np.ndarray:
    if is_scalar(val):
        return np.full(nv, check_scalar(val, name, nonnegative=True))
    v = check_vector(val, nv, name)
    if not np.all(v >= 0):
        raise ConfigurationError(f"{name}: expected non-negative standard deviations, got {v}")
    return v
