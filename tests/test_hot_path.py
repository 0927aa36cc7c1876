"""The controller's hot path: a step either evaluates the Coriolis basis (3 nv + 1
Pinocchio calls) or, when cheaper (N + 3 < nv), each model's Coriolis regressor
(nv + 3 + 2 N calls). Both give the same controller, to round-off."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import mmac
import mmac.thesis

CASES = [("ur5", False, 1), ("ur5", True, 2), ("panda", False, 2), ("panda", True, 1), ("panda", False, 3)]


def _controller(robot, known: bool, N: int, rng):
    par = mmac.parametrize(robot, known=robot.link_names[:-1] if known else ())
    models = [
        mmac.AdaptiveModel(par.theta * (1 + 0.2 * rng.standard_normal(par.m)), par.theta_D * (1 + 0.2 * rng.standard_normal(par.m_D)),
                           par.theta_C * (1 + 0.2 * rng.standard_normal(par.m_C)), s_hat=0.1 * rng.standard_normal(robot.nv),
                           K0=np.diag(rng.uniform(1, 3, robot.nv)), Lambda1=np.diag(rng.uniform(1, 3, robot.nv)),
                           Gamma=0.5, Gamma_D=0.02, Gamma_C=0.03)
        for _ in range(N)
    ]
    q0 = 0.5 * (robot.lower + robot.upper) if np.all(np.isfinite(robot.lower)) else np.zeros(robot.nv)
    return mmac.AdaptiveController(par, models, dt=1e-3, trajectory=mmac.Sinusoid(q0, 0.3, 1.5))


@pytest.fixture(params=CASES, ids=lambda c: f"{c[0]}-{'known' if c[1] else 'all'}-N{c[2]}")
def case(request, panda, ur5):
    name, known, N = request.param
    return {"panda": panda, "ur5": ur5}[name], known, N


def test_per_model_coriolis_equals_the_basis(case, rng):
    robot, known, N = case
    c = _controller(robot, known, N, rng)
    assert not c._coriolis_basis  # N + 3 < nv: per-model Coriolis regressors
    n = robot.nv
    x = c.initial_state()
    for _ in range(3):
        q, dq = robot.random_configuration(rng), rng.standard_normal(n)
        x = x + 0.05 * rng.standard_normal(x.size) * np.abs(x).clip(0.1)
        sigma = int(rng.integers(N))
        u_applied = rng.standard_normal(n) if rng.random() < 0.5 else None
        u1, dx1, s1 = c.rhs(0.2, q, dq, x, sigma, u_applied)
        c._coriolis_basis = True
        try:
            u2, dx2, s2 = c.rhs(0.2, q, dq, x, sigma, u_applied)
        finally:
            c._coriolis_basis = False
        for a, b in ((u1, u2), (dx1, dx2), (s1, s2)):
            err = np.abs(a - b).max()
            assert err <= 1e-10 * max(1.0, np.abs(b).max()), err


def test_per_model_coriolis_makes_fewer_pinocchio_calls(case, rng, monkeypatch):
    robot, known, N = case
    c = _controller(robot, known, N, rng)
    n = robot.nv
    calls = []
    real = pin.computeJointTorqueRegressor

    def counting(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(pin, "computeJointTorqueRegressor", counting)
    q, dq = robot.random_configuration(rng), rng.standard_normal(n)
    c.update(0.0, q, dq)
    assert len(calls) == n + 3 + 2 * N < 3 * n + 1
    calls.clear()
    c._coriolis_basis = True
    c.update(1e-3, q, dq)
    assert len(calls) == 3 * n + 1


def test_the_basis_is_used_when_cheaper(panda, thesis_robot, rng):
    assert _controller(panda, False, 4, rng)._coriolis_basis  # N + 3 = nv
    assert not _controller(panda, False, 3, rng)._coriolis_basis
    par = mmac.thesis.parametrization(thesis_robot)
    c = mmac.thesis.controller("I", "single", robot=thesis_robot)
    assert c._coriolis_basis and par.nv == 2  # the 2-link arm always uses the basis


def test_step_without_basis_has_no_YC(ur5, rng):
    par = mmac.parametrize(ur5)
    q, dq, v, dv = ur5.random_configuration(rng), *(rng.standard_normal(6) for _ in range(3))
    st = par.step_fast(q, dq, v, dv, coriolis_basis=False)
    np.testing.assert_allclose(st.Y, par.step(q, dq, v, dv).Y, rtol=0, atol=1e-12)
    with pytest.raises(mmac.ParametrizationError, match="no Coriolis basis"):
        _ = st.YC
    YC, known = par.coriolis_models(q, dq, np.stack([v, dv]))
    assert known is None
    np.testing.assert_allclose(YC[1], par.Y_C(q, dq, dv), rtol=0, atol=1e-12)


def _spd(rng, k):
    A = rng.standard_normal((k, k))
    return A @ A.T / k + 0.5 * np.eye(k)


@pytest.mark.parametrize("basis", [True, False], ids=["coriolis-basis", "per-model-coriolis"])
def test_evaluate_is_the_thesis_equations_with_full_gains(ur5, rng, basis):
    """(4.1), (4.9)–(4.13), (4.16) term by term from the parametrization's own Y, Y_D, Y_C,
    with full (non-diagonal) K0, Λ1, Γ, Γ_D, Γ_C."""
    par, n, N = mmac.parametrize(ur5), ur5.nv, 2
    S = rng.standard_normal((n, n))
    L1 = np.diag(rng.uniform(1, 2, n)) + 0.1 * (S - S.T)  # −Λ1 stable, not symmetric
    models = [mmac.AdaptiveModel(par.theta * (1 + 0.2 * rng.standard_normal(par.m)), par.theta_D * (1 + 0.2 * rng.standard_normal(par.m_D)),
                                 par.theta_C * (1 + 0.2 * rng.standard_normal(par.m_C)), s_hat=0.1 * rng.standard_normal(n),
                                 K0=_spd(rng, n), Lambda1=L1, Gamma=_spd(rng, par.m), Gamma_D=_spd(rng, par.m_D), Gamma_C=_spd(rng, par.m_C))
              for _ in range(N)]
    c = mmac.AdaptiveController(par, models, lam=0.7, trajectory=mmac.Sinusoid(np.zeros(n), 0.3, 1.5))
    c._coriolis_basis = basis
    x = c.initial_state()
    x[c._J] = [0.3, 0.1]
    t, q, dq = 0.4, ur5.random_configuration(rng), rng.standard_normal(n)
    u, dx, s_tilde = c.rhs(t, q, dq, x, 1)
    s_hat, theta, theta_D, theta_C, J = c.unpack(x)
    ds, dth, dthD, dthC, dJ = c.unpack(dx)
    _, _, v, dv, s = c.signals(t, q, dq)
    Y = par.Y(q, dq, v, dv)

    def close(a, b):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(b).max()))

    u_models = []
    for i, mo in enumerate(models):
        D_hat, C_hat = par.D_hat(q, theta_D[i]), par.Y_C(q, dq, s_hat[i]) @ theta_C[i]
        close(s_tilde[i], s - s_hat[i])
        u_models.append(Y @ theta[i] - mo.K0 @ s_tilde[i] - D_hat @ (L1 @ s_hat[i]) + C_hat)  # (4.13)
        close(dth[i], -mo.Gamma @ Y.T @ s_tilde[i])  # (4.9)
        close(dthC[i], -mo.Gamma_C @ par.Y_C(q, dq, s_hat[i]).T @ s_tilde[i])  # (4.11)
    close(u, u_models[1])
    for i, mo in enumerate(models):
        D_hat = par.D_hat(q, theta_D[i])
        close(D_hat @ ds[i] + par.Y_C(q, dq, s_hat[i]) @ theta_C[i], u - Y @ theta[i] + mo.K0 @ s_tilde[i])  # (4.1)
        close(dthD[i], -mo.Gamma_D @ par.Y_D(q, ds[i]).T @ s_tilde[i])  # (4.10), no box
    close(dJ, (s_tilde**2).sum(axis=1) - 0.7 * J)  # (4.16)


@pytest.mark.parametrize("scheme", ["single", "multiple"])
def test_per_model_coriolis_with_declared_combinations(thesis_robot, rng, scheme):
    """The thesis parametrization is declared (H is not the identity): the per-model
    Coriolis path, forced on, gives the basis path's controller."""
    c = mmac.thesis.controller("I", scheme, robot=thesis_robot)
    assert c.par.blocks["C"].H is not None
    x = c.initial_state()
    for _ in range(3):
        q, dq = thesis_robot.random_configuration(rng), rng.standard_normal(2)
        u1, dx1, _ = c.rhs(0.3, q, dq, x, 0)
        c._coriolis_basis = False
        try:
            u2, dx2, _ = c.rhs(0.3, q, dq, x, 0)
        finally:
            c._coriolis_basis = True
        np.testing.assert_allclose(u2, u1, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(dx2, dx1, rtol=1e-11, atol=1e-12)
        x = x + 0.01 * rng.standard_normal(x.size)
