"""The multiple-model schemes mmac is compared with (issue 15, items 4–6): Ciliz & Narendra
(thesis 2.53–2.62), models that differ in gains and the two-layer grid of Ch. 5.2, and
second-level adaptation (Han & Narendra 2012). Properties and identities, not stored numbers."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac.cli import main
from mmac.config import GRID_KEYS, parse_config
from mmac.model_grid import GRID_KEYS as HELPER_GRID_KEYS
from mmac.plots import run_figures
from mmac.replay import save_html

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def par(thesis_robot):
    return th.parametrization(thesis_robot)


def _theta_box():
    """A box on θ of the thesis arm: θ_D's (3.51) on θ's inertial entries (θ1–θ3 are θ_D1–θ_D3
    in the thesis's parametrization), loose on the gravity entries."""
    lo, hi = th.THETA_D_BOUNDS
    return np.r_[lo, 0.0, 0.0], np.r_[hi, 100.0, 100.0]


def _cn(par, factors, *, Gamma=1.0, **kw):
    models = [mmac.AdaptiveModel(par.theta * f, par.theta_D, par.theta_C, Gamma=Gamma) for f in factors]
    kw = {"Kp": 100.0, "Kv": 20.0, "alpha": 10.0, "trajectory": th.trajectory("II"), **kw}
    return mmac.CilizNarendraController(par, models, **kw)


# ====================================================================== Ciliz & Narendra
def test_ciliz_narendra_identical_models_equal_the_single_model_run(thesis_robot, par):
    """N identical models never switch (J ties) and are the single-model scheme, to round-off."""
    runs = [mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=0.5, dt=1e-3)
            for c in (_cn(par, [0.8], theta_bounds=_theta_box()), _cn(par, [0.8] * 3, theta_bounds=_theta_box(), T_min=0.1))]
    np.testing.assert_allclose(runs[1].q, runs[0].q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(runs[1].u, runs[0].u, rtol=0, atol=1e-9)
    for i in range(3):
        np.testing.assert_allclose(runs[1].theta[:, i], runs[0].theta[:, 0], rtol=0, atol=1e-12)
    assert runs[1].switches == [] and np.all(runs[1].sigma == 0)


def test_ciliz_narendra_with_the_true_parameters_obeys_its_error_equation(thesis_robot, par):
    """θ(0) = θ*, q̇(0) = 0: the filtered prediction is exact, Y_f θ* = H(s)[u] (2.38), so
    τ̃_f ≡ 0 (to the RK4 error of the filters, about 1e-10), θ stays at θ*, and (2.48) leaves ë + K_v ė + K_p e = 0: e(t) = (e0 + (ė0 +
    2 e0) t) e^{−2t} for K_p = 4, K_v = 4."""
    c = _cn(par, [1.0], Gamma=10.0, Kp=4.0, Kv=4.0)
    traj = c.trajectory
    res = mmac.simulate(thesis_robot, c, traj, th.Q0, np.zeros(2), t_final=2.0, dt=1e-3)
    assert np.abs(res.tau_f_tilde).max() < 1e-9
    np.testing.assert_allclose(res.theta[:, 0], np.broadcast_to(par.theta, res.theta[:, 0].shape), rtol=0, atol=1e-10)
    e0, de0, t = res.e[0], -traj(0.0)[1], res.t[:, None]
    np.testing.assert_allclose(res.e, (e0 + (de0 + 2 * e0) * t) * np.exp(-2 * t), rtol=0, atol=1e-6)


def test_ciliz_narendra_lyapunov_functions_never_increase(thesis_robot, par):
    """(2.58): V̇_(i) = −τ̃_f(i)ᵀ τ̃_f(i) ≤ 0 for every model (the sign of (2.55), and the
    projection only removes motion toward outside the box)."""
    c = _cn(par, [0.7, 1.3], Gamma=1.0, theta_bounds=_theta_box(), T_min=0.1)
    res = mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, np.zeros(2), t_final=1.0, dt=1e-3)
    V = res.V
    assert np.all(np.isfinite(V)) and V[0].min() > 0
    assert np.all(np.diff(V, axis=0) <= 1e-9 * V[0]), np.diff(V, axis=0).max(axis=0)
    assert V[-1].max() < 0.9 * V[0].min()  # and they do decrease


def test_ciliz_narendra_switches_to_the_model_of_least_prediction_error(thesis_robot, par):
    """Model 2 starts at θ*: its τ̃_f stays 0, so its J (2.60) is the least and (2.62)
    switches to it at the first allowed instant."""
    c = _cn(par, [0.7, 1.0], theta_bounds=_theta_box(), T_min=0.1)
    res = mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, np.zeros(2), t_final=0.3, dt=1e-3)
    assert [(s["from_model"], s["to_model"]) for s in res.switches] == [(0, 1)]
    assert res.switches[0]["t"] == pytest.approx(0.1)
    assert np.all(res.J[1:, 1] < res.J[1:, 0])


def test_ciliz_narendra_refuses_bad_settings(par):
    with pytest.raises(mmac.ConfigurationError, match="gamma and beta"):
        _cn(par, [1.0], gamma=0.0, beta=0.0)
    with pytest.raises(mmac.ConfigurationError, match="alpha"):
        _cn(par, [1.0], alpha=-1.0)
    with pytest.raises(mmac.MmacError, match="Kp"):
        _cn(par, [1.0], Kp=-1.0)


# ====================================================================== gains per model, grids
def _config(models, **extra):
    data = {"t_final": 0.3, "arm": {"robot": "thesis_2link"}, "parametrization": {"preset": "thesis"},
            "initial": {"q": ["pi/6", "pi/3"], "dq": ["pi/4", "pi/4"]},
            "trajectory": {"kind": "set-point", "q_d": ["pi", "pi/2"]}, "gains": {"Lambda1": 0.8},
            "bounds": {"theta_D": {"lower": [0.28, 0.0125, 0.0085], "upper": [0.55, 0.041, 0.0125]}},
            "models": models, **extra}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return parse_config(data)


def test_models_that_differ_only_in_gamma(thesis_robot, par):
    """A config whose two models differ only in Γ (1 and 10, by a grid): the same s̃ at
    t = 0 gives θ̇_(2) = 10 θ̇_(1) exactly; in a run without switching the applied model
    is its run alone and the other, adapting ten times faster, has other estimates."""
    sampled = {"method": "sampled"}  # (RK4 would split its steps at model 2's projection events, model 1's alone not)
    run = _config({"theta": "true*0.8", "s_hat": [1, 1], "grid": {"Gamma": [1, 10]}}, switching={"T_min": 10.0}, **sampled)
    c = run.controller
    assert run.labels == ("Gamma=1", "Gamma=10")
    np.testing.assert_array_equal(c.Gamma[:, 0, 0], [1.0, 10.0])
    _, dx, _ = c.rhs(0.0, run.q0, run.dq0, c.initial_state())
    dtheta = c.unpack(dx)[1]
    assert np.abs(dtheta[0]).max() > 0
    np.testing.assert_allclose(dtheta[1], 10.0 * dtheta[0], rtol=1e-14, atol=0)
    res = run.simulate()
    alone = _config({"theta": "true*0.8", "s_hat": [1, 1], "gains": {"Gamma": 1.0}}, **sampled).simulate()
    np.testing.assert_array_equal(res.q, alone.q)
    np.testing.assert_array_equal(res.theta[:, 0], alone.theta[:, 0])
    assert np.abs(res.theta[-1, 1] - res.theta[-1, 0]).max() > 1e-3


def test_a_grid_expands_to_the_labelled_product(par):
    """[models.grid]: 3 × 3 × 3 = 27 models, the first quantity varying slowest, labelled
    with their cells; mmac.model_grid builds the same models in Python."""
    grid = {"theta": ["true*0.8", "true", "true*1.2"], "K0": [0.5, 1, 2], "Gamma": [1, 10, 100]}
    run = _config({"label": "g", "s_hat": [1, 1], "grid": grid})
    c = run.controller
    assert c.N == 27 and len(set(run.labels)) == 27
    assert run.labels[0] == "g: theta=true*0.8, K0=0.5, Gamma=1" and run.labels[-1] == "g: theta=true*1.2, K0=2, Gamma=100"
    theta0 = c.unpack(c.initial_state())[1]
    for i, (f, k, g) in enumerate((f, k, g) for f in (0.8, 1.0, 1.2) for k in (0.5, 1, 2) for g in (1, 10, 100)):
        np.testing.assert_allclose(theta0[i], f * par.theta, rtol=1e-15)
        assert c.K0[i, 0, 0] == k and c.Gamma[i, 0, 0] == g
    models = mmac.model_grid(par, base=mmac.AdaptiveModel(par.theta, par.theta_D, par.theta_C, s_hat=[1, 1], Lambda1=0.8),
                             theta=[0.8, "true", "true*1.2"], K0=[0.5, 1, 2], Gamma=[1, 10, 100])
    assert isinstance(models, mmac.ModelGrid) and models.labels == tuple(lab[3:] for lab in run.labels)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = mmac.AdaptiveController(par, models, theta_D_bounds=th.THETA_D_BOUNDS, trajectory=run.trajectory)
    np.testing.assert_allclose(again.initial_state(), c.initial_state(), rtol=1e-15)
    np.testing.assert_array_equal(again.Gamma, c.Gamma)
    np.testing.assert_array_equal(again.K0, c.K0)
    assert GRID_KEYS == HELPER_GRID_KEYS


def test_grid_mistakes_are_named():
    with pytest.raises(mmac.ConfigurationError, match=r"unknown key 'models\[0\]\.grid\.Gammma'.*'Gamma'"):
        _config([{"grid": {"Gammma": [1, 10]}}])
    with pytest.raises(mmac.ConfigurationError, match=r"models\[0\]\.grid\.Gamma: expected a non-empty list"):
        _config([{"grid": {"Gamma": 10}}])
    with pytest.raises(mmac.ConfigurationError, match=r"models\[1\]\.grid\.theta: theta is given both"):
        _config([{}, {"theta": "true", "grid": {"theta": ["true*0.5"]}}])
    with pytest.raises(mmac.ShapeError, match=r"grid cell 2 of 2: theta=\[1, 2\]\)\.theta: expected shape \(5,\)"):
        _config([{"grid": {"theta": ["true", [1, 2]]}}])
    with pytest.raises(mmac.ConfigurationError, match=r"models\[0\]\.grid: the grid 100 theta × 100 Gamma has 10000 cells"):
        _config([{"grid": {"theta": ["true"] * 100, "Gamma": list(range(1, 101))}}])
    with pytest.raises(mmac.ConfigurationError, match="non-empty list"):
        mmac.model_grid(th.parametrization(mmac.load_robot("thesis_2link")), Gamma=10.0)


# ====================================================================== second-level adaptation
def _models(par, bounds=th.THETA_D_BOUNDS):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mmac.AdaptiveController(par, th.models("II", "multiple"), Lambda=th.LAMBDA, theta_D_bounds=bounds,
                                       trajectory=th.trajectory("II"))


@pytest.mark.parametrize("bounds, method", [(th.THETA_D_BOUNDS, "sampled"), (None, "rk4")])
@pytest.mark.parametrize("k", [0, 2])
def test_second_level_with_alpha_fixed_on_one_model_is_that_model_alone(thesis_robot, par, k, bounds, method):
    """γ = 0, α = e_k: the combined control (4.13) is u_(k), so the run is model k's alone, to
    round-off (with RK4 and projection the other models' projection events split the steps,
    which changes the integration: hence the sampled loop there)."""
    alpha = np.zeros(3)
    alpha[k] = 1.0
    sl = mmac.SecondLevelController(_models(par, bounds), gamma=0.0, alpha0=alpha)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone = mmac.AdaptiveController(par, [th.models("II", "multiple")[k]], Lambda=th.LAMBDA, theta_D_bounds=bounds,
                                        trajectory=th.trajectory("II"))
    a, b = (mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=1.0, dt=1e-3, method=method) for c in (sl, alone))
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.theta[:, k], b.theta[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_array_equal(a.alpha, np.broadcast_to(alpha, a.alpha.shape))
    np.testing.assert_allclose(a.theta_bar, a.theta[:, k], rtol=0, atol=1e-15)


@pytest.mark.parametrize("forgetting", [None, 2.0])
def test_second_level_law_is_the_gradient_of_the_combined_error(thesis_robot, par, forgetting):
    """β̇ = −γ (EᵀE β + Eᵀ ε_N) is −γ ∂/∂β of ½ |Σ α_i ε_i|² (ε_i = s̃_(i), α_N = 1 − Σ β);
    the forgetting form starts at M = 0, m = 0 (β̇ = 0) and its filters follow EᵀE, Eᵀ ε_N."""
    sl = mmac.SecondLevelController(_models(par), gamma=3.0, alpha0=[0.5, 0.3, 0.2], forgetting=forgetting)
    x = sl.initial_state()
    q, dq = th.Q0.copy(), th.DQ0.copy()
    _, dx = sl.rhs(0.2, q, dq, x)
    eps = sl.record()[0]
    n_in = sl.inner.state_size

    def cost(beta):
        a = np.r_[beta, 1 - beta.sum()]
        return 0.5 * np.sum((a @ eps) ** 2)

    beta, h = x[n_in : n_in + 2], 1e-6
    grad = np.array([(cost(beta + h * e) - cost(beta - h * e)) / (2 * h) for e in np.eye(2)])
    if forgetting is None:
        np.testing.assert_allclose(dx[n_in : n_in + 2], -3.0 * grad, rtol=1e-6)
    else:
        np.testing.assert_array_equal(dx[n_in : n_in + 2], 0.0)
        E = (eps[:-1] - eps[-1]).T
        np.testing.assert_allclose(dx[n_in + 2 : n_in + 6], (E.T @ E).ravel(), rtol=1e-14)
        np.testing.assert_allclose(dx[n_in + 6 :], E.T @ eps[-1], rtol=1e-14)


@pytest.mark.parametrize("name", ["thesis_2link", "panda"])
def test_second_level_control_is_4_13_at_the_combined_estimates(name, rng):
    """The applied torque is the thesis's control (4.13) at θ̄, θ̄_D, θ̄_C, ŝ̄ = Σ α_i (·)_(i),
    u = Y θ̄ + y0 − K0 (s − ŝ̄) − D̂(θ̄_D) Λ1 ŝ̄ + Ĉ(θ̄_C) ŝ̄, from the parametrization's own
    regressors (par.step), at random states and weights (to 1e-12 relative); the models' ẋ
    are theirs when driven by that torque (AdaptiveController.rhs with u_applied)."""
    robot = mmac.load_robot(name, locked_joints=("panda_finger_joint1", "panda_finger_joint2") if name == "panda" else ())
    p = th.parametrization(robot) if name == "thesis_2link" else mmac.parametrize(robot)
    n = robot.nv
    traj = mmac.Sinusoid(np.zeros(n), np.full(n, 0.5), np.ones(n), np.zeros(n))
    models = [mmac.AdaptiveModel(p.theta * (1 + 0.3 * rng.standard_normal(p.m)), p.theta_D * (1 + 0.2 * rng.uniform(-1, 1, p.m_D)),
                                 p.theta_C * (1 + 0.3 * rng.standard_normal(p.m_C)), s_hat=0.1 * rng.standard_normal(n),
                                 K0=3.0, Lambda1=2.0, Gamma=0.5) for _ in range(3)]
    inner = mmac.AdaptiveController(p, models, Lambda=2.0, trajectory=traj)
    sl = mmac.SecondLevelController(inner, gamma=2.0, alpha0=[0.5, 0.3, 0.2])
    for _ in range(3):
        x = sl.initial_state()
        x[inner.state_size : inner.state_size + 2] = rng.dirichlet(np.ones(3))[:2]
        q, dq, t = robot.random_configuration(rng), rng.standard_normal(n), 0.3
        u, dx = sl.rhs(t, q, dq, x)
        theta, theta_D, theta_C, s_hat = sl.combined(x)
        qd, dqd, ddqd = traj(t)
        v, s = dqd - 2.0 * (q - qd), dq - dqd + 2.0 * (q - qd)
        st = p.step(q, dq, v, ddqd - 2.0 * (dq - dqd))
        expect = st.Y @ theta + st.y0 - 3.0 * (s - s_hat) - st.D_hat(theta_D) @ (2.0 * s_hat) + st.C_hat(theta_C) @ s_hat
        np.testing.assert_allclose(u, expect, rtol=1e-12, atol=1e-12 * np.abs(expect).max())
        _, dx_models, _ = inner.rhs(t, q, dq, x[: inner.state_size], u_applied=u)
        np.testing.assert_allclose(dx[: inner.state_size], dx_models, rtol=1e-12, atol=1e-12 * np.abs(dx_models).max())


def test_second_level_refuses_what_it_cannot_combine(par):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = mmac.AdaptiveController(par, th.models("II", "single"), trajectory=th.trajectory("II"))
        mixed = mmac.AdaptiveController(par, [mmac.AdaptiveModel(par.theta, par.theta_D, par.theta_C, K0=k) for k in (1, 2)],
                                        trajectory=th.trajectory("II"))
    with pytest.raises(mmac.ConfigurationError, match="at least 2 models"):
        mmac.SecondLevelController(one)
    with pytest.raises(mmac.ConfigurationError, match="same K0"):
        mmac.SecondLevelController(mixed)
    with pytest.raises(mmac.ConfigurationError, match="sum to 1"):
        mmac.SecondLevelController(_models(par), alpha0=[1, 1, 1])


def _kinova_last_link(kind: str, t_final: float) -> dict:
    """The Kinova with its last link adapted in link parameters, ``physical = true``, models of
    0 kg (the plant) and 1 kg payload (a user's report)."""
    known = [f"j2s6s200_link_{i}" for i in range(1, 6)]
    model = lambda mass: {"payload": {"mass": mass, "com": [0.0, 0.0, -0.1]}, "s_hat": [0.1] * 6}
    return {"t_final": t_final, "arm": {"robot": "kinova"}, "parametrization": {"known": known},
            "trajectory": {"kind": "minimum-jerk", "q_start": [0.0, 2.9, 1.3, 4.2, 1.4, 0.0],
                           "q_goal": [0.5, 3.2, 1.0, 4.0, 1.6, 0.5], "duration": 2.0},
            "gains": {"Lambda": 5.0, "K0": "30*diag(D(q0))", "Lambda1": 5.0}, "bounds": {"theta_D": {"physical": True}},
            "models": [model(0.0), model(1.0)], "controller": {"kind": kind}}


def test_second_level_keeps_the_models_physically_consistent():
    """bounds.theta_D.physical reaches the models of kind "second-level" (it was dropped: the
    models' θ_D then left {P ⪰ ε 1₄} within 1 ms on this arm, D̂_(1) was indefinite at 2 ms and
    the run diverged at t = 0.011 s, while kind "mmac" with the same models converged)."""
    from mmac.physical import EPS, lambda_min

    run = parse_config(_kinova_last_link("second-level", 0.03))
    assert run.controller.inner.theta_D_physical == EPS and run.controller._ext.theta_D_physical == EPS
    res = run.simulate()
    assert res.complete
    assert lambda_min(res.theta_D.reshape(-1, run.par.m_D), 1).min() >= 0.5 * EPS


def test_second_level_divergence_names_the_combination_as_applied(par):
    """A Diverged message of second-level adaptation says that the combination is applied (with
    α), not "(model k applied)" for the model of largest α as before."""
    from mmac.guard import Guard

    sl = mmac.SecondLevelController(_models(par), gamma=0.0, alpha0=[0.2, 0.5, 0.3])
    said = []
    guard = Guard(sl, lambda msg, **kw: said.append((msg, kw["model"])))
    x = sl.initial_state()
    sl.evaluate(0.0, th.Q0, th.DQ0, x)
    guard.check(0.0, th.Q0, np.full(2, 1e5), np.zeros(2), x)
    msg, model = said[0]
    assert "the combination of the models applied, α = (0.2, 0.5, 0.3); largest weight: model 2" in msg, msg
    assert "(model 2 applied)" not in msg and model == 1


# ====================================================================== configs, CLI, figures, replay
_KINDS = {
    "ciliz-narendra": {"controller": {"kind": "ciliz-narendra", "Kp": 25.0, "Kv": 10.0},
                       "bounds": {"theta": {"lower": [0.28, 0.0125, 0.0085, 0, 0], "upper": [0.55, 0.041, 0.0125, 100, 100]}},
                       "switching": {"T_min": 0.1, "lam": 0.0}},
    "second-level": {"controller": {"kind": "second-level", "gamma": 5.0, "forgetting": 1.0}},
}


@pytest.mark.parametrize("kind", sorted(_KINDS))
def test_kind_runs_through_config_cli_figures_and_replay(kind, thesis_robot, tmp_path, capsys):
    models = [{"theta": "true*0.7", "s_hat": [1, 1]}, {"theta": "true*1.2", "s_hat": [1, 1]}]
    run = _config(models, **_KINDS[kind])
    assert type(run.controller).__name__ == {"ciliz-narendra": "CilizNarendraController",
                                             "second-level": "SecondLevelController"}[kind]
    res = run.simulate()
    assert res.complete and res.n_models == 2
    figs = run_figures(res, tmp_path / "fig", "r", truth=run.truth, par=run.par)
    assert {"tracking", "theta", "switching"} <= set(figs) and all(p.read_bytes()[:8] == PNG for p in figs.values())
    page = save_html(res, tmp_path / "r.html", robot=thesis_robot)
    assert page.stat().st_size > 1000


@pytest.mark.parametrize("kind", sorted(_KINDS))
def test_kind_runs_through_mmac_run(kind, tmp_path, capsys):
    lines = ["t_final = 0.2", "[arm]", 'robot = "thesis_2link"', "[parametrization]", 'preset = "thesis"',
             "[trajectory]", 'kind = "set-point"', 'q_d = ["pi", "pi/2"]', "[initial]", 'q = ["pi/6", "pi/3"]']
    for table, values in _KINDS[kind].items():
        for sub, v in ((table, values),) if table != "bounds" else ((f"bounds.{k}", b) for k, b in values.items()):
            lines.append(f"[{sub}]")
            lines += [f"{key} = {val!r}".replace("'", '"') for key, val in v.items()]
    lines += ["[[models]]", 'theta = "true*0.7"', "s_hat = [1, 1]", "[[models]]", 'theta = "true*1.2"', "s_hat = [1, 1]"]
    path = tmp_path / "k.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    back = mmac.load_result(tmp_path / "out" / "k.npz")
    assert back.n_models == 2 and (tmp_path / "out" / "k.html").stat().st_size > 1000
    assert (tmp_path / "out" / "k_theta.png").read_bytes()[:8] == PNG
