"""Slotine–Li with physically consistent estimates (docs/physical.md#slotineli): θ̂ in link
parameters, Γ = γ Q⁻¹ per body, every body projected onto P ⪰ ε 1₄ after each step."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mmac
import mmac.physical as ph
from mmac.config import parse_config
from mmac.control import SlotineLi
from mmac.errors import ConfigurationError


def _run(robot, par, theta0, t_final, **kw):
    q0 = 0.5 * (robot.lower + robot.upper)
    traj = mmac.Sinusoid(q0, 0.4, 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # θ̂(0) inconsistent: projected, with a warning
        c = SlotineLi(par, theta=theta0, K_D=5.0, Lambda=3.0, trajectory=traj, **kw)
    return c, mmac.simulate(robot, c, traj, q0, np.zeros(robot.nv), t_final=t_final, dt=1e-3)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_long_runs_stay_physically_consistent_and_V_never_increases(name, panda, ur5):
    """±80% errors per link parameter (most bodies start inconsistent): P̂_b ⪰ ε/2 and D(q; θ̂) ≻ 0
    at every recorded step, and V = ½ sᵀ D s + ½ θ̃ᵀ Γ⁻¹ θ̃ is non-increasing (the projection
    in the metric Γ⁻¹ is non-expansive toward θ*, which is consistent)."""
    robot = panda if name == "panda" else ur5
    par = mmac.parametrize(robot, D="links")
    rng = np.random.default_rng(5)
    theta0 = par.theta_D * (1 + 0.8 * rng.standard_normal(par.m_D))
    assert ph.lambda_min(theta0).min() < 0  # the projection has work to do
    c, res = _run(robot, par, theta0, 3.0, Gamma=0.5, physical=True)
    assert res.theta.shape == (res.t.size, par.m_D)
    assert ph.lambda_min(res.theta).min() >= 0.5 * ph.EPS * (1 - 1e-9)
    worst = min(np.linalg.eigvalsh(par.D_hat(res.q[k], res.theta[k]))[0] for k in range(0, res.t.size, 25))
    assert worst > 0, worst
    assert np.all(np.isfinite(res.V)) and np.diff(res.V).max() <= 1e-9 * res.V[0]
    assert res.V[-1] < res.V[0]


def test_without_projection_the_run_is_the_option_off_law(ur5):
    """A consistent θ̂(0) and a small Γ, so no body reaches the boundary: the run with the option
    equals Slotine–Li on the combinations θ = B π with θ(0) = B π(0) and Γ_θ = B Γ Bᵀ (B maps the
    link parameters onto θ = [inertial | gravity]): Y_links = Y_θ B makes θ(t) = B π(t) exactly."""
    par = mmac.parametrize(ur5, D="links")
    pi0 = ph.parameters_of(ph.pseudo_inertia(par.theta_D.reshape(-1, 10)) + 0.05 * np.eye(4)).ravel()  # P* + 0.05·1
    assert ph.lambda_min(pi0).min() > 0.05
    cols = par.blocks["D"].cols
    B = np.vstack([par.blocks["inertial"].beta[:, cols], par.blocks["gravity"].beta[:, cols]])
    on, res_on = _run(ur5, par, pi0, 1.5, Gamma=0.01, physical=True)
    off, res_off = _run(ur5, par, B @ pi0, 1.5, Gamma=B @ on.Gamma @ B.T)
    assert ph.lambda_min(res_on.theta).min() > ph.EPS  # the projection never acted
    assert np.abs(res_on.theta - res_on.theta[0]).max() > 1e-4  # the estimate did move
    scale = np.abs(res_off.u).max()
    assert np.allclose(res_on.u, res_off.u, rtol=0, atol=1e-9 * scale)
    assert np.allclose(res_on.theta @ B.T, res_off.theta, rtol=0, atol=1e-9 * np.abs(res_off.theta).max())


def test_real_time_loop_keeps_the_estimates_consistent(panda):
    par = mmac.parametrize(panda, D="links")
    rng = np.random.default_rng(6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = SlotineLi(par, theta=par.theta_D * (1 + 0.8 * rng.standard_normal(par.m_D)), Gamma=5.0, physical=True,
                      trajectory=mmac.Sinusoid(np.zeros(7), 0.3, 1.5))
    for k in range(300):
        qd, dqd, _ = c.desired(k * c.dt)
        c.update(k * c.dt, qd + 0.05, dqd - 0.2)
        assert ph.lambda_min(c.loop.x).min() >= 0.5 * ph.EPS * (1 - 1e-9)
    assert not np.array_equal(c.loop.x, c.initial_state())


def test_the_option_is_checked(ur5):
    par = mmac.parametrize(ur5, known=["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link"],
                           D="links")
    c = SlotineLi(par, Gamma=0.2, physical=True)
    assert c.physical == ph.EPS and c.initial_state().shape == (10,) and np.allclose(c.Gamma, ph.body_gain(0.2))
    assert SlotineLi(par, physical=1e-6).physical == 1e-6 and SlotineLi(par).physical is None
    assert SlotineLi(par).initial_state().shape == (par.m,)
    with pytest.raises(ConfigurationError, match="D=\"links\""):
        SlotineLi(mmac.parametrize(ur5), physical=True)
    with pytest.raises(ConfigurationError, match="replaces the box"):
        SlotineLi(par, physical=True, theta_bounds=(par.theta - 1, par.theta + 1))
    with pytest.raises(ConfigurationError, match="Gamma"):
        SlotineLi(par, physical=True, Gamma=np.diag(np.arange(1.0, 11.0)))
    with pytest.raises(ConfigurationError, match="margin|ε"):
        SlotineLi(par, physical=-1.0)
    with pytest.warns(UserWarning, match="not physically consistent"):
        c = SlotineLi(par, theta=-par.theta_D, physical=True)
    assert ph.lambda_min(c.initial_state()).min() >= ph.EPS * (1 - 1e-9)


def _ur5_config(**bounds):
    import tomllib

    with open("examples/ur5.toml", "rb") as f:
        data = tomllib.load(f)
    data["bounds"] = bounds
    data["t_final"] = 0.3
    data["controller"] = {"kind": "slotine-li"}
    data["models"] = data["models"][:1]
    return data


def test_config_key_selects_the_physical_law():
    cfg = parse_config(_ur5_config(theta_D={"physical": True}), base_dir="examples")
    c = cfg.controller
    assert isinstance(c, SlotineLi) and c.physical == ph.EPS and c.initial_state().shape == (cfg.par.m_D,)
    res = cfg.simulate()
    assert ph.lambda_min(res.theta).min() >= 0.5 * ph.EPS * (1 - 1e-9)
    assert parse_config(_ur5_config(), base_dir="examples").controller.physical is None
    data = _ur5_config(theta_D={"physical": True})
    data["gains"]["Gamma"] = [1.0] * cfg.par.m
    data["gains"]["Gamma"][0] = 2.0
    with pytest.raises(ConfigurationError, match="one number"):
        parse_config(data, base_dir="examples")
