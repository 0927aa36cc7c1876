"""Physically consistent θ_D (docs/physical.md): the pseudo-inertia maps, the projection,
parametrize(D="links"), AdaptiveController(theta_D_physical=...), the config key, and long
runs on the Panda and the UR5 with large initial errors."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

import mmac
import mmac.physical as ph
import mmac.thesis as th
from mmac.config import parse_config
from mmac.errors import ConfigurationError, ParametrizationError

PANDA_LOCKS = ("panda_finger_joint1", "panda_finger_joint2")


@pytest.fixture(scope="module")
def panda():
    return mmac.load_robot("panda", locked_joints=PANDA_LOCKS)


@pytest.fixture(scope="module")
def ur5():
    return mmac.load_robot("ur5")


def _random_pi(rng, k):
    return rng.standard_normal((k, 10))


# ---------------------------------------------------------------- maps
def test_pseudo_inertia_is_pinocchios(panda):
    pi = panda.dynamic_parameters().reshape(-1, 10)
    P = ph.pseudo_inertia(pi)
    ref = np.array([pin.PseudoInertia.FromDynamicParameters(p).toMatrix() for p in pi])
    assert np.allclose(P, ref, rtol=0, atol=1e-15)
    assert np.allclose(ph.parameters_of(P), pi, rtol=0, atol=1e-14)


def test_metric_is_the_frobenius_norm_of_P():
    rng = np.random.default_rng(0)
    Q = ph.metric()
    for pi in _random_pi(rng, 20):
        assert np.isclose(pi @ Q @ pi, np.sum(ph.pseudo_inertia(pi) ** 2), rtol=1e-13)
    assert np.linalg.eigvalsh(Q).min() > 0
    G = ph.body_gain(0.3)
    assert np.allclose(G @ Q, 0.3 * np.eye(10), atol=1e-13)


def test_projection_is_the_frobenius_projection_and_idempotent():
    rng = np.random.default_rng(1)
    eps = 1e-3
    pi = _random_pi(rng, 50)
    x = pi.ravel().copy()
    count = ph.project_bodies(x, np.arange(0, x.size, 10), eps)
    out = x.reshape(-1, 10)
    lam = ph.lambda_min(out)
    assert np.all(lam >= eps * (1 - 1e-9))
    for p, o in zip(pi, out):
        w, V = np.linalg.eigh(ph.pseudo_inertia(p))
        if w[0] >= 0.5 * eps:  # inside the check: untouched
            assert np.array_equal(o, p)
        else:
            assert np.allclose(ph.pseudo_inertia(o), (V * np.maximum(w, eps)) @ V.T, atol=1e-12)
    assert count == int(np.sum(ph.lambda_min(pi) < 0.5 * eps)) > 0
    again = x.copy()
    assert ph.project_bodies(again, np.arange(0, x.size, 10), eps) == 0
    assert np.array_equal(again, x)


def test_projection_never_moves_away_from_a_consistent_point_in_the_metric():
    """The Γ_D⁻¹-metric (Q) projection onto a convex set is non-expansive toward its points:
    the argument that V cannot increase through it (docs/physical.md)."""
    rng = np.random.default_rng(2)
    Q = ph.metric()
    eps = 1e-4
    for _ in range(200):
        p = rng.standard_normal(10)
        A = rng.standard_normal((4, 4))
        star = ph.parameters_of(A @ A.T + eps * np.eye(4))  # a consistent truth, P* ⪰ ε 1
        x = p.copy()
        ph.project_bodies(x, np.array([0]), eps)
        assert (x - star) @ Q @ (x - star) <= (p - star) @ Q @ (p - star) * (1 + 1e-12)


# ---------------------------------------------------------------- parametrization
def test_links_parametrization_is_the_bodies_link_parameters(panda, ur5):
    par = mmac.parametrize(panda, D="links")
    assert par.theta_D_bodies == tuple(range(7)) and par.m_D == 70
    assert np.array_equal(par.theta_D, panda.dynamic_parameters())
    base = mmac.parametrize(panda)
    assert base.theta_D_bodies is None
    assert np.array_equal(base.theta, par.theta) and np.array_equal(base.theta_C, par.theta_C)
    rng = np.random.default_rng(3)
    q, a = panda.random_configuration(rng), rng.standard_normal(7)
    assert np.allclose(par.Y_D(q, a) @ par.theta_D, panda.mass_matrix(q) @ a, atol=1e-10)
    known = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link"]
    pu = mmac.parametrize(ur5, known=known, D="links")
    assert pu.theta_D_bodies == (5,) and pu.theta_D_names[0] == "wrist_3_link.m"
    with pytest.raises(ParametrizationError, match="wrist_3_link has 1 of its 10 parameters"):
        mmac.parametrize(ur5, known=["wrist_3_link.m"], D="links")
    with pytest.raises(ParametrizationError, match="links"):
        mmac.parametrize(ur5, D="link")


def test_thesis_links_parametrization_keeps_theta_and_theta_C():
    robot = mmac.load_robot("thesis_2link")
    a, b = th.parametrization(robot), th.parametrization(robot, D="links")
    assert np.array_equal(a.theta, b.theta) and np.array_equal(a.theta_C, b.theta_C)
    assert b.m_D == 20 and b.theta_D_bodies == (0, 1)
    est = ph.link_estimate(b, [0.35, 0.013, 0.012], a)
    assert np.allclose(a.blocks["D"].beta[:, b.blocks["D"].cols] @ est, [0.35, 0.013, 0.012], atol=1e-12)


# ---------------------------------------------------------------- controller
def _models(par, rng, N, spread, **gains):
    return [mmac.AdaptiveModel(par.theta, par.theta_D * (1 + spread * rng.standard_normal(par.m_D)), par.theta_C, **gains)
            for _ in range(N)]


def test_controller_checks_the_option(ur5):
    par = mmac.parametrize(ur5, known=["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link"],
                           D="links")
    models = [mmac.AdaptiveModel(par.theta, par.theta_D, par.theta_C, Gamma_D=0.2)]
    c = mmac.AdaptiveController(par, models, theta_D_physical=True)
    assert c.theta_D_physical == ph.EPS and np.allclose(c.Gamma_D[0], ph.body_gain(0.2))
    assert mmac.AdaptiveController(par, models).theta_D_physical is None
    with pytest.raises(ConfigurationError, match="D=\"links\""):
        mmac.AdaptiveController(mmac.parametrize(ur5), [mmac.AdaptiveModel(*mmac.parametrize(ur5).thetas_of(
            ur5.dynamic_parameters()))], theta_D_physical=True)
    with pytest.raises(ConfigurationError, match="replaces the box"):
        mmac.AdaptiveController(par, models, theta_D_physical=True, theta_D_bounds=(par.theta_D - 1, par.theta_D + 1))
    bad = [mmac.AdaptiveModel(par.theta, par.theta_D, par.theta_C, Gamma_D=np.diag(np.arange(1.0, 11.0)))]
    with pytest.raises(ConfigurationError, match="Gamma_D"):
        mmac.AdaptiveController(par, bad, theta_D_physical=True)
    kept = [mmac.AdaptiveModel(par.theta, par.theta_D, par.theta_C, Gamma_D=ph.body_gain(0.5))]
    assert np.array_equal(mmac.AdaptiveController(par, kept, theta_D_physical=1e-6).Gamma_D[0], ph.body_gain(0.5))
    wrong = [mmac.AdaptiveModel(par.theta, -par.theta_D, par.theta_C)]
    with pytest.warns(UserWarning, match="not physically consistent"):
        c = mmac.AdaptiveController(par, wrong, theta_D_physical=True)
    assert ph.lambda_min(c.initial_state()[c._cols[2]]).min() >= ph.EPS * (1 - 1e-9)


def test_block_gain_gives_the_full_gains_derivative(panda):
    """The θ_D law with Γ_D by bodies (adaptive_laws' block path) equals the dense path's."""
    par = mmac.parametrize(panda, D="links")
    rng = np.random.default_rng(4)
    models = _models(par, rng, 2, 0.01, Gamma_D=0.3, s_hat=np.full(7, 0.1))
    traj = mmac.Sinusoid(np.zeros(7), 0.3, 1.5)
    G = np.eye(par.m) + 1e-3 * np.ones((par.m, par.m))  # a non-diagonal Γ: the dense path
    with warnings.catch_warnings():  # the Panda link 2's smallest eigenvalue is 8.6e-7: 1% errors leave the set
        warnings.simplefilter("ignore")
        block = mmac.AdaptiveController(par, models, theta_D_physical=True, trajectory=traj)
        dense = mmac.AdaptiveController(par, [mmac.AdaptiveModel(**{**m.__dict__, "Gamma": G}) for m in models],
                                        theta_D_physical=True, trajectory=traj)
    assert block._G_full.shape == (2, 70, 10) and dense._G_full.shape[1:] == (par.m + 70 + par.m_C,) * 2
    x = block.initial_state()
    q, dq = 0.1 * rng.standard_normal(7), rng.standard_normal(7)
    _, dx1, _ = block.rhs(0.3, q, dq, x, sigma=0)
    _, dx2, _ = dense.rhs(0.3, q, dq, x, sigma=0)
    sl = block._cols[2]
    r1, r2 = dx1.reshape(2, -1)[:, sl], dx2.reshape(2, -1)[:, sl]
    assert np.abs(r1).max() > 0 and np.allclose(r1, r2, rtol=1e-12, atol=1e-12 * np.abs(r1).max())


def _long_run(robot, par, N, spread, seed, t_final, physical, **gains):
    rng = np.random.default_rng(seed)
    models = _models(par, rng, N, spread, **gains)
    q0 = 0.5 * (robot.lower + robot.upper)
    traj = mmac.Sinusoid(q0, 0.4, 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = mmac.AdaptiveController(par, models, Lambda=3.0, theta_D_physical=physical, T_min=0.05, dt=1e-3)
    return c, mmac.simulate(robot, c, traj, q0, np.zeros(robot.nv), t_final=t_final, dt=1e-3)


def _check_consistent(robot, c, res, par):
    lam = ph.lambda_min(res.theta_D)  # (T, N, bodies)
    assert lam.min() >= 0.5 * c.theta_D_physical * (1 - 1e-9), lam.min()
    # D̂_(i)(q) ≻ 0 at every recorded step, from the recorded θ_D: D̂ = D0 + Σ_j θ_Dj D_j
    worst = np.inf
    for k in range(len(res.t)):
        D0, terms = par.D_hat_terms(res.q[k])
        D_hat = D0 + np.einsum("ij,jab->iab", res.theta_D[k], terms)
        worst = min(worst, np.linalg.eigvalsh(D_hat)[:, 0].min())
    assert worst > 0, worst


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_long_runs_stay_physically_consistent_and_V_never_increases(name, panda, ur5):
    """Large initial errors (±80% per link parameter, so most models start inconsistent): with
    the option every body's P ⪰ ε/2 and every D̂ ≻ 0 at every recorded step, and V_(i) of
    every model is non-increasing (the plant is inside the model class, docs/physical.md);
    without it the same run leaves the consistent set."""
    robot = panda if name == "panda" else ur5
    par = mmac.parametrize(robot, D="links")
    c, res = _long_run(robot, par, 3, 0.8, 5, 4.0, True, Gamma=0.5, Gamma_D=0.05, Gamma_C=0.05, K0=5.0, Lambda1=2.0)
    _check_consistent(robot, c, res, par)
    dV = np.diff(res.V, axis=0)
    assert np.all(np.isfinite(res.V)) and dV.max() <= 1e-9 * np.abs(res.V[0]).max()
    _, off = _long_run(robot, par, 3, 0.8, 5, 1.0, False, Gamma=0.5, Gamma_D=0.05, Gamma_C=0.05, K0=5.0, Lambda1=2.0)
    assert ph.lambda_min(off.theta_D).min() < 0


def test_real_time_loop_keeps_the_estimates_consistent(panda):
    par = mmac.parametrize(panda, D="links")
    rng = np.random.default_rng(6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = mmac.AdaptiveController(par, _models(par, rng, 2, 0.8, Gamma_D=5.0, s_hat=np.full(7, 0.3)), theta_D_physical=True,
                                    trajectory=mmac.Sinusoid(np.zeros(7), 0.3, 1.5))
    projected = 0
    for k in range(400):
        qd, dqd, _ = c.desired(k * c.dt)
        before = c.loop.x.copy()
        c.update(k * c.dt, qd + 0.05, dqd - 0.2)
        projected += int(not np.array_equal(before, c.loop.x))
        assert ph.lambda_min(c.state.theta_D).min() >= 0.5 * ph.EPS * (1 - 1e-9)
    assert projected > 0


class _Halving(mmac.Controller):
    """A law whose state is kept at most 1 in norm by project_state (not by a box): which
    loops call the hook, and where."""

    def __init__(self, nv):
        super().__init__(nv, dt=1e-3)
        self.calls = 0

    def initial_state(self):
        return np.full(3, 0.5)

    def control(self, t, q, dq, x):
        assert np.linalg.norm(x) <= 1 + 1e-12  # every evaluation the loops make sees a projected x
        return -q - dq

    def derivative(self, t, q, dq, x, u):
        return np.full(3, 50.0)  # drives x out of the unit ball within a few ticks

    def project_state(self, x):
        self.calls += 1
        r = np.linalg.norm(x)
        if r > 1:
            x /= r


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_loops_call_project_state_wherever_they_clip(method, ur5):
    c = _Halving(ur5.nv)
    res = mmac.simulate(ur5, c, mmac.SetPoint(np.zeros(ur5.nv)), np.zeros(ur5.nv), np.zeros(ur5.nv), t_final=0.1, dt=1e-3,
                        method=method)
    X = c.loop.x
    assert c.calls >= 100 and np.isclose(np.linalg.norm(X), 1.0) and np.all(np.isfinite(res.u))


# ---------------------------------------------------------------- config
def _ur5_config(**bounds):
    import tomllib

    with open("examples/ur5.toml", "rb") as f:
        data = tomllib.load(f)
    data["bounds"] = bounds
    data["t_final"] = 0.3
    return data


def test_config_physical_key():
    cfg = parse_config(_ur5_config(theta_D={"physical": True}), base_dir="examples")
    assert cfg.controller.theta_D_physical == ph.EPS and cfg.par.theta_D_bodies == (5,) and cfg.theta_D_bounds is None
    assert parse_config(_ur5_config(theta_D={"physical": 1e-6}), base_dir="examples").controller.theta_D_physical == 1e-6
    with pytest.raises(ConfigurationError, match="replaces the box"):
        parse_config(_ur5_config(theta_D={"physical": True, "hull": "models"}), base_dir="examples")
    with pytest.raises(ConfigurationError, match="only bounds.theta_D"):
        parse_config(_ur5_config(theta={"physical": True}), base_dir="examples")
    with pytest.raises(ConfigurationError, match="margin"):
        parse_config(_ur5_config(theta_D={"physical": -1.0}), base_dir="examples")
    assert parse_config(_ur5_config(theta_D={"physical": False}), base_dir="examples").controller.theta_D_physical is None


@pytest.mark.parametrize("kind", ["ciliz-narendra", "composite", "nominal"])
def test_config_physical_key_is_refused_by_a_kind_that_does_not_read_it(kind):
    """A kind that does not read bounds.theta_D.physical (registry.Kind.physical) is not run without it
    (second-level dropped it, and its models ran with no projection: tests/test_comparison_schemes.py)."""
    data = _ur5_config(theta_D={"physical": True})
    data["controller"] = {"kind": kind}
    with pytest.raises(ConfigurationError, match=f"kind '{kind}' does not read it"):
        parse_config(data, base_dir="examples")


def test_check_bounds_of_a_physical_config(tmp_path, capsys):
    from mmac.cli import main

    with open("examples/ur5.toml", encoding="utf-8") as f:
        text = f.read()
    box = 'hull = "models"\nrelative = 0.1\nabsolute = 0.01\n'
    assert box in text
    path = tmp_path / "ur5_physical.toml"
    path.write_text(text.replace(box, "physical = true\n"), encoding="utf-8")
    assert main(["check-bounds", str(path)]) == 0
    assert "no box to certify" in capsys.readouterr().out


@pytest.mark.slow
def test_thesis_claims_with_the_option_next_to_the_box(capsys):
    """The thesis's claims (mmac.thesis.claims) with physically consistent θ_D next to the
    box (3.51), printed (the numbers are in docs/physical.md); the Lyapunov claim holds
    with both, and every physical run stays consistent."""
    phys = ph.thesis_runs()
    box = {k: th.run(*k) for k in th.RUNS}
    cb, cp = th.claims(box), th.claims(phys)
    assert [c.key for c in cb] == [c.key for c in cp]
    with capsys.disabled():
        print(f"\n{'claim':26s} | {'box (3.51)':48s} | physical")
        for a, b in zip(cb, cp):
            print(f"{a.key:26s} | {a.ours[:42]:42s} {'yes' if a.reproduced else 'no':>5s} | {b.ours[:42]:42s} "
                  f"{'yes' if b.reproduced else 'no':>5s}")
    assert {c.key: c.reproduced for c in cp}["bounded"] and {c.key: c.reproduced for c in cb}["bounded"]
    for res in phys.values():
        assert ph.lambda_min(res.theta_D).min() >= 0.5 * ph.EPS * (1 - 1e-9)


def test_a_divergence_on_the_margin_names_it(tmp_path):
    """The Panda payload scenario at the default margin ε = 1e-8 diverges (docs/physical.md#margin):
    the Diverged message names the models whose λ_min(P̂) reached ε and the URDF's λ_min(P), and the
    hint is empty for a state inside C_ε and without the option."""
    with open("examples/compare/panda_payload_3kg_physical.toml", "rb") as f:
        import tomllib

        data = tomllib.load(f)
    data["bounds"]["theta_D"]["physical"] = True
    data["t_final"] = 2.5
    cfg = parse_config(data, base_dir="examples/compare")
    with pytest.raises(mmac.Diverged) as info:
        cfg.simulate(save_path=tmp_path / "run")
    message = str(info.value)
    assert "model 1 (λ_min(P̂) = 1e-08), model 2 (λ_min(P̂) = 1e-08) had reached the margin ε = 1e-08 (the projection keeps λ_min(P̂) ≥ ε/2)" in message
    assert "the URDF's is 0.002" in message and "docs/physical.md#margin" in message and "model 3 (" not in message
    starts = ph.lambda_min(cfg.controller.unpack(cfg.controller.initial_state())[2][..., :10], 1).min()
    urdf = ph.lambda_min(cfg.par.theta_D[:10], 1).min()
    assert f"the models' starts ({starts:.2g}), e.g. {0.3 * min(urdf, starts):.2g}, 30% of the smaller," in message
    ctrl = cfg.controller
    assert ctrl.failure_hint(ctrl.initial_state()) == ""  # every model starts well inside C_ε
    x = ctrl.initial_state()
    theta_D = ctrl.unpack(x)[2]
    theta_D[2, :10] = ph.parameters_of(1e-8 * np.eye(4))  # model 3's link 7 onto the margin (P = ε 1₄)
    assert "model 3 (λ_min(P̂) = 1e-08)" in ctrl.failure_hint(x) and "model 1" not in ctrl.failure_hint(x)
    assert mmac.thesis.controller("I", "multiple").failure_hint(x[:0]) == ""  # the box: nothing to say


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_second_level_keeps_physically_consistent_models_consistent(method, ur5):
    """Second-level adaptation over physically consistent models projects them as the models'
    own controller does (its project_state and RK stages): every body's P ⪰ ε/2 and D̂ ≻ 0."""
    par = mmac.parametrize(ur5, D="links")
    rng = np.random.default_rng(5)
    models = _models(par, rng, 3, 0.8, Gamma=0.5, Gamma_D=5.0, Gamma_C=0.05, K0=5.0, Lambda1=2.0, s_hat=np.full(6, 0.3))
    q0 = 0.5 * (ur5.lower + ur5.upper)
    traj = mmac.Sinusoid(q0, 0.4, 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inner = mmac.AdaptiveController(par, models, Lambda=3.0, theta_D_physical=True, dt=1e-3)
    c = mmac.SecondLevelController(inner, gamma=1.0)
    res = mmac.simulate(ur5, c, traj, q0, np.zeros(ur5.nv), t_final=2.0, dt=1e-3, method=method)
    _check_consistent(ur5, inner, res, par)
