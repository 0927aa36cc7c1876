"""Closed-loop simulation with the Pinocchio plant.

Two integration methods, both with switching decided at the control instants
t_k = k·dt (integer ticks):

- ``method="rk4"`` (default): the continuous-time closed loop of the thesis. The
  plant (q, q̇) and every continuous controller state (ŝ_(i), θ_(i), θ_D(i), θ_C(i),
  J_(i)) are integrated together as one state y = [q, q̇, x] by classical RK4 with
  step dt, the control law evaluated at every stage. Projection (3.36) acts inside
  every stage (a component at or past a bound with g pushing outward is frozen); a
  step that would carry a free estimate past its bound is split at the crossing
  (:func:`_step_with_events`), and the estimates are clipped to their boxes after
  every step. σ is held over a step.
- ``method="sampled"``: the real-time loop, exactly what hardware would run:
  each instant calls ``controller.update(t_k, q_k, q̇_k)``; the torque is held over
  [t_k, t_{k+1}) while the plant is integrated by RK4 with ``substeps`` steps.

Both converge as dt → 0 (RK4: fourth order where smooth, lower where an estimate
leaves a bound and at switches; sampled: first order, from the zero-order hold);
the tests measure it (docs/performance.md, "Integration and accuracy", has the figures).

Every tick is checked by :class:`~mmac.guard.Guard` (:data:`~mmac.guard.LIMITS`): a run that diverges
stops with :class:`~mmac.errors.Diverged`, keeping (and saving) what it computed.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
from numba import njit

from .control.base import Controller, Signal
from .errors import (
    ConfigurationError,
    Diverged,
    SimulationError,
    check_scalar,
    check_vector,
    unknown_name,
)
from .guard import LIMITS, Guard
from .plant import PlantPhases, Sensor, friction_of
from .results import SimulationResult
from .robot import Robot

METHODS = ("rk4", "sampled")
#: Plant engines of :func:`simulate`: Pinocchio's ABA with RK4, or MuJoCo (mmac.mujoco_plant).
ENGINES = ("pinocchio", "mujoco")


class _Recorder:
    """Collects the raw values of every control instant; the named signals (the
    controller's state parts, its Lyapunov functions with the plant's truth) are
    computed at the end, batched over the instants (:meth:`Controller.signal_values`)."""

    def __init__(self, plant: Robot, controller: Controller, every: int = 1, steps: int = 0, phases: PlantPhases | None = None):
        self.plant = plant if phases is None else phases.robots[0]
        self.c = controller
        self.every, self.steps = every, steps
        self.phases = phases
        self.rows: dict[str, list] = {k: [] for k in ("t", "q", "dq", "u", "sigma", "x", "extra", "tick", "measured")}

    def due(self, k: int) -> bool:
        """Whether control instant k is recorded (every ``every``-th, and the last)."""
        return k % self.every == 0 or k == self.steps

    def record(self, t, q, dq, u, sigma, x, extra, tick=None, measured=None):
        r = self.rows
        if tick is not None:
            r["tick"].append(tick)
        if measured is not None:
            r["measured"].append(np.concatenate(measured))
        r["t"].append(t)
        r["q"].append(q)
        r["dq"].append(dq)
        r["u"].append(u)
        r["sigma"].append(sigma)
        r["x"].append(x)
        r["extra"].append(extra)

    def result(self, info: dict) -> SimulationResult:
        r = self.rows
        c = self.c
        nv = c.nv
        T = len(r["t"])
        t = np.array(r["t"], dtype=float)

        def arr(key, shape):
            return np.array(r[key], dtype=float).reshape((T,) + shape)

        q, dq = arr("q", (nv,)), arr("dq", (nv,))
        e = np.array([q[k] - c.trajectory(t[k])[0] for k in range(T)]).reshape(T, nv)
        X = arr("x", (c.state_size,))
        specs = c.signal_specs
        phases = self.phases
        if T and (phases is None or len(phases) == 1):
            values = c.signal_values(t, q, dq, X, r["extra"], self.plant)
        elif T:  # each phase's instants with that phase's plant (its truth and D(q))
            parts = [(c.signal_values(t[s], q[s], dq[s], X[s], r["extra"][s], phases.robots[i]))
                     for i, s in phases.segments(np.array(r["tick"], dtype=np.int64))]
            values = {spec.name: np.concatenate([p[spec.name] for p in parts]) for spec in specs}
        else:  # nothing recorded (a run that failed at its first instant)
            values = {spec.name: np.zeros((0, *spec.shape)) for spec in specs}
        notes = c.notes(self.plant)
        if phases is not None and len(phases) > 1:
            for i, robot in enumerate(phases.robots[1:], start=1):
                for key, val in c.notes(robot).items():
                    notes[key] = f"{notes[key]}; " if key in notes else ""
                    notes[key] += f"phase {i} (from t={phases.ticks[i] * info.get('dt', 0.0):g}): {val}"
        if notes:
            info = dict(info, **notes)
        signals = {spec.name: values[spec.name] for spec in specs}
        spec_dicts = {spec.name: spec.as_dict() for spec in specs}
        if len(r["measured"]) == T and T:  # what the controller saw (noise, delay): beside the true q, q̇
            M = np.array(r["measured"], dtype=float).reshape(T, 2 * nv)
            for name, part, label in (("q_measured", M[:, :nv], "measured $q$"), ("dq_measured", M[:, nv:], r"measured $\dot q$")):
                signals[name] = part.copy()
                spec_dicts[name] = Signal(name, (nv,), label, kind="state").as_dict()
        return SimulationResult(
            t=t, q=q, dq=dq, e=e, u=arr("u", (nv,)), sigma=np.array(r["sigma"], dtype=int),
            signals=signals, specs=spec_dicts, switches=[dict(s) for s in c.log], info=info,
        )


def _rk4_plant(plant: Robot, q, dq, u, h: float, substeps: int, friction=None):
    """RK4 (:func:`_rk4`) of the plant q̈ = FD(q, q̇, u − τ_f(q̇)) with u held, ``substeps``
    steps over h (``friction``: τ_f, or None)."""
    n, hs = plant.nv, h / substeps

    model, data = plant.model, plant.data

    def F(t, y):  # unchecked ABA: a NaN is named by the guard at the next tick
        tau = u if friction is None else u - friction(y[n:])
        return (np.concatenate((y[n:], pin.aba(model, data, plant.configuration(y[:n]), y[n:], tau))),)

    y = np.concatenate((q, dq))
    for _ in range(substeps):
        y = _rk4(F, 0.0, y, hs, F(0.0, y)[0])
    return y[:n], y[n:]


class _PinocchioPlant:
    """The sampled loop's plant: Pinocchio's ABA, RK4 with the torque held over dt."""

    def __init__(self, robot: Robot, dt: float, substeps: int, friction):
        self.robot, self.dt, self.substeps, self.friction = robot, dt, substeps, friction

    def set_plant(self, robot: Robot) -> None:
        """From now on the plant is ``robot`` (a plant event)."""
        self.robot = robot

    def acceleration(self, q, dq, u):
        r = self.robot
        tau = u if self.friction is None else u - self.friction(dq)
        return pin.aba(r.model, r.data, r.configuration(q), dq, tau)

    def step(self, q, dq, u):
        return _rk4_plant(self.robot, q, dq, u, self.dt, self.substeps, self.friction)


def _engine(name: str, robot: Robot, dt: float, substeps: int, tau_f, friction):
    if name == "mujoco":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant(robot, dt=dt, substeps=substeps, friction=friction)
    return _PinocchioPlant(robot, dt, substeps, tau_f)


def simulate(
    robot: Robot,
    controller: Controller,
    trajectory,
    q0,
    dq0,
    *,
    t_final: float,
    dt: float,
    method: str = "rk4",
    substeps: int = 1,
    save_path=None,
    progress=None,
    saturate: bool = False,
    info: dict | None = None,
    record_every: int = 1,
    events=None,
    friction=None,
    noise=None,
    delay: int = 0,
    plant: str = "pinocchio",
) -> SimulationResult:
    """Run ``controller`` on the plant ``robot`` along ``trajectory``.

    Args:
        robot: the plant. It may differ from the controller's model
            (``controller.par.robot``), e.g. ``robot.with_payload(...)``.
        controller: any :class:`~mmac.Controller` (the thesis's
            :class:`~mmac.AdaptiveController`, a :class:`~mmac.NominalController`, or a law
            of your own); it is reset, and left in its final state so that its real-time
            loop (:meth:`~mmac.Controller.update`) can go on from t_final.
        trajectory: ``t -> (q_d, q̇_d, q̈_d)``.
        q0, dq0: initial plant state.
        t_final: end time; the run has round(t_final / dt) steps.
        dt: control period (must equal ``controller.dt``) and RK4 step.
        method: ``"rk4"`` or ``"sampled"`` (see the module doc).
        substeps: plant RK4 steps per control period (``"sampled"`` only).
        save_path: if given, the result is saved there (``.npz`` + ``.json``), also
            when the run fails part-way.
        progress: if given, ``progress(t, t_final)`` is called about every 1% of the
            ticks and at the last one (simulated time; e.g. for a progress bar).
        saturate: clip the applied torque to the plant URDF's effort limits (off for
            the thesis runs); the predictors are driven by the clipped torque. The
            result's ``info["saturation"]`` records how many ticks it was active, when
            it first was, and the intervals of consecutive saturated ticks.
        info: extra entries for the result's ``info`` (e.g. a scenario name), saved
            with it, also in a partial result.
        record_every: record every k-th control instant (and the last): a long run's
            memory is proportional to the instants it records (:func:`recording_bytes`),
            and the run is refused up front if that exceeds the memory available. The
            loop, its checks and its decisions still run at every instant.
        events: :class:`~mmac.PlantEvent` list: the plant's parameters jump at the tick
            round(t / dt) (a payload picked up or put down, link parameters scaled;
            :mod:`mmac.plant`). The result's ``info["events"]`` lists them (t, tick, what),
            and each recorded instant's signals (the Lyapunov V) use that instant's plant.
        friction: joint friction of the plant, None (none), ``"urdf"`` (the URDF's
            ``<dynamics damping friction>``) or a :class:`~mmac.Friction`.
        noise, delay: what the controller measures (``method="sampled"`` only): the true
            q, q̇ ``delay`` ticks late plus seeded Gaussian :class:`~mmac.Noise` (or a dict
            q, dq, seed). The result records the true state; the measured one is the
            signals ``q_measured``, ``dq_measured``.
        plant: the engine integrating the plant, ``"pinocchio"`` or ``"mujoco"`` (the same
            URDF in MuJoCo, ``pip install "mmac[mujoco]"``; ``method="sampled"`` only;
            docs/mujoco.md).

    Raises:
        Diverged: a non-finite or exploding state, a near-singular D̂_(i) or an
            implausible plant acceleration (see :data:`LIMITS`); names the time, the
            signal and the model. Its ``partial`` result holds everything up to the
            failure (and was saved).
        SimulationError: the run could not go on for another reason (same ``partial``).
    """
    if not isinstance(robot, Robot):
        raise ConfigurationError(f"robot must be a mmac Robot (the plant), got {type(robot).__name__}")
    if not isinstance(controller, Controller):
        raise ConfigurationError(f"controller must be a mmac.Controller, got {type(controller).__name__}")
    if robot.nv != controller.nv:
        raise ConfigurationError(f"plant has nv={robot.nv} but the controller was built for nv={controller.nv}")
    if method not in METHODS:
        raise ConfigurationError(unknown_name("method", method, METHODS))
    if plant not in ENGINES:
        raise ConfigurationError(unknown_name("plant (engine)", plant, ENGINES))
    t_final, dt, steps = check_horizon(t_final, dt)
    phases = PlantPhases(robot, events, dt, steps) if events else None
    friction = friction_of(friction, robot)
    tau_f = None if friction is None else friction.torque(robot.nv)
    sensor = Sensor(noise, delay, robot.nv) if (noise is not None or delay) else None
    if method == "rk4" and sensor is not None:
        raise ConfigurationError("noise and delay act on the measurements of a sampled loop: use method=\"sampled\" "
                                 "(the rk4 method evaluates the law on the plant's own state inside each step)")
    if method == "rk4" and plant != "pinocchio":
        raise ConfigurationError(f"plant={plant!r} is driven through the controller's update() at dt: use method=\"sampled\"")
    if abs(dt - controller.dt) > 1e-12 * dt:
        raise ConfigurationError(f"dt={dt:g} differs from the controller's control period dt={controller.dt:g}")
    substeps = check_scalar(substeps, "substeps", positive=True, integer=True)
    q = check_vector(q0, robot.nv, "q0")
    dq = check_vector(dq0, robot.nv, "dq0")
    if save_path is not None and not isinstance(save_path, (str, os.PathLike)):
        raise ConfigurationError(f"save_path: expected a file path (str or Path), got {type(save_path).__name__} {save_path!r}")
    every = max(1, steps // 100)  # progress reports
    record_every = check_scalar(record_every, "record_every", positive=True, integer=True)
    _check_memory(controller, steps, record_every)
    controller.reset(trajectory=trajectory)
    if controller.trajectory is None:
        raise ConfigurationError("trajectory: expected a callable t -> (q_d, dq_d, ddq_d), got None (and the controller has none bound)")
    rec = _Recorder(robot, controller, record_every, steps, phases)
    extra = info
    if extra is not None and not isinstance(extra, dict):
        raise ConfigurationError(f"info: expected a dict of extra result entries, got {type(extra).__name__}")
    info = {"method": method, "dt": dt, "t_final": steps * dt, "substeps": int(substeps), "plant": robot.name,
            "robot": {"name": robot.name, "urdf": None if robot.urdf_path is None else str(robot.urdf_path),
                      "locked_joints": list(robot.locked_joints)},
            "controller": type(controller).__name__, "N": int(controller.N)}
    if record_every > 1:
        info["record_every"] = int(record_every)
    if method == "sampled" and controller.state_size:
        info["integrator"] = controller.integrator  # how update() advanced the state (Controller.integrator)
    if phases is not None:
        info["events"] = [dict(e) for e in phases.records]
    if friction is not None:
        info["friction"] = friction.describe(robot.nv)
    if sensor is not None:
        info["sensor"] = sensor.describe()
    if plant != "pinocchio":
        info["engine"] = plant
    if extra:
        info.update(dict(extra))

    def fail(reason: str, exc: BaseException | None = None, *, signal=None, model=None, t=None):
        partial = rec.result(dict(info, status=f"failed: {reason}"))
        where = ""
        if save_path is not None:
            partial.save(save_path)
            where = f"; the partial result is saved at {save_path}"
        when = t if t is not None else (partial.t[-1] if partial.t.size else 0.0)
        message = f"simulation stopped at t={when:g}: {reason}{where}"
        if signal is None:
            raise SimulationError(message, partial) from exc
        message += controller.failure_hint(rec.rows["x"][-1] if rec.rows["x"] else controller.initial_state())
        raise Diverged(message, partial, t=when, signal=signal, model=model) from exc

    guard = Guard(controller, fail)
    limit = None
    if saturate:
        limit = np.asarray(robot.model.effortLimit, dtype=float).copy()
        if not (limit.shape == (robot.nv,) and np.all(np.isfinite(limit)) and np.all(limit > 0)):
            raise ConfigurationError(f"saturate=True needs positive finite effort limits in the URDF of {robot.name!r}, got {limit}")
        info["saturation"] = {"limits": limit.tolist(), "ticks": 0, "first_t": None, "intervals": []}

    try:
        # numpy's floating-point warnings are not shown: a NaN or an overflow is caught by
        # the guard at the tick and reported as Diverged, naming the signal and the model
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            if method == "sampled":
                controller.torque_limit = limit
                engine = _engine(plant, robot, dt, int(substeps), tau_f, friction)
                split = controller.state_size > 0 and controller.integrator == "rk4" and controller.max_substeps > 1
                if split:
                    info["split_ticks"] = 0
                starts = {} if phases is None else dict(zip(phases.ticks[1:], phases.robots[1:]))
                if phases is not None and phases.robots[0] is not robot:  # an event at t = 0
                    engine.set_plant(phases.robots[0])
                for k in range(steps + 1):
                    t = k * dt
                    if k in starts:
                        engine.set_plant(starts[k])
                    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                        fail(f"non-finite plant state q = {q}, dq = {dq}", signal="q", t=t)
                    mq, mdq = (q, dq) if sensor is None else sensor.measure(q, dq)
                    try:
                        u = controller.update(t, mq, mdq)
                    except Diverged as exc:  # a non-finite torque: stopped with the partial result
                        fail(str(exc), exc, signal=exc.signal, model=exc.model, t=t)
                    if split:  # the ticks whose RK4 update was split (Controller.max_substeps)
                        info["split_ticks"] = controller.loop.split_ticks
                    ddq = engine.acceleration(q, dq, u)  # unchecked: NaN -> the guard
                    x = controller.loop.x
                    guard.check(t, q, dq, u, x, ddq)
                    if rec.due(k):
                        rec.record(t, q, dq, u, controller.active_model, x.copy(), controller.record(), k,
                                   None if sensor is None else (mq, mdq))
                    _count_saturation(info, limit, controller, t, (k - 1) * dt)
                    if progress is not None and (k % every == 0 or k == steps):
                        progress(t, steps * dt)
                    if k < steps:
                        q, dq = engine.step(q, dq, u)
            else:
                controller.torque_limit = limit
                _run_rk4(robot, controller, rec, guard, q, dq, steps, dt, info, limit, progress=progress, every=every,
                         phases=phases, friction=tau_f)
    except SimulationError:
        raise
    except (np.linalg.LinAlgError, FloatingPointError, ValueError, RuntimeError) as exc:
        fail(f"{type(exc).__name__}: {exc}", exc)
    except KeyboardInterrupt:
        if save_path is not None and rec.rows["t"]:
            rec.result(dict(info, status="interrupted")).save(save_path)
        raise
    finally:
        controller.torque_limit = None
    result = rec.result(dict(info, status="complete"))
    if save_path is not None:
        result.save(save_path)
    return result


def recording_bytes(controller: Controller, instants: int) -> int:
    """An estimate of the memory a run that records ``instants`` control instants needs,
    at its peak (the recorded rows, then the result's arrays made from them)."""
    n, nx = controller.nv, controller.state_size
    extra = sum(int(np.prod(s.shape)) for s in controller.signal_specs)
    rows = 8 * (3 * n + nx + extra) + 112 * 6 + 200  # per instant: arrays, their headers, the lists
    arrays = 2 * 8 * (4 * n + nx + 2 * extra + 2)  # the result's arrays and their intermediate copies
    return instants * (rows + arrays)


def _available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux: MemAvailable), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _check_memory(controller: Controller, steps: int, every: int) -> None:
    """Refuse a run whose recording cannot fit in memory, saying what it needs."""
    instants = steps // every + 2
    need = recording_bytes(controller, instants)
    have = _available_memory()
    if have is not None and need > 0.8 * have:
        per = recording_bytes(controller, 1)
        k = int(np.ceil(need / (0.5 * have))) * every
        raise ConfigurationError(
            f"this run would record {instants} control instants of about {per} bytes each, {need / 2**30:.3g} GiB in all, "
            f"more than the {have / 2**30:.3g} GiB of memory available: record fewer with record_every={k} "
            f"(or a shorter t_final)"
        )


def check_horizon(t_final, dt) -> tuple[float, float, int]:
    """(t_final, dt, steps) of a run, checked: both positive and finite, and between one
    and 2^62 steps of dt (``steps = round(t_final / dt)``)."""
    t_final = check_scalar(t_final, "t_final", positive=True)
    dt = check_scalar(dt, "dt", positive=True)
    if not (t_final / dt < 2**62 and round(t_final / dt) >= 1):
        raise ConfigurationError(
            f"t_final: expected between one and 2^62 control periods dt={dt:g}, got t_final={t_final:g} "
            f"(t_final / dt = {t_final / dt:.3g})"
        )
    return t_final, dt, round(t_final / dt)


def _count_saturation(info, limit, controller, t, t_prev):
    """Record a tick at which the torque limit clipped u: the count, the first time and
    the intervals [t_start, t_end] of consecutive saturated ticks."""
    if limit is not None and controller.saturated:
        sat = info["saturation"]
        sat["ticks"] += 1
        if sat["first_t"] is None:
            sat["first_t"] = t
        spans = sat["intervals"]
        if spans and spans[-1][1] == t_prev:  # the last interval ended at the previous tick
            spans[-1][1] = t
        else:
            spans.append([t, t])


#: Projection events located per RK4 step at most (then the step ends with a clip).
MAX_EVENTS = 8


def _rk4(F, t, y, h, k1):
    """One classical RK4 step of the joint state y = [q, q̇, x] over [t, t + h];
    ``k1`` = F(t, y)."""
    hh = 0.5 * h
    k2 = F(t + hh, _axpy(y, hh, k1))[0]
    k3 = F(t + hh, _axpy(y, hh, k2))[0]
    k4 = F(t + h, _axpy(y, h, k3))[0]
    return _rk4_sum(y, h, k1, k2, k3, k4)


@njit(cache=True, error_model="numpy")
def _axpy(y, a, k):
    """y + a k (an RK stage; compiled: the arrays are small and there are 80 000 a run)."""
    return y + a * k


@njit(cache=True, error_model="numpy")
def _rk4_sum(y, h, k1, k2, k3, k4):
    """y + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    out = np.empty_like(y)
    c = h / 6
    for i in range(y.shape[0]):
        out[i] = y[i] + c * (k1[i] + 2 * (k2[i] + k3[i]) + k4[i])
    return out


@njit(cache=True, error_model="numpy")
def _crosses(y, yn, lo, hi):
    """Whether a component free at y (strictly inside (lo, hi)) is past a bound at yn."""
    for i in range(y.shape[0]):
        if lo[i] < y[i] < hi[i] and (yn[i] < lo[i] or yn[i] > hi[i]):
            return True
    return False


def _step_with_events(F, t, y, h, k1, lo, hi, clip):
    """RK4 over [t, t + h] that stops at projection events (docs/conventions.md#projection-events).

    The projected right-hand side (3.36) switches when a free estimate reaches its
    bound; a step across that instant is only first-order accurate. So a trial step
    that carries a free component past its bound is redone in two parts: up to the
    crossing (located from the trial step), where the component is set onto its bound
    (it is then blocked), and the rest of the step. ``lo``, ``hi`` bound y (±inf
    where free); ``clip`` clips y in place.
    """
    for _ in range(MAX_EVENTS):
        yn = _rk4(F, t, y, h, k1)
        if not _crosses(y, yn, lo, hi):
            break
        free = (y > lo) & (y < hi)
        below, above = free & (yn < lo), free & (yn > hi)
        crossing = below | above
        bound = np.where(below, lo, hi)
        frac = np.where(crossing, (bound - y) / np.where(crossing, yn - y, 1.0), 1.0)
        h1 = h * float(frac.min())
        if h1 <= 1e-9 * h:  # already on the bound: blocked from here
            y = y.copy()
            first = crossing & (frac <= 1e-9)
            y[first] = bound[first]
            k1 = F(t, y)[0]
            continue
        y1 = _rk4(F, t, y, h1, k1)
        # components that reached their bound up to the location error are put onto it
        arrived = crossing & ((np.abs(y1 - bound) <= 1e-3 * np.abs(yn - y) + 1e-12 * np.abs(bound)) | (y1 <= lo) | (y1 >= hi))
        y1[arrived] = bound[arrived]
        y = clip(y1)
        t, h = t + h1, h - h1
        k1 = F(t, y)[0]
    return clip(yn)


def _run_rk4(robot, controller, rec, guard, q, dq, steps, dt, info, limit, *, progress=None, every=1, phases=None,
             friction=None):
    """Joint RK4 of plant and controller states, the decisions held over each step,
    projection events located inside steps (see module doc). A plant event swaps the
    plant at its tick, between two steps; ``friction`` is τ_f(q̇) or None."""
    n = robot.nv
    x = controller.initial_state()
    # bounds of the joint state y = [q, q̇, x]: the clip box and the event bounds
    lo, hi = np.full(2 * n + x.size, -np.inf), np.full(2 * n + x.size, np.inf)
    clip_lo = lo.copy()
    box, events = controller.state_bounds(), controller.event_bounds()
    if box is not None:
        clip_lo[2 * n :], hi[2 * n :] = box
    if events is not None:
        lo[2 * n :], hi[2 * n :] = events

    project = controller.project_state  # beyond the box (docs/physical.md): in place, on x

    def clip(y):
        np.maximum(y, clip_lo, out=y)
        np.minimum(y, hi, out=y)
        project(y[2 * n :])
        return y

    model, data, configuration = robot.model, robot.data, robot.configuration
    aba, evaluate = pin.aba, controller.evaluate
    plain_q = robot.model.nq == n  # Pinocchio's q is q itself (no continuous joints)
    size = 2 * n + x.size

    def F(t, y):
        """ẏ at (t, y) with the decisions held, and the torque there."""
        dy = np.empty(size)
        q, dq = y[:n], y[n : 2 * n]
        u, _ = evaluate(t, q, dq, y[2 * n :], clip=True, out=(np.empty(n), dy[2 * n :]))
        dy[:n] = dq
        tau = u if friction is None else u - friction(dq)
        dy[n : 2 * n] = aba(model, data, q if plain_q else configuration(q), dq, tau)
        return dy, u

    starts = {} if phases is None else dict(zip(phases.ticks[1:], phases.robots[1:]))
    if phases is not None:
        model, data = phases.robots[0].model, phases.robots[0].data

    y = np.concatenate((q, dq, x))
    dx = dx_prev = None
    for k in range(steps + 1):
        t = k * dt
        if k in starts:  # a plant event: the new plant from this tick on
            model, data = starts[k].model, starts[k].data
        q, dq, x = y[:n], y[n : 2 * n], y[2 * n :]
        controller.decide(k, t, x)
        k1, u = F(t, y)
        dx_prev, dx = dx, k1[2 * n :]
        guard.check(t, q, dq, u, x, k1[n : 2 * n])
        if rec.due(k):
            rec.record(t, q, dq, u, controller.active_model, x, controller.record(), k)
        _count_saturation(info, limit, controller, t, (k - 1) * dt)
        if progress is not None and (k % every == 0 or k == steps):
            progress(t, steps * dt)
        if k == steps:
            break
        y = _step_with_events(F, t, y, dt, k1, lo, hi, clip)
    # the controller is left as update() would leave it, so a real-time loop can go on
    controller.resume(t=steps * dt, tick=steps, x=y[2 * n :], u=u, dx=dx, dx_prev=dx_prev, q=y[:n], dq=y[n : 2 * n])


__all__ = ["ENGINES", "LIMITS", "METHODS", "simulate"]
