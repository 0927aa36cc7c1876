"""Unit tests of the controllers: equations, switching logic, validation, real-time object."""

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac.control import AdaptiveController, AdaptiveModel, NominalController
from mmac.control.kernels import project
from mmac.trajectories import MinimumJerk, SetPoint, as_trajectory


@pytest.fixture(scope="module")
def arm():
    robot = mmac.load_robot("thesis_2link")
    return robot, th.parametrization(robot)


def test_projection_3_36_cases():
    lo, hi = np.array([0.0, 0.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0, 1.0])
    x = np.array([0.5, 0.0, 1.0, 0.0])
    g = np.array([-3.0, -2.0, 2.0, 5.0])
    # inside: free; at lower with g<0: stopped; at upper with g>0: stopped; at lower with g>=0: free
    np.testing.assert_array_equal(project(x, g, lo, hi), [-3.0, 0.0, 0.0, 5.0])
    # erratum (docs/conventions.md#erratum-3-36): at the upper bound with g <= 0 the law is free
    np.testing.assert_array_equal(project(np.array([1.0]), np.array([-1.0]), lo[:1], hi[:1]), [-1.0])
    # (3.37): (θ - θ*) f <= 0 for any θ* in the box
    rng = np.random.default_rng(0)
    for _ in range(200):
        xs = rng.choice([0.0, 1.0, 0.3], size=4)
        gs = rng.standard_normal(4)
        f = project(xs, gs, lo, hi) - gs
        star = rng.uniform(0, 1, 4)
        assert np.all((xs - star) * f <= 1e-15)


def test_active_predictor_reduces_to_3_42_and_inactive_use_own_D_hat(arm):
    robot, par = arm
    c = th.controller("II", "multiple", robot=robot)
    c.reset()
    c.update(0.0, th.Q0, th.DQ0)
    x = c.loop.x.copy()
    u, dx, s_tilde = c.rhs(0.0, th.Q0, th.DQ0, x, 0)
    s_hat, theta, theta_D, theta_C, J = c.unpack(x)
    ds = c.unpack(dx)[0]
    np.testing.assert_allclose(ds[0], -0.8 * s_hat[0], atol=1e-12)  # (3.42)
    # inactive model i: D̂_(i) dŝ_(i) + Ĉ_(i) ŝ_(i) = u − Y θ_(i) + K0 s̃_(i)  (4.1)
    e, de, v, dv, s = c.signals(0.0, th.Q0, th.DQ0)
    for i in (1, 2):
        lhs = par.D_hat(th.Q0, theta_D[i]) @ ds[i] + par.Y_C(th.Q0, th.DQ0, s_hat[i]) @ theta_C[i]
        rhs = u - par.Y(th.Q0, th.DQ0, v, dv) @ theta[i] + s_tilde[i]
        np.testing.assert_allclose(lhs, rhs, atol=1e-10)
    np.testing.assert_allclose(s_tilde, s[None] - s_hat)


def test_candidate_control_is_3_40(arm):
    robot, par = arm
    c = th.controller("I", "single", robot=robot)
    q, dq = np.array([0.3, -0.7]), np.array([0.2, 1.1])
    c.reset()
    u = c.update(0.0, q, dq)
    e, de, v, dv, s = c.signals(0.0, q, dq)
    st = c.state
    sh, sT = st.s_hat[0], st.s_tilde[0]
    expected = (
        par.Y(q, dq, v, dv) @ st.theta[0] - sT - par.D_hat(q, st.theta_D[0]) @ (0.8 * sh) + par.Y_C(q, dq, sh) @ st.theta_C[0]
    )
    np.testing.assert_allclose(u, expected, atol=1e-12)


def test_single_model_is_N_equal_1_of_the_same_class(arm):
    robot, par = arm
    single = th.controller("I", "single", robot=robot)
    multi = th.controller("I", "multiple", robot=robot)
    assert type(single) is type(multi) is AdaptiveController
    assert single.N == 1 and multi.N == 3
    # model 1 of the multiple scheme evolves exactly as the single model while it is applied
    q, dq = th.Q0.copy(), th.DQ0.copy()
    for k in range(5):
        u1 = single.update(k * 1e-3, q, dq)
        u3 = multi.update(k * 1e-3, q, dq)
        np.testing.assert_allclose(u1, u3, atol=1e-13)
        q, dq = q + 1e-3 * dq, dq + 1e-3 * robot.forward_dynamics(q, dq, u1)
    np.testing.assert_allclose(single.state.theta[0], multi.state.theta[0], atol=1e-13)


def test_theta_D0_outside_box_is_clipped_with_warning(arm):
    robot, par = arm
    models = th.models("I", "multiple")
    with pytest.warns(UserWarning, match="outside its projection box"):
        c = AdaptiveController(par, models, theta_D_bounds=th.THETA_D_BOUNDS, dt=1e-3, trajectory=th.trajectory("I"))
    lo, hi = th.THETA_D_BOUNDS
    np.testing.assert_allclose(c.state.theta_D[0], np.clip([0.01, 0.01, 0.01], lo, hi))
    np.testing.assert_allclose(c.state.theta_D[1], hi)


def test_dwell_time_counts_integer_ticks_and_first_switch_at_T_min(arm):
    robot, par = arm
    dt = 1e-3
    c = th.controller("I", "multiple", robot=robot, dt=dt, T_min=0.5)
    assert c.dwell_ticks == 500
    # force J so that model 3 is best from the start
    c.reset()
    c.loop.x[c._J] = [1.0, 2.0, 0.5]
    for k in range(499):
        c.decide(k, k * dt, c.loop.x)
        assert c.sigma == 0
    c.decide(500, 0.5, c.loop.x)
    assert c.sigma == 2
    assert c.state.switches[0].tick == 500 and c.state.switches[0].from_model == 0
    # the next switch waits another 500 ticks
    c.loop.x[c._J] = [0.1, 2.0, 0.5]
    c.decide(999, 0.999, c.loop.x)
    assert c.sigma == 2
    c.decide(1000, 1.0, c.loop.x)
    assert c.sigma == 0


def test_least_cost_is_the_numpy_switching_rule(rng):
    """least_cost (4.17) is argmin with strict improvement, on costs with ties and NaNs
    (also on the strided view of the costs in a flat state)."""
    from mmac.control.switching import least_cost

    for _ in range(300):
        N, K = int(rng.integers(1, 6)), int(rng.integers(1, 4))
        x = rng.standard_normal(N * K)
        J = rng.choice([0.0, 1.0, 2.0, np.nan], size=N, p=[0.3, 0.3, 0.3, 0.1]) if rng.random() < 0.5 else rng.random(N)
        x[K - 1 :: K] = J
        sigma = int(rng.integers(N))
        best = int(J.argmin())
        expected = best if best != sigma and J[best] < J[sigma] else sigma
        assert least_cost(x[K - 1 :: K], sigma) == expected, (J, sigma)


def test_eps0_stops_switching_for_good(arm):
    robot, par = arm
    c = th.controller("I", "multiple", robot=robot, T_min=0.0, eps0=1e-3)
    c.reset()
    c.loop.x[c._J] = [5e-4, 2e-4, 1e-4]
    c.decide(1, 1e-3, c.loop.x)
    assert c.switching_stopped and c.sigma == 0
    c.loop.x[c._J] = [1.0, 2.0, 0.5]
    c.decide(2, 2e-3, c.loop.x)
    assert c.sigma == 0


def test_update_checks_rate_shapes_and_reset(arm):
    robot, par = arm
    c = th.controller("I", "single", robot=robot)
    with pytest.raises(mmac.ShapeError, match="q"):
        c.update(0.0, [0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(mmac.ShapeError, match="dq"):
        c.update(0.0, [0.0, 0.0], [np.nan, 0.0])
    c.update(0.0, th.Q0, th.DQ0)
    with pytest.raises(mmac.ConfigurationError, match="fixed rate"):
        c.update(0.0015, th.Q0, th.DQ0)
    with pytest.raises(mmac.ConfigurationError, match="missed 4 tick"):
        c.update(0.005, th.Q0, th.DQ0)
    c.update(0.001, th.Q0, th.DQ0)
    assert c.state.tick == 1
    c.reset()
    st = c.state
    assert st.tick == -1 and st.t is None and st.u is None and st.switches == []
    np.testing.assert_allclose(st.s_hat[0], th.S_HAT0)
    np.testing.assert_allclose(st.J, 0.0)


def test_update_outputs_are_never_overwritten_by_later_ticks(arm):
    """update() writes into reused buffers: what it hands out (the torque, a state
    snapshot, a sampled run's history) must still be a copy that later ticks leave alone."""
    robot, _ = arm
    c = th.controller("I", "multiple", robot=robot)
    q, dq = np.array(th.Q0, float), np.array(th.DQ0, float)
    kept = []
    for k in range(6):
        u = c.update(k * 1e-3, q + 0.01 * k, dq)
        st = c.state
        kept.append((u, u.copy(), st, st.s_tilde.copy(), st.theta_D.copy()))
    assert len({id(u) for u, *_ in kept}) == len(kept)
    for u, u0, st, s0, tD0 in kept:
        np.testing.assert_array_equal(u, u0)
        np.testing.assert_array_equal(st.s_tilde, s0)
        np.testing.assert_array_equal(st.theta_D, tD0)
    assert not np.array_equal(kept[0][3], kept[-1][3])  # s̃ moved: the check above is not vacuous
    res = mmac.simulate(robot, th.controller("I", "multiple", robot=robot), th.trajectory("I"), th.Q0, th.DQ0,
                        t_final=0.01, dt=1e-3, method="sampled")
    assert np.all(np.abs(np.diff(res.s_tilde, axis=0)).max(axis=(1, 2)) > 0)  # one s̃ per tick, not one buffer


def test_deepcopy_continues_the_run_exactly_and_independently(arm, panda):
    """copy.deepcopy of a controller mid-run (or of a parametrization) gives a working
    one: the copy continues exactly as the original would, and neither disturbs the
    other (their buffers are views of one another, which an element-wise copy breaks)."""
    import copy

    def ticks(c, k0, k1, robot):
        q0 = 0.5 * (robot.lower + robot.upper) if np.all(np.isfinite(robot.lower)) else np.zeros(robot.nv)
        return np.array([c.update(k * 1e-3, q0 + 0.1 * np.sin(k * 0.3), np.full(robot.nv, 0.2 * np.cos(k * 0.2)))
                         for k in range(k0, k1)])

    robot, _ = arm
    for make, rob in ((lambda: th.controller("I", "multiple", robot=robot), robot),
                      (lambda: AdaptiveController(mmac.parametrize(panda), [AdaptiveModel(mmac.parametrize(panda).theta * 1.1,
                                                  mmac.parametrize(panda).theta_D, mmac.parametrize(panda).theta_C)] * 2,
                                                  trajectory=mmac.Sinusoid(np.zeros(panda.nv), 0.2, 1.0)), panda)):
        reference = make()
        expected = ticks(reference, 0, 8, rob)
        c = make()
        ticks(c, 0, 4, rob)
        twin = copy.deepcopy(c)
        np.testing.assert_array_equal(ticks(twin, 4, 8, rob), expected[4:])
        np.testing.assert_array_equal(ticks(c, 4, 8, rob), expected[4:])  # the original, after its twin ran
    par = th.parametrization(robot)
    twin = copy.deepcopy(par)
    q, dq, v, dv = np.array([0.3, -0.2]), np.array([0.5, 0.1]), np.array([0.2, 0.4]), np.array([-1.0, 0.3])
    np.testing.assert_array_equal(twin.Y(q, dq, v, dv), par.Y(q, dq, v, dv))
    np.testing.assert_array_equal(twin.step(q, dq, v, dv).R, par.step(q, dq, v, dv).R)


def test_settings_held_by_the_compiled_step_refuse_assignment(arm):
    """The gains, boxes, Λ, λ, T_min and ε0 are bound into the compiled step at
    construction: assigning one later is refused by name, not silently ignored."""
    robot, _ = arm
    c = th.controller("I", "multiple", robot=robot)
    u0 = c.update(0.0, th.Q0, th.DQ0)
    for name in ("Lambda", "K0", "Lambda1", "Gamma", "Gamma_D", "Gamma_C", "theta_D_bounds", "theta_bounds",
                 "theta_C_bounds", "lam", "T_min", "eps0"):
        before = getattr(c, name)
        with pytest.raises(mmac.ConfigurationError, match=f"{name} is fixed once the controller is built"):
            setattr(c, name, before)
    c.reset()
    np.testing.assert_array_equal(c.update(0.0, th.Q0, th.DQ0), u0)


def test_configuration_errors(arm):
    robot, par = arm
    good = th.models("I", "single")[0]
    with pytest.raises(mmac.ShapeError, match="model 1 theta"):
        AdaptiveController(par, [AdaptiveModel([1.0, 2.0], good.theta_D, good.theta_C)], dt=1e-3)
    with pytest.raises(mmac.ConfigurationError, match="K0"):
        AdaptiveController(par, [AdaptiveModel(good.theta, good.theta_D, good.theta_C, K0=-1.0)], dt=1e-3)
    with pytest.raises(mmac.ConfigurationError, match="Lambda1"):
        AdaptiveController(par, [AdaptiveModel(good.theta, good.theta_D, good.theta_C, Lambda1=[1.0, -1.0])], dt=1e-3)
    with pytest.raises(mmac.ConfigurationError, match="diagonal"):
        AdaptiveController(
            par,
            [AdaptiveModel(good.theta, [0.3, 0.02, 0.01], good.theta_C, Gamma_D=np.ones((3, 3)) + np.eye(3))],
            theta_D_bounds=th.THETA_D_BOUNDS,
            dt=1e-3,
        )
    with pytest.raises(mmac.ConfigurationError, match="lower > upper"):
        AdaptiveController(par, [good], theta_D_bounds=([1.0, 0, 0], [0.0, 1, 1]), dt=1e-3)
    with pytest.raises(mmac.ConfigurationError, match="models"):
        AdaptiveController(par, [], dt=1e-3)
    c = AdaptiveController(par, [AdaptiveModel(good.theta, [0.3, 0.02, 0.01], good.theta_C)], dt=1e-3)
    with pytest.raises(mmac.ConfigurationError, match="trajectory"):
        c.update(0.0, th.Q0, th.DQ0)


def test_nominal_controller_gives_3_6(arm):
    """With (3.5) applied, D(ṡ + Λ1 s) = 0: ṡ = −Λ1 s along the plant."""
    robot, par = arm
    traj = th.trajectory("II")
    c = NominalController(par, Lambda=1.0, Lambda1=0.8, dt=1e-3, trajectory=traj)
    q, dq = np.array([0.4, 0.9]), np.array([0.3, -0.2])
    u = c.update(0.0, q, dq)
    ddq = robot.forward_dynamics(q, dq, u)
    qd, dqd, ddqd = traj(0.0)
    s = (dq - dqd) + (q - qd)
    ds = (ddq - ddqd) + (dq - dqd)
    np.testing.assert_allclose(ds, -0.8 * s, atol=1e-10)


def test_trajectories():
    sp = SetPoint([np.pi, np.pi / 2])
    qd, dqd, ddqd = sp(3.0)
    np.testing.assert_allclose(qd, [np.pi, np.pi / 2])
    assert not dqd.any() and not ddqd.any()
    sin = th.trajectory("II")
    t = 0.7
    qd, dqd, ddqd = sin(t)
    np.testing.assert_allclose(qd, [np.pi / 3 + np.sin(t), np.pi / 6 + np.cos(t)])
    np.testing.assert_allclose(dqd, [np.cos(t), -np.sin(t)])
    np.testing.assert_allclose(ddqd, [-np.sin(t), -np.cos(t)])
    mj = MinimumJerk([0.0, 1.0], [1.0, -1.0], 2.0)
    np.testing.assert_allclose(mj(0.0)[0], [0.0, 1.0])
    np.testing.assert_allclose(mj(2.0)[0], [1.0, -1.0])
    np.testing.assert_allclose(mj(5.0)[1], 0.0)
    np.testing.assert_allclose(mj(1.0)[0], [0.5, 0.0])
    # derivatives consistent by finite differences
    h = 1e-6
    for traj in (sin, mj):
        for t in (0.3, 1.1):
            q1, dq1, _ = traj(t - h)
            q2, dq2, _ = traj(t + h)
            np.testing.assert_allclose((q2 - q1) / (2 * h), traj(t)[1], atol=1e-6)
            np.testing.assert_allclose((dq2 - dq1) / (2 * h), traj(t)[2], atol=1e-5)
    user = as_trajectory(lambda t: (np.ones(2) * t, np.ones(2), np.zeros(2)), 2)
    np.testing.assert_allclose(user(2.0)[0], [2.0, 2.0])


def test_small_product_kernels_are_the_matrix_products(rng):
    """dot_rows (A Wᵀ) and axpy_rows (A B), the loops of the small products, equal
    numpy's products to round-off on every shape class their blocking splits (odd row
    counts, remainders of 4 and 8), and matmul / matmul_t on both sides of the BLAS
    threshold."""
    from mmac.control.linalg import axpy_rows as _axpy_rows
    from mmac.control.linalg import dot_rows as _dot_rows
    from mmac.control.linalg import matmul as _matmul
    from mmac.control.linalg import matmul_t as _matmul_t

    for N in (1, 2, 3, 8):
        for C in (1, 5, 8, 13, 70):
            for R in (1, 3, 4, 7, 49):
                A, W, B = rng.standard_normal((N, C)), rng.standard_normal((R, C)), rng.standard_normal((C, R))
                scale = np.abs(A).sum(axis=1).max() * max(np.abs(W).max(), np.abs(B).max())
                for got, want in ((_dot_rows(A, W, np.empty((N, R))), A @ W.T), (_axpy_rows(A, B, np.empty((N, R))), A @ B),
                                  (_matmul_t(A, W, np.empty((N, R))), A @ W.T), (_matmul(A, B, np.empty((N, R))), A @ B)):
                    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * scale)


def test_compiled_sinusoid_is_its_numpy_formula_bit_for_bit(rng):
    a, w, phi, off = rng.uniform(0.1, 2, 5), rng.uniform(0.1, 3, 5), rng.uniform(-3, 3, 5), rng.uniform(-1, 1, 5)
    traj = mmac.Sinusoid(off, a, w, phi)
    for t in (0.0, 0.37, 12.5, 1e4, 3):  # an int t too
        arg = w * t + phi
        want = (off + a * np.sin(arg), (a * w) * np.cos(arg), (-a * w**2) * np.sin(arg))
        got = traj(t)
        for g, e in zip(got, want):
            assert g.shape == (5,) and g.flags.writeable and np.array_equal(g, e)
    first = traj(0.5)
    first[0][:] = 99.0  # fresh arrays at every call: a caller's edit changes nothing
    assert np.array_equal(traj(0.5)[0], off + a * np.sin(w * 0.5 + phi))
    with pytest.raises(mmac.ShapeError, match="q_d"):
        as_trajectory(lambda t: (np.ones(3), np.ones(2), np.zeros(2)), 2)
    with pytest.raises(mmac.ConfigurationError):
        as_trajectory(lambda t: 1.0, 2)
