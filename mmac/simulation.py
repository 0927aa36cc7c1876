"""Closed-loop simulation with the Pinocchio plant.

Two integration methods, both with switching decided at the control instants
t_k = k·dt (integer ticks):

- ``method="rk4"`` (default): the continuous-time closed loop of the thesis. The
  plant (q, q̇) and every continuous controller state (ŝ_(i), θ_(i), θ_D(i), θ_C(i),
  J_(i)) are integrated together by classical fixed-step RK4 with step dt, the
  control law evaluated at every stage. Projection (3.36) acts inside every stage
  (a component at or past a bound with g pushing outward is frozen) and the
  estimates are clipped to their boxes after every step. σ is held over a step.
- ``method="sampled"``: the real-time loop, exactly what hardware would run:
  each instant calls ``controller.update(t_k, q_k, q̇_k)``; the torque is held over
  [t_k, t_{k+1}) while the plant is integrated by RK4 with ``substeps`` steps.

Both converge as dt → 0 (RK4: fourth order where smooth, lower at projection
events and switches; sampled: first order, from the zero-order hold); the tests
measure it.
"""

from __future__ import annotations

import numpy as np

from .controller import AdaptiveController, _Base
from .errors import ConfigurationError, MmacError, ParametrizationError, SimulationError, check_vector
from .results import SimulationResult
from .robot import Robot

METHODS = ("rk4", "sampled")


class _Recorder:
    """Collects the per-tick arrays, and the Lyapunov functions with the plant's truth."""

    def __init__(self, plant: Robot, controller: _Base):
        self.plant = plant
        self.c = controller
        self.rows: dict[str, list] = {k: [] for k in ("t", "q", "dq", "e", "u", "sigma", "J", "theta", "theta_D", "theta_C", "s_hat", "s_tilde", "V")}
        self.truth = None
        self.truth_note = None
        if isinstance(controller, AdaptiveController):
            try:
                self.truth = controller.par.thetas_of(plant.dynamic_parameters())
            except (ParametrizationError, MmacError) as exc:
                self.truth_note = f"V not evaluated: {exc}"
            self.Gi = np.linalg.inv(controller.Gamma) if controller.par.m else controller.Gamma
            self.GDi = np.linalg.inv(controller.Gamma_D) if controller.par.m_D else controller.Gamma_D
            self.GCi = np.linalg.inv(controller.Gamma_C) if controller.par.m_C else controller.Gamma_C

    def lyapunov(self, q, s_tilde, theta, theta_D, theta_C) -> np.ndarray:
        """V_(i) of (3.22)/(4.18): ½(s̃ᵀ D s̃ + θ̃_Dᵀ Γ_D⁻¹ θ̃_D + θ̃_Cᵀ Γ_C⁻¹ θ̃_C + θ̃ᵀ Γ⁻¹ θ̃),
        with the plant's D(q) and true parameters."""
        if self.truth is None:
            return np.full(s_tilde.shape[0], np.nan)
        th, thD, thC = self.truth
        D = self.plant.mass_matrix(q)
        dt_, dD, dC = theta - th, theta_D - thD, theta_C - thC

        def quad(M, x):
            return np.einsum("ni,nij,nj->n", x, M, x)

        return 0.5 * (np.einsum("ni,ij,nj->n", s_tilde, D, s_tilde) + quad(self.GDi, dD) + quad(self.GCi, dC) + quad(self.Gi, dt_))

    def record(self, t, q, dq, u, sigma, x, s_tilde):
        c = self.c
        e = c.signals(t, q, dq)[0]
        r = self.rows
        r["t"].append(t)
        r["q"].append(q.copy())
        r["dq"].append(dq.copy())
        r["e"].append(e)
        r["u"].append(np.array(u, dtype=float))
        r["sigma"].append(sigma)
        if isinstance(c, AdaptiveController):
            s_hat, theta, theta_D, theta_C, J = (a.copy() for a in c.unpack(x))
            V = self.lyapunov(q, s_tilde, theta, theta_D, theta_C)
        else:
            n = c.nv
            s_hat = np.zeros((0, n))
            theta, theta_D, theta_C = (np.zeros((0, k)) for k in (c.par.m, c.par.m_D, c.par.m_C))
            J = V = np.zeros(0)
        for key, val in (("J", J), ("theta", theta), ("theta_D", theta_D), ("theta_C", theta_C), ("s_hat", s_hat), ("s_tilde", np.array(s_tilde)), ("V", V)):
            r[key].append(val)

    def result(self, info: dict) -> SimulationResult:
        r = self.rows
        nv = self.c.nv
        N = getattr(self.c, "N", 0)
        par = self.c.par

        def arr(key, shape):
            return np.array(r[key], dtype=float).reshape((len(r["t"]),) + shape)

        switches = [
            {"t": s.t, "tick": s.tick, "from_model": s.from_model, "to_model": s.to_model, "J": list(s.J)}
            for s in getattr(self.c, "_switches", [])
        ]
        if self.truth_note:
            info = dict(info, V_note=self.truth_note)
        return SimulationResult(
            t=np.array(r["t"], dtype=float),
            q=arr("q", (nv,)),
            dq=arr("dq", (nv,)),
            e=arr("e", (nv,)),
            u=arr("u", (nv,)),
            sigma=np.array(r["sigma"], dtype=int),
            J=arr("J", (N,)),
            theta=arr("theta", (N, par.m)),
            theta_D=arr("theta_D", (N, par.m_D)),
            theta_C=arr("theta_C", (N, par.m_C)),
            s_hat=arr("s_hat", (N, nv)),
            s_tilde=arr("s_tilde", (N, nv)),
            V=arr("V", (N,)),
            switches=switches,
            info=info,
        )


def _rk4_plant(plant: Robot, q, dq, u, h: float, substeps: int):
    """RK4 of the plant q̈ = FD(q, q̇, u) with u held, ``substeps`` steps over h."""
    hs = h / substeps
    for _ in range(substeps):
        a1 = plant.forward_dynamics(q, dq, u)
        q2, v2 = q + 0.5 * hs * dq, dq + 0.5 * hs * a1
        a2 = plant.forward_dynamics(q2, v2, u)
        q3, v3 = q + 0.5 * hs * v2, dq + 0.5 * hs * a2
        a3 = plant.forward_dynamics(q3, v3, u)
        q4, v4 = q + hs * v3, dq + hs * a3
        a4 = plant.forward_dynamics(q4, v4, u)
        q = q + hs / 6 * (dq + 2 * v2 + 2 * v3 + v4)
        dq = dq + hs / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return q, dq


def simulate(
    robot: Robot,
    controller: _Base,
    trajectory,
    q0,
    dq0,
    *,
    t_final: float,
    dt: float,
    method: str = "rk4",
    substeps: int = 1,
    save_path=None,
) -> SimulationResult:
    """Run ``controller`` on the plant ``robot`` along ``trajectory``.

    Args:
        robot: the plant. It may differ from the controller's model
            (``controller.par.robot``), e.g. ``robot.with_payload(...)``.
        controller: an :class:`~mmac.controller.AdaptiveController` or
            :class:`~mmac.controller.NominalController`; it is reset and left in its
            final state.
        trajectory: ``t -> (q_d, q̇_d, q̈_d)``.
        q0, dq0: initial plant state.
        t_final: end time; the run has round(t_final / dt) steps.
        dt: control period (must equal ``controller.dt``) and RK4 step.
        method: ``"rk4"`` or ``"sampled"`` (see the module doc).
        substeps: plant RK4 steps per control period (``"sampled"`` only).
        save_path: if given, the result is saved there (``.npz`` + ``.json``), also
            when the run fails part-way.

    Raises:
        SimulationError: the run could not go on (e.g. non-finite state); its
            ``partial`` result holds everything up to the failure (and was saved).
    """
    if not isinstance(robot, Robot):
        raise ConfigurationError(f"robot must be a mmac Robot (the plant), got {type(robot).__name__}")
    if not isinstance(controller, _Base):
        raise ConfigurationError(f"controller must be a mmac controller, got {type(controller).__name__}")
    if robot.nv != controller.nv:
        raise ConfigurationError(f"plant has nv={robot.nv} but the controller was built for nv={controller.nv}")
    if method not in METHODS:
        raise ConfigurationError(f"method must be one of {METHODS}, got {method!r}")
    if not (np.isfinite(t_final) and t_final > 0):
        raise ConfigurationError(f"t_final must be positive, got {t_final}")
    if abs(dt - controller.dt) > 1e-12 * dt:
        raise ConfigurationError(f"dt={dt:g} differs from the controller's control period dt={controller.dt:g}")
    if int(substeps) < 1:
        raise ConfigurationError(f"substeps must be ≥ 1, got {substeps}")
    q = check_vector(q0, robot.nv, "q0")
    dq = check_vector(dq0, robot.nv, "dq0")
    steps = int(round(t_final / dt))
    controller.reset(trajectory=trajectory)
    rec = _Recorder(robot, controller)
    info = {"method": method, "dt": dt, "t_final": steps * dt, "substeps": int(substeps), "plant": robot.name,
            "robot": {"name": robot.name, "urdf": None if robot.urdf_path is None else str(robot.urdf_path),
                      "locked_joints": list(robot.locked_joints)},
            "controller": type(controller).__name__, "N": getattr(controller, "N", 0)}

    def fail(reason: str, exc: BaseException | None = None):
        partial = rec.result(dict(info, status=f"failed: {reason}"))
        where = ""
        if save_path is not None:
            partial.save(save_path)
            where = f"; the partial result is saved at {save_path}"
        raise SimulationError(f"simulation stopped at t={partial.t[-1] if partial.t.size else 0.0:g}: {reason}{where}", partial) from exc

    try:
        if method == "sampled":
            for k in range(steps + 1):
                t = k * dt
                u = controller.update(t, q, dq)
                rec.record(t, q, dq, u, controller._sigma, controller._x, controller._s_tilde)
                if not (np.all(np.isfinite(u)) and np.all(np.isfinite(controller._x))):
                    fail("non-finite torque or controller state")
                if k < steps:
                    q, dq = _rk4_plant(robot, q, dq, u, dt, int(substeps))
                    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                        fail("non-finite plant state")
        else:
            _run_rk4(robot, controller, rec, q, dq, steps, dt, fail)
    except SimulationError:
        raise
    except (np.linalg.LinAlgError, FloatingPointError, ValueError, RuntimeError) as exc:
        fail(f"{type(exc).__name__}: {exc}", exc)
    except KeyboardInterrupt:
        if save_path is not None and rec.rows["t"]:
            rec.result(dict(info, status="interrupted")).save(save_path)
        raise
    result = rec.result(dict(info, status="complete"))
    if save_path is not None:
        result.save(save_path)
    return result


def _run_rk4(robot, controller, rec, q, dq, steps, dt, fail):
    """Joint RK4 of plant and controller states, σ held over each step (see module doc)."""
    x = controller.initial_state()
    clip = controller.clip

    def F(t, q, dq, x, sigma):
        u, dx, s_tilde = controller.rhs(t, q, dq, clip(x), sigma)
        return robot.forward_dynamics(q, dq, u), dx, u, s_tilde

    for k in range(steps + 1):
        t = k * dt
        controller._x = x
        controller._tick, controller._t = k, t
        controller.decide(k, t)
        sigma = controller._sigma
        a1, x1, u, s_tilde = F(t, q, dq, x, sigma)
        # the controller is left as update() would leave it, so a real-time loop can go on
        controller._u, controller._s_tilde, controller._f = u, s_tilde, x1
        rec.record(t, q, dq, u, sigma, x, s_tilde)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(a1)) and np.all(np.isfinite(x1))):
            fail("non-finite torque, acceleration or controller state")
        if k == steps:
            break
        h = dt
        q2, v2, xs2 = q + 0.5 * h * dq, dq + 0.5 * h * a1, x + 0.5 * h * x1
        a2, x2, _, _ = F(t + 0.5 * h, q2, v2, xs2, sigma)
        q3, v3, xs3 = q + 0.5 * h * v2, dq + 0.5 * h * a2, x + 0.5 * h * x2
        a3, x3, _, _ = F(t + 0.5 * h, q3, v3, xs3, sigma)
        q4, v4, xs4 = q + h * v3, dq + h * a3, x + h * x3
        a4, x4, _, _ = F(t + h, q4, v4, xs4, sigma)
        q = q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4)
        dq = dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        x = clip(x + h / 6 * (x1 + 2 * x2 + 2 * x3 + x4))
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            controller._x = x
            fail("non-finite plant state")
    controller._x = x


__all__ = ["simulate", "METHODS"]
