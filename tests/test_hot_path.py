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
    # D̂ from the rows j ≥ k of the inertia basis (D is symmetric): exactly symmetric
    np.testing.assert_array_equal(c._D_hat, c._D_hat.transpose(0, 2, 1))
    for i in range(N):
        close(c._D_hat[i], par.D_hat(q, theta_D[i]))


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


# ------------------------------------------------------------- compiled pieces
def test_batched_fill_is_the_separate_calls_exactly(rng):
    """Arms with nv ≤ BATCH_MAX_NV evaluate the 3 nv zero-gravity regressors of a step in
    one call on a model of copies (regressors.copies); the result is the separate calls',
    bit for bit, on a revolute-prismatic-continuous chain and on the thesis arm."""
    import sys
    from pathlib import Path

    from mmac.regressors import BATCH_MAX_NV, LinkRegressor

    sys.path.insert(0, str(Path(__file__).parent))
    from chains import write_urdf

    links = "".join(f'<link name="l{k}"><inertial><mass value="{1 + k}"/><origin xyz="0.1 0.02 {0.05 * k}"/>'
                    f'<inertia ixx="0.03" iyy="0.025" izz="0.02" ixy="0.001" ixz="0" iyz="0.002"/></inertial></link>'
                    for k in range(1, 4))
    joints = "".join(f'<joint name="j{k}" type="{t}"><parent link="l{k - 1}"/><child link="l{k}"/>'
                     f'<origin xyz="0 0.1 0.3" rpy="0.1 0 0.2"/><axis xyz="{a}"/>'
                     + ('<limit lower="-1" upper="1" effort="1" velocity="1"/>' if t != "continuous" else "") + "</joint>"
                     for k, (t, a) in enumerate([("revolute", "0 0 1"), ("prismatic", "0.6 0 0.8"), ("continuous", "1 0 0")], 1))
    chain = mmac.load_robot(write_urdf(f'<robot name="rpc"><link name="l0"/>{links}{joints}</robot>', "rpc"))
    for robot in (chain, mmac.load_robot("thesis_2link")):
        assert robot.nv <= BATCH_MAX_NV
        batched, separate = LinkRegressor(robot), LinkRegressor(robot)
        assert batched._batch is not None
        separate._batch = None
        for _ in range(3):
            q, dq = robot.random_configuration(rng), rng.standard_normal(robot.nv)
            for a, b in zip(batched.evaluate(q, dq), separate.evaluate(q, dq)):
                np.testing.assert_array_equal(a, b)


def test_copies_model_is_block_diagonal(thesis_robot, rng):
    from mmac.regressors import copies

    m0 = thesis_robot.model.copy()
    m0.gravity = pin.Motion.Zero()
    big = copies(m0, 3)
    n, p = thesis_robot.nv, 10 * thesis_robot.nv
    q, v, a = (rng.standard_normal(3 * n) for _ in range(3))
    W = pin.computeJointTorqueRegressor(big, big.createData(), q, v, a)
    d0 = m0.createData()
    for c in range(3):
        block = pin.computeJointTorqueRegressor(m0, d0, q[c * n : (c + 1) * n], v[c * n : (c + 1) * n], a[c * n : (c + 1) * n])
        np.testing.assert_array_equal(W[c * n : (c + 1) * n, c * p : (c + 1) * p], block)
        W[c * n : (c + 1) * n, c * p : (c + 1) * p] = 0.0
    assert not W.any()


def test_compiled_solve_and_products(rng):
    """The kernel's own small solve (Gaussian elimination, NaN on a singular matrix, not an
    exception) and its product (loops below a size, BLAS above) against numpy."""
    from mmac.control.linalg import matmul as _matmul
    from mmac.control.linalg import matvec as _matvec
    from mmac.control.linalg import solve as _solve

    for n in (1, 2, 5, 7):
        A = rng.standard_normal((n, n)) + n * np.eye(n)
        b = rng.standard_normal(n)
        np.testing.assert_allclose(_solve(A, b, np.empty((n, n)), np.empty(n)), np.linalg.solve(A, b), rtol=1e-12)
    x = _solve(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2), np.empty((2, 2)), np.empty(2))
    assert np.all(np.isnan(x))
    x = _solve(np.array([[np.nan, 0.0], [0.0, 1.0]]), np.ones(2), np.empty((2, 2)), np.empty(2))
    assert not np.all(np.isfinite(x))
    for shape in ((3, 4, 2), (8, 70, 49)):  # loops, then BLAS
        A, B = rng.standard_normal(shape[:2]), rng.standard_normal(shape[1:])
        np.testing.assert_allclose(_matmul(A, B, np.empty((shape[0], shape[2]))), A @ B, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_matmul(A, B.T.copy().T, np.empty((shape[0], shape[2]))), A @ B, rtol=1e-12, atol=1e-12)
    A, v = rng.standard_normal((4, 3)), rng.standard_normal(3)
    np.testing.assert_allclose(_matvec(A, v, np.empty(4)), A @ v, rtol=1e-12)


def test_the_kernel_runs_as_plain_python_too(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same functions as Python (for a debugger): same torque
    and state derivative as the compiled run."""
    import subprocess
    import sys

    code = ("import numpy as np, mmac.thesis as th\n"
            "c = th.controller('I', 'multiple'); x = c.initial_state() + 0.01\n"
            "u, dx, s = c.rhs(0.3, np.array([0.3, 0.4]), np.array([0.1, -0.2]), x, 1)\n"
            "np.save(__import__('sys').argv[1], np.concatenate((u, dx, s.ravel())))\n")
    outs = []
    for flag in ("0", "1"):
        out = tmp_path / f"jit{flag}.npy"
        env = dict(__import__("os").environ, NUMBA_DISABLE_JIT=flag)
        subprocess.run([sys.executable, "-c", code, str(out)], check=True, env=env, timeout=300)
        outs.append(np.load(out))
    np.testing.assert_allclose(outs[1], outs[0], rtol=1e-12, atol=1e-12)


def test_read_only_trajectory_values_give_the_same_step(thesis_robot):
    """A trajectory returning read-only arrays (as SetPoint's are) is evaluated through
    writable copies (the compiled step is compiled once, for writable arrays), with
    the same result."""
    def ro(t):
        out = (np.array([1.0 + t, 0.5]), np.array([1.0, 0.0]), np.zeros(2))
        for a in out:
            a.flags.writeable = False
        return out

    def rw(t):
        return np.array([1.0 + t, 0.5]), np.array([1.0, 0.0]), np.zeros(2)

    c = mmac.thesis.controller("I", "multiple", robot=thesis_robot)
    x, q, dq = c.initial_state(), np.array([0.3, 0.4]), np.array([0.1, -0.2])
    c.reset(trajectory=ro)
    a = c.rhs(0.2, q, dq, x, 1)
    c.reset(trajectory=rw)
    b = c.rhs(0.2, q, dq, x, 1)
    for u, v in zip(a, b):
        np.testing.assert_array_equal(u, v)
    assert not mmac.SetPoint([1.0, 2.0])(0.0)[0].flags.writeable  # SetPoint's own values stay read-only
