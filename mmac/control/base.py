"""The public controller interface: any control law with an internal state.

:class:`Controller` is the one type that :func:`mmac.simulate`, the real-time loop
(:meth:`Controller.update`), the divergence guard, the results, the run configs, the
figures and the replay work with. A control law defines

- its state x (:meth:`initial_state`) and, optionally, a box on it
  (:meth:`state_bounds`: projection (3.34)–(3.36) keeps estimates in theirs);
- the torque and the state derivative at (t, q, q̇, x): :meth:`control` and
  :meth:`derivative`, or both at once in :meth:`evaluate` (one pass, for speed);
- optionally, decisions at the control instants (:meth:`decide`: the switching of
  (4.17)), and the named signals a run records (:attr:`signal_specs`, :meth:`record`,
  :meth:`signal_values`).

Both loops use only these. The continuous-time loop (``simulate(method="rk4")``)
integrates x with the plant and calls :meth:`evaluate` at every RK stage; the sampled
loop, as hardware runs it, calls :meth:`update` once per control instant, which
advances x over the period by :attr:`Controller.integrator`: RK4 under the torque held
over it (``evaluate(..., u_applied=u)``), or the two-step Adams–Bashforth rule from the
derivatives :meth:`evaluate` gave. Decisions are taken at the control instants only, in
both.

A controller with no state needs only :meth:`control`; see the README's PD example.
"""

from __future__ import annotations

import copy
import inspect
import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from ..errors import (
    ConfigurationError,
    Diverged,
    MmacError,
    TimingError,
    all_finite,
    check_scalar,
    check_vector,
    fast_vector,
)
from ..trajectories import MinimumJerk, SetPoint, Sinusoid, as_trajectory
from .step import adams_bashforth, lerp, rk4_finish, rk4_stage, rk4_stiffness

#: how :meth:`Controller.update` advances the state over a period (:attr:`Controller.integrator`)
INTEGRATORS = ("rk4", "ab2")
#: "rk4" splits a step whose stages show h·|λ| above this (the estimate :func:`~mmac.control.step.rk4_stiffness`;
#: RK4 is stable to 2.8 on the real and the imaginary axis)
STIFF = 1.5
#: the most substeps :attr:`Controller.max_substeps` may allow (a tick's cost stays bounded)
MAX_SUBSTEPS = 1024


@dataclass(frozen=True)
class Signal:
    """A named signal a run records at every control instant.

    name: the key in ``result.signals`` (also the ``.npz`` array name).
    shape: the shape of one instant's value, e.g. (N, m) for N models' estimates.
    label: how figures and the replay page name it (plain text or matplotlib math).
    unit: its unit ("" if none).
    kind: how it is shown: "estimate" (parameter estimates, plotted against the truth
        when known), "cost" (log-scale costs), "index" (an integer index, the applied
        model σ), "lyapunov" (a Lyapunov function), or "state" (plain traces).
    per_model: whether the first axis of ``shape`` runs over the N models.
    """

    name: str
    shape: tuple[int, ...]
    label: str
    unit: str = ""
    kind: str = "state"
    per_model: bool = False

    def as_dict(self) -> dict:
        return {"shape": list(self.shape), "label": self.label, "unit": self.unit, "kind": self.kind,
                "per_model": self.per_model}


@dataclass
class LoopState:
    """The real-time loop's state of a controller (:meth:`Controller.update`), read-only
    for everyone else.

    t, tick: the last control instant (None and −1 before the first); x: the state there;
    u: the torque returned there; dx, dx_prev: the state derivative at the last two
    instants (the Adams–Bashforth update reads both; RK4's first stage is dx);
    q, dq: the measurement there (RK4's stages interpolate from it; None: not known).
    substeps: how many RK4 substeps the last tick's state update took (1 unless split);
    split_ticks: the ticks so far whose update was split (:attr:`Controller.max_substeps`).
    """

    x: np.ndarray
    t: float | None = None
    tick: int = -1
    u: np.ndarray | None = None
    dx: np.ndarray | None = None
    dx_prev: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    q: np.ndarray | None = None
    dq: np.ndarray | None = None
    substeps: int = 1
    split_ticks: int = 0


def writable(trajectory):
    """``trajectory`` with its values in writable arrays (numba compiles a second version
    of a compiled step, about 10 s, for read-only ones). A SetPoint's constant values are
    copied once; Sinusoid and MinimumJerk return new arrays at every call, as they are."""
    if isinstance(trajectory, (Sinusoid, MinimumJerk)):
        return trajectory
    if isinstance(trajectory, SetPoint):
        out = tuple(a.copy() for a in trajectory(0.0))
        return lambda t: out

    def call(t):
        qd, dqd, ddqd = trajectory(t)
        if qd.flags.writeable and dqd.flags.writeable and ddqd.flags.writeable:
            return qd, dqd, ddqd
        return qd.copy(), dqd.copy(), ddqd.copy()

    return call


_NONE = np.zeros(0)
_NONE.flags.writeable = False


class Controller:
    """Base class of every control law mmac runs (module doc).

    Args:
        nv: number of joints (the size of q, q̇ and u).
        dt: control period (one tick of :meth:`update`; the simulation's step).
        trajectory: the desired trajectory ``t -> (q_d, q̇_d, q̈_d)`` (or bind it later with
            :meth:`reset` or ``simulate``).

    Subclasses call ``super().__init__(nv, dt=dt, trajectory=trajectory)`` and define
    :meth:`control` (and, with a state, :meth:`initial_state` and :meth:`derivative`),
    or :meth:`evaluate` directly.
    """

    #: number of adaptive models (0 for a law without them): the replay and figures
    #: colour by model, the guard names models in its messages
    N: int = 0

    def __init__(self, nv: int, *, dt: float, trajectory=None):
        self.nv = check_scalar(nv, "nv (number of joints)", positive=True, integer=True)
        self.dt = check_scalar(dt, "dt (control period)", positive=True)
        #: optional (nv,) torque limits: the applied torque is clipped to ±limit (set by
        #: ``simulate(saturate=True)``); a law whose state depends on the torque must see
        #: the clipped one (the default :meth:`evaluate` does)
        self.torque_limit = None
        self.saturated = False
        self._trajectory = self._desired = None
        self.trajectory = trajectory
        self._outputs = None
        self.jitter = 0.25 * self.dt
        self.missed_ticks = "raise"
        self._integrator = "ab2"
        self.max_substeps = 16

    # ------------------------------------------------------------------ real-time settings
    @property
    def jitter(self) -> float:
        """How far, s, a call of :meth:`update` may lie from its instant t_{k−1} + dt (a real
        loop's timing jitter; default dt / 4). The state advances by the time actually
        elapsed."""
        return self._jitter

    @jitter.setter
    def jitter(self, value) -> None:
        value = check_scalar(value, "jitter (s)", nonnegative=True)
        if not value < 0.5 * self.dt:
            raise ConfigurationError(f"jitter: expected less than dt / 2 = {0.5 * self.dt:g} s (else a tick is ambiguous), got {value:g}")
        self._jitter = value

    @property
    def missed_ticks(self) -> str:
        """What :meth:`update` does when called k ≥ 2 periods after the last call (ticks were
        missed): ``"raise"`` (the default, a :class:`~mmac.errors.ConfigurationError` naming
        how many) or ``"advance"`` (the state advances over the elapsed time, the tick
        count by k, as if the law had been held)."""
        return self._missed

    @missed_ticks.setter
    def missed_ticks(self, value) -> None:
        if value not in ("raise", "advance"):
            raise ConfigurationError(f"missed_ticks: expected 'raise' or 'advance', got {value!r}")
        self._missed = value

    @property
    def integrator(self) -> str:
        """How :meth:`update` advances the state x from t_{k−1} to t_k:

        - ``"ab2"`` (the default): the two-step Adams–Bashforth rule x_k = x_{k−1} +
          h (3/2 f_{k−1} − 1/2 f_{k−2}) (Euler on the first step), from the derivatives of
          the last two ticks: one evaluation a tick.
        - ``"rk4"`` (a law whose :meth:`evaluate` takes ``u_applied``): the classical RK4
          over the period, every stage driven by the torque u_{k−1} the motors held over
          it, at (q, q̇) interpolated linearly between the two measurements: three
          evaluations more a tick. A step whose stages show the state's fastest mode beyond
          what RK4 resolves (h·|λ| > :data:`STIFF`) is split in halves, up to
          :attr:`max_substeps` substeps. It keeps every model's V_(i) non-increasing
          (Lemma 4.1) where the two-step rule need not: a model whose D̂ comes near singular
          makes its predictor and adaptation too fast for it, and the models not applied
          diverge (docs/performance.md, "The sampled loop's integrator", with what each
          costs and how closely each follows the continuous-time loop).
        """
        return self._integrator

    @integrator.setter
    def integrator(self, value) -> None:
        if value not in INTEGRATORS:
            raise ConfigurationError(f"integrator: expected one of {', '.join(map(repr, INTEGRATORS))}, got {value!r}")
        if value == "rk4" and not self.takes_held_torque():
            raise ConfigurationError(
                f"integrator 'rk4': {type(self).__name__}.evaluate() takes no u_applied (the torque held over the "
                "period, which the RK4 stages are driven by): use 'ab2'")
        self._integrator = value

    @property
    def max_substeps(self) -> int:
        """The most substeps, a power of two, into which ``integrator = "rk4"`` may split a
        tick's state update where the state is too fast for one RK4 step (default 16; 1:
        never, a fixed four evaluations a tick). A split tick costs about four evaluations
        more per substep: :attr:`LoopState.substeps <LoopState>` and ``split_ticks`` count them."""
        return self._max_substeps

    @max_substeps.setter
    def max_substeps(self, value) -> None:
        n = check_scalar(value, "max_substeps", positive=True, integer=True)
        if n & (n - 1) or n > MAX_SUBSTEPS:
            raise ConfigurationError(f"max_substeps: expected a power of two (1, 2, 4, …) up to {MAX_SUBSTEPS}, got {n}")
        self._max_substeps = int(n)

    def takes_held_torque(self) -> bool:
        """Whether :meth:`evaluate` takes ``u_applied`` (the state derivative under a given
        torque): what ``integrator = "rk4"`` needs."""
        return "u_applied" in inspect.signature(self.evaluate).parameters

    # ------------------------------------------------------------------ the law
    #: x(0), its box and its event bounds as :meth:`declare_state` set them (None: not declared)
    _declared_state: tuple | None = None

    def declare_state(self, x0, lower=None, upper=None, *, event_lower=None, event_upper=None) -> None:
        """Declare a state of fixed x(0) (n_x,) and box (``lower``/``upper``, ±inf where
        free; both None: no box), which the default :meth:`initial_state`,
        :attr:`state_size`, :meth:`state_bounds` and :meth:`event_bounds` then return: most
        laws need nothing else. ``event_lower``/``event_upper`` replace the box for
        :meth:`event_bounds` where some bound is no event (a cost integral J ≥ 0 never
        reaches 0 from above). The arrays are kept, not copied: the law owns them."""
        x0 = np.asarray(x0, dtype=float)
        box = None
        if lower is not None or upper is not None:
            box = (np.full(x0.size, -np.inf) if lower is None else lower, np.full(x0.size, np.inf) if upper is None else upper)
        events = box
        if event_lower is not None or event_upper is not None:
            events = (box[0] if event_lower is None else event_lower, box[1] if event_upper is None else event_upper)
        self._declared_state = (x0, box, events)

    def initial_state(self) -> np.ndarray:
        """x(0), (n_x,) (a new array). None for a law without state."""
        return np.zeros(0) if self._declared_state is None else self._declared_state[0].copy()

    @property
    def state_size(self) -> int:
        """n_x, the size of the state x."""
        return self.initial_state().size if self._declared_state is None else self._declared_state[0].size

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A box (lower, upper) on x, ±inf where free, or None: the loops clip x into it,
        and the continuous-time loop locates where a free component reaches a finite
        bound inside a step (a projection event, :meth:`event_bounds`)."""
        return None if self._declared_state is None else self._declared_state[1]

    def project_state(self, x: np.ndarray) -> None:
        """Project x (n_x,) in place onto the law's admissible set beyond the box of
        :meth:`state_bounds` (e.g. physically consistent inertial estimates,
        docs/physical.md); nothing by default. The loops call it wherever they clip x into
        that box: after every :meth:`update` step, at every RK stage (:meth:`evaluate`
        with ``clip=True``) and after every step of the continuous-time loop. It must be
        idempotent, cheap (it runs at every stage), and leave x inside the box."""

    def event_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The bounds whose crossing the continuous-time loop locates inside a step (a
        component whose derivative switches there); :meth:`state_bounds` by default."""
        return self.state_bounds() if self._declared_state is None else self._declared_state[2]

    def control(self, t: float, q: np.ndarray, dq: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The torque u (nv,) at (t, q, q̇) with state x, before any torque limit."""
        raise NotImplementedError(f"{type(self).__name__} must define control() or evaluate()")

    def derivative(self, t: float, q: np.ndarray, dq: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ at (t, q, q̇, x) under the applied torque u (after the torque limit)."""
        return np.zeros(0)

    def evaluate(self, t: float, q: np.ndarray, dq: np.ndarray, x: np.ndarray, *, clip: bool = False, out=None,
                 u_applied=None):
        """(u, ẋ): the applied torque (clipped to ±:attr:`torque_limit` if set) and the
        state derivative. ``clip``: x may lie slightly outside :meth:`state_bounds` (an RK
        stage): clip it in place first. ``out``: optional (u, ẋ) arrays to write into.
        ``u_applied``: the torque the state is driven by, if not this u (the torque held
        over a period, at :meth:`update`'s RK4 stages); u is then ``u_applied``.
        (q, q̇, x are checked float arrays here: this is the loops' hot path.)"""
        if clip and x.size:
            box = self.state_bounds()
            if box is not None:
                np.clip(x, box[0], box[1], out=x)
            self.project_state(x)
        if u_applied is None:
            u = self.control(t, q, dq, x)
            if self.torque_limit is not None:
                u = self.saturate(u)
        else:
            u = u_applied
        dx = self.derivative(t, q, dq, x, u)
        if out is not None:
            out[0][...] = u
            out[1][...] = dx
            return out
        return u, dx

    def decide(self, tick: int, t: float, x: np.ndarray) -> None:
        """Discrete decisions at control tick ``tick`` (time t), from the state x there
        (the switching of (4.17)). Nothing by default."""

    @property
    def active_model(self) -> int:
        """The applied model σ (0-based), −1 for a law without models."""
        return -1

    def applied_phrase(self) -> str:
        """What is applied, for a :class:`~mmac.Diverged` message: " (model σ applied)", or ""
        for a law without models. A law that applies a combination of its models says so."""
        model = self.active_model
        return f" (model {model + 1} applied)" if model >= 0 else ""

    @property
    def log(self) -> list:
        """The decisions taken so far (dicts, e.g. the switches), saved with a result."""
        return []

    # ------------------------------------------------------------------ what a run records
    @property
    def signal_specs(self) -> tuple[Signal, ...]:
        """The named signals a run records (:class:`Signal`), beyond t, q, q̇, e, u, σ."""
        return ()

    def record(self) -> tuple:
        """This instant's values that x does not hold, right after :meth:`evaluate` (copies:
        the loops keep them). :meth:`signal_values` receives them."""
        return ()

    def signal_values(self, t: np.ndarray, q: np.ndarray, dq: np.ndarray, X: np.ndarray, records: list, plant) -> dict:
        """The values of :attr:`signal_specs` over a run, {name: (T, *shape)}, from the
        recorded times t (T,), joint states q, q̇ (T, nv), states X (T, n_x), the
        :meth:`record` of every instant, and the plant (a :class:`~mmac.robot.Robot`).
        Batched over the instants: the loops record raw values and call this once."""
        return {}

    def notes(self, plant) -> dict:
        """Entries for the result's ``info`` that :meth:`signal_values` explains on this
        plant (e.g. why a Lyapunov function could not be evaluated)."""
        return {}

    def inverted_matrices(self) -> tuple[str, np.ndarray]:
        """(label, A): the matrices (k, nv, nv) that the last evaluation inverted (D̂_(i) of
        each model), which the guard checks stay well conditioned; an empty stack if none."""
        return "", np.zeros((0, self.nv, self.nv))

    def failure_hint(self, x: np.ndarray) -> str:
        """What to change when a run diverged, from the last recorded state x ("" if this
        law has nothing to say): appended to the :class:`~mmac.Diverged` message."""
        return ""

    def state_entry(self, k: int) -> tuple[str, int | None]:
        """(signal name, model) of entry k of x, to name a fault."""
        return "x", None

    # ------------------------------------------------------------------ trajectory
    @property
    def trajectory(self):
        """The desired trajectory ``t -> (q_d, q̇_d, q̈_d)`` (None until bound)."""
        return self._trajectory

    @trajectory.setter
    def trajectory(self, value):
        self._trajectory = None if value is None else as_trajectory(value, self.nv)
        self._desired = None if value is None else writable(self._trajectory)

    def desired(self, t: float):
        """(q_d, q̇_d, q̈_d) at time t of the bound trajectory."""
        if self._desired is None:
            self.require_trajectory()
        return self._desired(t)

    def require_trajectory(self) -> None:
        if self._trajectory is None:
            raise ConfigurationError("no trajectory: pass trajectory= or call reset(trajectory=...)")

    # ------------------------------------------------------------------ helpers for laws
    def saturate(self, u: np.ndarray) -> np.ndarray:
        """u clipped to ±:attr:`torque_limit` (records in :attr:`saturated` whether it was active)."""
        lim = self.torque_limit
        clipped = np.clip(u, -lim, lim)
        self.saturated = bool(np.any(clipped != u))
        return clipped

    # ------------------------------------------------------------------ real time
    def reset(self, *, trajectory=None) -> None:
        """Back to the initial state (and optionally bind a new trajectory)."""
        if trajectory is not None:
            self.trajectory = trajectory
        self.loop = LoopState(x=self.initial_state())
        self.saturated = False

    def rhs(self, t, q, dq, x):
        """(u, ẋ) at (t, q, q̇, x), checked: :meth:`evaluate` for a caller outside the loops."""
        q, dq = fast_vector(q, self.nv, "q"), fast_vector(dq, self.nv, "dq")
        x = fast_vector(x, self.state_size, "x (controller state)")
        self.require_trajectory()
        return self.evaluate(float(t), q, dq, x)

    def update(self, t: float, q, dq) -> np.ndarray:
        """One control instant: measurements (q, q̇) at time t in, torque u out.

        Call at a fixed rate, t = t_0 + k·dt, within :attr:`jitter`; after missed ticks see
        :attr:`missed_ticks` (a call off the rate raises :class:`~mmac.errors.TimingError`).
        The returned torque is meant to be held until the next call;
        it is always finite (a non-finite one raises :class:`~mmac.errors.Diverged`, naming
        the time and the model). The state advances from t_{k−1} to t_k, h the elapsed
        time, by :attr:`integrator` (RK4 under the held torque u_{k−1}, or the two-step
        Adams–Bashforth rule); then the decisions are taken and the law evaluated at
        (t_k, q_k, q̇_k, x_k), which also gives the derivative f_k there. Call
        :meth:`warm_up` once before a hard real-time loop starts.
        """
        q = fast_vector(q, self.nv, "q")
        dq = fast_vector(dq, self.nv, "dq")
        if type(t) is not float or not math.isfinite(t):
            t = check_scalar(t, "t (time of the measurement)")
        if self._desired is None:
            self.require_trajectory()
        loop = self.loop
        ticks = 1
        if loop.t is not None:
            step = t - loop.t
            if abs(step - self.dt) > self._jitter:
                ticks = round(step / self.dt)
                if ticks < 2 or abs(step - ticks * self.dt) > self._jitter:
                    raise TimingError(
                        f"update() is called at a fixed rate dt={self.dt:g} (jitter ≤ {self._jitter:g} s): expected "
                        f"t={loop.t + self.dt:.9g}, got {t:.9g}"
                    )
                if self._missed == "raise":
                    raise TimingError(
                        f"update() at t={t:.9g} missed {ticks - 1} tick(s) after t={loop.t:.9g} (dt={self.dt:g}); "
                        "set missed_ticks = 'advance' to go on over the elapsed time"
                    )
            if loop.x.size:
                box = self.state_bounds() or (_NONE, _NONE)
                if self._integrator == "rk4":
                    self._rk4_step(loop, t, step, q, dq, box)
                else:
                    adams_bashforth(loop.x, step, loop.dx, _NONE if loop.dx_prev is None else loop.dx_prev, *box)
                self.project_state(loop.x)
            loop.dx_prev = loop.dx
        loop.tick += ticks
        loop.t = t
        self.decide(loop.tick, t, loop.x)
        u, dx = self.evaluate(t, q, dq, loop.x, out=self._tick_outputs(loop.tick))
        loop.u, loop.dx = u, dx
        if self._integrator == "rk4":
            b = self._outputs[3]
            b.q[...] = q
            b.dq[...] = dq
            loop.q, loop.dq = b.q, b.dq
        if not all_finite(u):
            model = self.active_model
            raise Diverged(f"update() at t={t:.9g}: the torque is not finite, u = {u}"
                           + self.applied_phrase()
                           + "; nothing may reach the motors", t=t, signal="u", model=model if model >= 0 else None)
        return u.copy()

    def _rk4_step(self, loop, t: float, h: float, q, dq, box) -> None:
        """x from t_{k−1} to t = t_{k−1} + h by the classical RK4 in place (:attr:`integrator`):
        every stage is driven by the torque u_{k−1} held over the period, at (q, q̇)
        interpolated linearly between the two measurements; the first stage is the
        derivative the last tick gave. Without the last measurement (a loop resumed
        without it) the stages take this one.

        Where a step's stages show h·|λ| > :data:`STIFF` (:func:`~mmac.control.step.rk4_stiffness`),
        the step is halved and tried again, down to h / :attr:`max_substeps`; the period is
        then covered by equal substeps, each clipped to the box and projected as a tick is."""
        b = self._output_buffers()[3]
        q0, dq0 = (b.q, b.dq) if loop.q is not None else (q, dq)
        t0, x, u, ev = loop.t, loop.x, loop.u, self.evaluate
        k1 = loop.dx
        pos, size, n, taken = 0.0, 1.0, 1, 0  # where the substep starts, its length (fractions of the period), 1 / length
        while True:
            w = pos + 0.5 * size
            lerp(q0, q, w, b.q_mid)
            lerp(dq0, dq, w, b.dq_mid)
            rk4_stage(x, 0.5 * size * h, k1, b.x)
            ev(t0 + w * h, b.q_mid, b.dq_mid, b.x, clip=True, out=(b.u, b.k2), u_applied=u)
            rk4_stage(x, 0.5 * size * h, b.k2, b.x)
            ev(t0 + w * h, b.q_mid, b.dq_mid, b.x, clip=True, out=(b.u, b.k3), u_applied=u)
            if n < self._max_substeps and rk4_stiffness(k1, b.k2, b.k3) > STIFF:
                size, n = 0.5 * size, 2 * n  # (k1 is at pos still)
                continue
            end = pos + size
            last = end >= 1.0 - 0.25 * size
            lerp(q0, q, 1.0 if last else end, b.q_mid)
            lerp(dq0, dq, 1.0 if last else end, b.dq_mid)
            rk4_stage(x, size * h, b.k3, b.x)
            ev(t if last else t0 + end * h, b.q_mid, b.dq_mid, b.x, clip=True, out=(b.u, b.k4), u_applied=u)
            rk4_finish(x, size * h, k1, b.k2, b.k3, b.k4, *box)
            taken += 1
            if last:
                break
            self.project_state(x)
            pos = end
            k1 = b.k1  # the next substep's first stage, at its start
            ev(t0 + pos * h, b.q_mid, b.dq_mid, x, out=(b.u, k1), u_applied=u)
        loop.substeps = taken
        if taken > 1:
            loop.split_ticks += 1

    def warm_up(self) -> None:
        """Run the compiled paths of a tick once, on a copy (this controller is unchanged),
        so that no later tick pays for loading compiled code (tens of ms on the first
        tick, milliseconds at the first switching decision). The constructors of mmac's
        controllers call it; call it again for a trajectory of another kind bound later
        (its values are then of other array types). It runs both :attr:`integrator` rules
        where the law takes them. Before the first tick it also touches this controller's
        own scratch, and leaves it reset."""
        if self._desired is None:
            return
        twin = copy.deepcopy(self)
        q, dq = np.zeros(self.nv), np.zeros(self.nv)
        with np.errstate(all="ignore"):
            for integrator in INTEGRATORS if self.takes_held_torque() else ("ab2",):  # either may be chosen later
                try:
                    twin.integrator = integrator
                    twin.reset()
                    for k in range(3):
                        twin.update(k * self.dt, q, dq)
                    twin.decide(2**40, 1.0, twin.loop.x)  # a decision past any dwell
                except (MmacError, FloatingPointError, ArithmeticError):
                    pass  # a zero state may be no valid one: the calls were made all the same
            if self.loop.t is None:  # not started: this controller's own scratch too, then back to the start
                self._output_buffers()
                try:
                    self.evaluate(0.0, q, dq, self.initial_state())
                except (MmacError, FloatingPointError, ArithmeticError):
                    pass
                self.reset()

    def _tick_outputs(self, tick: int):
        """(u, ẋ) buffers for :meth:`update`: ẋ alternates between two, as the next tick's
        Adams–Bashforth update reads the last two (by call, not by tick: a missed tick
        must not overwrite the last derivative)."""
        out = self._output_buffers()
        out[2] ^= 1
        return out[0], out[1][out[2]]

    def _output_buffers(self) -> list:
        """[u, (ẋ, ẋ'), parity, RK4 scratch], allocated once, before the first tick
        (:meth:`warm_up`), and written through (``np.full``: a page of ``np.empty`` may be
        mapped only by the tick that first writes it). The scratch: the stage state x and
        derivatives k1–k4 (k1 of a substep after the first), the stage torque u, a stage's
        measurement and the last measurement (q, dq)."""
        if self._outputs is None:
            size, nv = self.state_size, self.nv
            rk = SimpleNamespace(x=np.full(size, 0.0), k1=np.full(size, 0.0), k2=np.full(size, 0.0), k3=np.full(size, 0.0),
                                 k4=np.full(size, 0.0), u=np.full(nv, 0.0), q_mid=np.full(nv, 0.0),
                                 dq_mid=np.full(nv, 0.0), q=np.full(nv, 0.0), dq=np.full(nv, 0.0))
            self._outputs = [np.full(nv, 0.0), (np.full(size, 0.0), np.full(size, 0.0)), 0, rk]
        return self._outputs

    def resume(self, *, t: float, tick: int, x: np.ndarray, u: np.ndarray, dx: np.ndarray, dx_prev=None, q=None,
               dq=None) -> None:
        """Set the real-time loop to go on from an instant reached elsewhere (the end of a
        simulation): the next :meth:`update` is at t + dt. (q, q̇): the measurement at t, which
        the first RK4 step interpolates from (without it, its stages take the next one)."""
        self.loop = LoopState(x=check_vector(x, self.state_size, "x (controller state)").copy(), t=float(t), tick=int(tick),
                              u=None if u is None else np.array(u, float), dx=None if dx is None else np.array(dx, float),
                              dx_prev=None if dx_prev is None else np.array(dx_prev, float))
        if q is not None and dq is not None:
            b = self._output_buffers()[3]
            b.q[...] = check_vector(q, self.nv, "q")
            b.dq[...] = check_vector(dq, self.nv, "dq")
            self.loop.q, self.loop.dq = b.q, b.dq


__all__ = ["Controller", "LoopState", "Signal", "writable"]
