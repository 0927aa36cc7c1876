"""Simulation: agreement of update() and simulate, step refinement, results, failures."""

import json

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac.control import AdaptiveController, AdaptiveModel
from mmac.results import CORE, LEGACY_SIGNALS, load_result

ARRAYS = CORE + LEGACY_SIGNALS  # the arrays of a thesis-scheme result
from mmac.simulation import simulate


@pytest.fixture(scope="module")
def robot():
    return mmac.load_robot("thesis_2link")


def _rk4_plant(robot, q, dq, u, h):
    f = robot.forward_dynamics
    a1 = f(q, dq, u)
    a2 = f(q + h / 2 * dq, dq + h / 2 * a1, u)
    a3 = f(q + h / 2 * (dq + h / 2 * a1), dq + h / 2 * a2, u)
    a4 = f(q + h * (dq + h / 2 * a2), dq + h * a3, u)
    v2, v3, v4 = dq + h / 2 * a1, dq + h / 2 * a2, dq + h * a3
    return q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4), dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


def test_update_loop_and_simulate_give_the_same_trajectory(robot):
    """A hand-written real-time loop (update() + an independent RK4 plant) equals
    simulate(method="sampled") to round-off, switches included."""
    dt, T = 2e-3, 1.5
    ctrl = th.controller("I", "multiple", robot=robot, dt=dt)
    res = simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=T, dt=dt, method="sampled")
    loop = th.controller("I", "multiple", robot=robot, dt=dt)
    q, dq = th.Q0.copy(), th.DQ0.copy()
    qs, us, sig = [], [], []
    for k in range(int(round(T / dt)) + 1):
        u = loop.update(k * dt, q, dq)
        qs.append(q), us.append(u), sig.append(loop.state.sigma)
        q, dq = _rk4_plant(robot, q, dq, u, dt)
    np.testing.assert_allclose(np.array(qs), res.q, atol=1e-12)
    np.testing.assert_allclose(np.array(us), res.u, atol=1e-10)
    np.testing.assert_array_equal(sig, res.sigma)
    assert [s.tick for s in loop.state.switches] == [s["tick"] for s in res.switches] == [250]
    np.testing.assert_allclose(loop.state.theta, res.theta[-1], atol=1e-12)


def test_sampled_converges_to_continuous_rk4(robot):
    """The zero-order-hold loop tends to the continuous-time loop as dt -> 0.

    Measured (Case I, single, 2 s) with update()'s two-step Adams–Bashforth rule:
    0.14, 0.023, 0.0071 rad at dt = 2, 1, 0.5 ms (the trapezoidal rule it replaced:
    0.17, 0.066, 0.013). The gap is large because the closed loop has a fast mode (D̂
    at its lower bounds makes D̂⁻¹ large), which the held torque perturbs; see README
    "Integration".
    """
    T = 2.0
    ref = th.run("I", "single", t_final=T, dt=5e-4)
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):
        s = th.run("I", "single", t_final=T, dt=dt, method="sampled")
        step = int(round(dt / 5e-4))
        errs.append(np.abs(s.q - ref.q[::step]).max())
    assert errs[1] < errs[0] / 2 and errs[2] < errs[1] / 2, errs
    assert errs[2] < 2e-2, errs


@pytest.mark.slow
@pytest.mark.parametrize("case", ["I", "II"])
def test_step_refinement_multiple_model(case):
    """RK4 with projection and switching: halving dt changes q by less than the stated
    accuracy (1e-4 rad at dt = 1e-3, README), and the differences shrink."""
    runs = {dt: th.run(case, "multiple", t_final=10.0, dt=dt) for dt in (2e-3, 1e-3, 5e-4)}
    d1 = np.abs(runs[2e-3].q - runs[1e-3].q[::2]).max()
    d2 = np.abs(runs[1e-3].q - runs[5e-4].q[::2]).max()
    # measured: Case I 1.9e-4 -> 2.8e-5; Case II 2.6e-5 -> 2.5e-5 (first order at the
    # projection events, where θ_D hits or leaves a bound inside a step)
    assert d2 < 1e-4, (d1, d2)
    assert d2 <= d1, (d1, d2)
    assert all([(s["from_model"], s["to_model"]) for s in r.switches] == [(0, 2)] for r in runs.values())


def test_step_refinement_single_model_short():
    a = th.run("II", "single", t_final=3.0, dt=2e-3)
    b = th.run("II", "single", t_final=3.0, dt=1e-3)
    c = th.run("II", "single", t_final=3.0, dt=5e-4)
    d1 = np.abs(a.q - b.q[::2]).max()
    d2 = np.abs(b.q - c.q[::2]).max()
    assert d2 < 1e-5 and d2 < d1 / 4


def test_result_arrays_metrics_and_save_load(robot, tmp_path):
    res = th.run("I", "multiple", t_final=1.0, dt=2e-3)
    K = res.t.size
    assert K == 501
    assert res.q.shape == res.e.shape == res.u.shape == (K, 2)
    assert res.J.shape == res.V.shape == (K, 3)
    assert res.theta.shape == (K, 3, 5) and res.theta_D.shape == (K, 3, 3) and res.theta_C.shape == (K, 3, 1)
    assert res.s_hat.shape == res.s_tilde.shape == (K, 3, 2)
    np.testing.assert_allclose(res.s_hat[0], np.ones((3, 2)))
    np.testing.assert_allclose(res.J[0], 0.0)
    np.testing.assert_allclose(res.e, res.q - np.array([np.pi, np.pi / 2]))
    m = res.metrics()
    assert m["switches"][0]["t"] == pytest.approx(0.5) and m["switches"][0]["to_model"] == 2
    assert m["status"] == "complete"
    # metric definitions
    err = np.abs(res.e).max(axis=1)
    tc = res.convergence_time(1.0)
    assert tc is not None and np.all(err[res.t >= tc] <= 1.0) and err[res.t < tc][-1] > 1.0
    assert res.convergence_time(1e-9) is None
    assert res.convergence_time(10.0) == 0.0
    np.testing.assert_allclose(res.ise(), np.trapezoid(res.e**2, res.t, axis=0))
    np.testing.assert_allclose(m["peak_abs_u"], np.abs(res.u).max(axis=0))
    npz, js = res.save(tmp_path / "run1")
    assert npz.name == "run1.npz" and js.name == "run1.json"
    with np.load(npz) as data:
        assert set(ARRAYS) <= set(data.files)
    meta = json.loads(js.read_text())
    assert meta["metrics"]["convergence_time"]["0.05"] == m["convergence_time"]["0.05"]
    back = load_result(tmp_path / "run1.npz")
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.switches == m["switches"] and back.info["case"] == "I"
    with pytest.raises(mmac.MmacError, match="no such result"):
        load_result(tmp_path / "missing")


def test_plant_with_payload_differs_from_model(robot):
    """A plant with a payload: the controller still uses the URDF model; V is evaluated
    with the plant's own parameters (a payload on link2 stays in the thesis class)."""
    plant = robot.with_payload(1.0, com=(0.26, 0.0, 0.0))
    assert plant.dynamic_parameters()[10] > robot.dynamic_parameters()[10]
    ctrl = th.controller("II", "single", robot=robot, dt=2e-3)
    a = simulate(plant, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=2.0, dt=2e-3)
    b = th.run("II", "single", t_final=2.0, dt=2e-3)
    assert np.abs(a.q - b.q).max() > 1e-2
    assert np.all(np.isfinite(a.V))
    assert np.max(np.diff(a.V[:, 0])) <= 1e-9 * a.V[0, 0]


def test_failure_keeps_and_saves_partial_result(robot, tmp_path):
    """A trajectory that turns non-finite at t = 0.5 s stops the run with a
    SimulationError whose partial result (also saved) holds every tick before it."""
    base = th.trajectory("II")

    def traj(t):
        qd, dqd, ddqd = base(t)
        return (qd * np.nan if t > 0.5 else qd), dqd, ddqd

    ctrl = th.controller("II", "multiple", robot=robot, dt=2e-3)
    with pytest.raises(mmac.SimulationError) as info:
        simulate(robot, ctrl, traj, th.Q0, th.DQ0, t_final=2.0, dt=2e-3, save_path=tmp_path / "failed")
    partial = info.value.partial
    assert partial.t.size == 251 and partial.t[-1] == pytest.approx(0.5)
    assert partial.info["status"].startswith("failed") and "q_d" in partial.info["status"]
    assert np.all(np.isfinite(partial.q)) and partial.switches[0]["tick"] == 250
    back = load_result(tmp_path / "failed")
    np.testing.assert_array_equal(back.q, partial.q)
    assert str(tmp_path / "failed") in str(info.value)


def test_singular_inertia_estimate_is_a_named_failure(robot):
    """Without projection nothing keeps D̂ invertible: θ_D = 0 fails at once, clearly."""
    par = th.parametrization(robot)
    ctrl = AdaptiveController(par, [AdaptiveModel(par.theta, np.zeros(3), par.theta_C)], dt=2e-3, trajectory=th.trajectory("I"))
    with pytest.raises(mmac.Diverged, match="Singular|singular") as info:
        simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=1.0, dt=2e-3)
    assert info.value.partial.t.size == 0
    assert (info.value.signal, info.value.model, info.value.t) == ("D_hat", 0, 0.0)
    assert "model 1" in str(info.value)


def test_absurd_gains_diverge_and_the_partial_result_reloads(robot, tmp_path):
    """A deliberately unstable run (Γ = 1e6, K0 = 50) stops with Diverged naming the time
    and the signal; the partial result was saved and reloads into equal arrays."""
    par = th.parametrization(robot)
    model = AdaptiveModel(0.5 * par.theta, th.MODELS[3][1], par.theta_C, s_hat=th.S_HAT0, K0=50.0, Lambda1=0.8, Gamma=1e6)
    ctrl = AdaptiveController(par, [model], theta_D_bounds=th.THETA_D_BOUNDS, dt=1e-3, trajectory=th.trajectory("II"))
    path = tmp_path / "unstable"
    with pytest.raises(mmac.Diverged) as info:
        simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=5.0, dt=1e-3, save_path=path)
    err = info.value
    assert err.signal in ("dq", "ddq", "q", "u") and err.model == 0 and err.t > 0
    assert f"t={err.t:g}" in str(err) and "model 1 applied" in str(err) and str(path) in str(err)
    back = load_result(path)
    assert back.info["status"].startswith("failed") and back.t.size == err.partial.t.size >= 1
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(err.partial, name))
    assert np.all(np.isfinite(back.q))  # what was kept is the run up to the last sane tick


def test_exploding_controller_state_names_the_estimate_and_model(robot, monkeypatch):
    """Beyond LIMITS["state"] an estimate counts as diverged: the message names it and its model."""
    import mmac.simulation as sim

    monkeypatch.setitem(sim.LIMITS, "state", 10.0)
    ctrl = th.controller("I", "multiple", robot=robot, dt=1e-3)
    with pytest.raises(mmac.Diverged) as info:
        simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=1.0, dt=1e-3)
    assert info.value.signal == "theta" and info.value.model in (0, 1, 2)
    assert f"theta of model {info.value.model + 1}" in str(info.value)


def test_torque_saturation_is_optional_and_recorded(robot):
    """saturate=True clips u at the URDF effort limits and records when it acted;
    the default (the thesis runs) leaves u alone."""
    ctrl = th.controller("I", "single", robot=robot, dt=1e-3)
    free = simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=0.5, dt=1e-3)
    assert "saturation" not in free.info
    limits = np.round(0.5 * np.abs(free.u).max(axis=0), 3)  # half the torque the run used
    limited = robot.with_parameters(robot.dynamic_parameters())
    limited.model.effortLimit[:] = limits
    sat = simulate(limited, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=0.5, dt=1e-3, saturate=True)
    info = sat.info["saturation"]
    assert info["limits"] == limits.tolist() and info["ticks"] > 0 and info["first_t"] is not None
    spans = info["intervals"]
    assert spans[0][0] == info["first_t"] and all(a <= b for a, b in spans)
    assert sum(round((b - a) / 1e-3) + 1 for a, b in spans) == info["ticks"]
    assert "_last_tick" not in info
    assert np.all(np.abs(sat.u) <= limits) and not np.allclose(sat.q, free.q)
    assert ctrl.torque_limit is None  # the controller is left as it was
    no_limits = robot.with_parameters(robot.dynamic_parameters())
    no_limits.model.effortLimit[:] = 0.0
    with pytest.raises(mmac.ConfigurationError, match="effort limits"):
        simulate(no_limits, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=0.1, dt=1e-3, saturate=True)


def test_projection_events_keep_rk4_accurate(robot):
    """Step refinement on a multiple-model run where θ_D sits on its bounds most of the
    time (docs/conventions.md#projection-events): with the events located, halving the step from 2 ms shrinks the error
    by more than a first-order method would (measured ≈ 4.9 over 2 s; 13 over 20 s),
    and 1 ms is within 1e-4 rad of 0.5 ms."""
    runs = [th.run("I", "multiple", t_final=2.0, dt=dt) for dt in (2e-3, 1e-3, 5e-4)]
    on_bound = np.isclose(runs[1].theta_D, th.THETA_D_BOUNDS[0]) | np.isclose(runs[1].theta_D, th.THETA_D_BOUNDS[1])
    assert on_bound.any(axis=(1, 2)).mean() > 0.5
    e1 = np.abs(runs[0].q - runs[1].q[::2]).max()
    e2 = np.abs(runs[1].q - runs[2].q[::2]).max()
    assert e2 < 1e-4 and e1 / e2 > 3.0, (e1, e2)


def test_simulate_argument_errors(robot):
    ctrl = th.controller("I", "single", robot=robot, dt=1e-3)
    with pytest.raises(mmac.ConfigurationError, match="dt"):
        simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=1.0, dt=2e-3)
    with pytest.raises(mmac.ConfigurationError, match="method"):
        simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=1.0, dt=1e-3, method="euler")
    with pytest.raises(mmac.ShapeError, match="q0"):
        simulate(robot, ctrl, ctrl.trajectory, [0.0], th.DQ0, t_final=1.0, dt=1e-3)
    ur5 = mmac.load_robot("ur5")
    with pytest.raises(mmac.ConfigurationError, match="nv"):
        simulate(ur5, ctrl, ctrl.trajectory, np.zeros(6), np.zeros(6), t_final=1.0, dt=1e-3)
    with pytest.raises(mmac.ConfigurationError, match="case"):
        th.run("IV")
    with pytest.raises(mmac.ConfigurationError, match="scheme"):
        th.run("I", "double")


def test_controller_left_in_its_final_state_can_go_on(robot):
    """After simulate() the controller holds the final state; update() continues from it."""
    dt = 2e-3
    ctrl = th.controller("I", "multiple", robot=robot, dt=dt)
    res = simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=0.6, dt=dt)
    st = ctrl.state
    assert st.tick == 300 and st.sigma == res.sigma[-1] == 2
    np.testing.assert_allclose(st.theta, res.theta[-1])
    np.testing.assert_allclose(st.J, res.J[-1])
    tau = ctrl.update(0.6 + dt, res.q[-1], res.dq[-1])
    assert np.all(np.isfinite(tau)) and ctrl.state.tick == 301


def test_a_result_pair_from_two_saves_is_refused(robot, tmp_path):
    """.npz and .json are renamed one after the other; a .npz of one save beside the
    .json of another (a crash between the renames) is detected, not mixed."""
    import shutil

    a = th.run("I", "single", t_final=0.05, save_path=tmp_path / "a")
    th.run("I", "multiple", t_final=0.05, save_path=tmp_path / "b")
    assert load_result(tmp_path / "a").t.size == a.t.size
    shutil.copy(tmp_path / "b.npz", tmp_path / "a.npz")
    with pytest.raises(mmac.MmacError, match="not one result"):
        load_result(tmp_path / "a")


def test_sampled_loop_catches_an_implausible_acceleration(robot, monkeypatch):
    """The real-time loop checks the plant acceleration at every tick too."""
    import mmac.simulation as sim

    monkeypatch.setitem(sim.LIMITS, "ddq", 1.0)
    ctrl = th.controller("I", "single", robot=robot, dt=1e-3)
    with pytest.raises(mmac.Diverged, match="acceleration") as info:
        simulate(robot, ctrl, ctrl.trajectory, th.Q0, th.DQ0, t_final=0.5, dt=1e-3, method="sampled")
    assert info.value.signal == "ddq" and info.value.model == 0 and info.value.t == 0.0
