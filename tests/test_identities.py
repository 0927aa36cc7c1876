"""Regressor identities of the default parametrization (docs/conventions.md#block-maps, #polarization), on Panda (fingers
locked), UR5, the thesis arm and random serial chains:

    Y θ + y0 = D v̇ + C v + φ      (3.3)      Y_D θ_D = D a   (3.13)
    Y_C θ_C = C b                  (3.10)     Ḋ − 2C skew-symmetric (Property 3)

with D, C, φ straight from the Robot (Pinocchio's CRBA, Coriolis matrix, gravity),
each θ block as large as the numeric rank of freshly sampled link-parameter
regressors, and the per-step bases (StepRegressors) agreeing with the single calls.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import mmac
from chains import chains
from mmac.regressors import BLOCKS, LinkRegressor, sample_block

ROBOTS = ("thesis_2link", "panda", "ur5")

#: identities are exact up to round-off: relative to the size of the terms
EXACT = 1e-10
#: Ḋ by central differences with step h = 1e-6: truncation O(h²), round-off O(ε/h)
FD_STEP = 1e-6
FD_RTOL = 1e-6
#: numeric rank: singular values of the column-normalized sample matrix above
#: RANK_RTOL × the largest. Measured on every robot here: kept ≥ 1e-3, dropped ≤ 1e-14.
RANK_RTOL = 1e-8
#: the gap required between the smallest kept and the largest dropped singular value
RANK_GAP = 1e6

CHAIN_SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _close(lhs, rhs, rtol=EXACT, scale=None):
    lhs, rhs = np.asarray(lhs), np.asarray(rhs)
    ref = max(1.0, np.abs(rhs).max(initial=0.0)) if scale is None else max(1.0, scale)
    err = np.abs(lhs - rhs).max(initial=0.0)
    assert err <= rtol * ref, f"mismatch {err:.3g} > {rtol:.1g} × {ref:.3g}"


def _state(robot, rng):
    n = robot.nv
    q = robot.random_configuration(rng)
    dq, v, dv, a, b = (rng.standard_normal(n) for _ in range(5))
    return q, dq, v, dv, a, b


# ------------------------------------------------------------------ checks
def check_identities(robot, par, rng, count=5):
    """(3.3), (3.13), (3.10) with the single-call regressors."""
    for _ in range(count):
        q, dq, v, dv, a, b = _state(robot, rng)
        D, C, phi = robot.mass_matrix(q), robot.coriolis(q, dq), robot.gravity(q)
        rhs = D @ dv + C @ v + phi
        _close(par.Y(q, dq, v, dv) @ par.theta + par.known_torque(q, dq, v, dv), rhs)
        _close(par.Y_D(q, a) @ par.theta_D, D @ a)
        _close(par.Y_C(q, dq, b) @ par.theta_C, C @ b)
        # C b with C = Pinocchio's own Coriolis matrix, and (3.3) at v = q̇, v̇ = q̈
        # is inverse dynamics
        _close(par.Y(q, dq, dq, dv) @ par.theta, robot.inverse_dynamics(q, dq, dv))


def check_skew(robot, rng, count=5):
    """Ḋ − 2C is skew-symmetric, with Ḋ = dD/dt along q̇ by central differences.
    Returns the largest |Ḋ − 2C| seen (to check the property is not met trivially)."""
    biggest = 0.0
    for _ in range(count):
        q, dq, *_ = _state(robot, rng)
        Ddot = (robot.mass_matrix(q + FD_STEP * dq) - robot.mass_matrix(q - FD_STEP * dq)) / (2 * FD_STEP)
        C = robot.coriolis(q, dq)
        S = Ddot - 2 * C
        scale = max(np.abs(Ddot).max(), np.abs(C).max())
        _close(S + S.T, np.zeros_like(S), rtol=FD_RTOL, scale=scale)
        biggest = max(biggest, np.abs(S).max() / max(scale, 1e-300))
    return biggest


def numeric_rank(W, rtol=RANK_RTOL):
    """(rank, smallest kept σ, largest dropped σ) of W with columns scaled to unit norm
    (zero columns dropped), singular values relative to the largest."""
    norms = np.linalg.norm(W, axis=0)
    if norms.max(initial=0.0) == 0.0:
        return 0, 1.0, 0.0
    live = norms > 1e-12 * norms.max()
    s = np.linalg.svd(W[:, live] / norms[live], compute_uv=False)
    s = s / s[0]
    r = int(np.sum(s > rtol))
    kept = s[r - 1] if r else 1.0
    dropped = s[r] if r < s.size else 0.0
    return r, kept, dropped


def check_ranks(robot, par, seed=987654):
    """Every θ block has as many entries as the numeric rank of its sampled π-level
    regressor (restricted to the free link parameters), with a clear gap."""
    reg = LinkRegressor(robot)
    rng = np.random.default_rng(seed)  # parametrize samples with seed 0
    free = [robot.parameter_names.index(n) for n in par.free]
    gaps = {}
    for block in BLOCKS:
        W = sample_block(reg, block, rng, max(30, 10 * robot.nv))[:, free]
        r, kept, dropped = numeric_rank(W)
        assert par.blocks[block].m == r, f"{block}: {par.blocks[block].m} parameters, numeric rank {r}"
        assert kept >= RANK_GAP * max(dropped, 1e-300) or dropped == 0.0, f"{block}: no clear rank gap ({kept:.3g} vs {dropped:.3g})"
        assert kept > 1e-6, f"{block}: smallest kept singular value {kept:.3g} is too close to the tolerance"
        gaps[block] = (kept, dropped)
    return gaps


def check_step(robot, par, rng, count=3):
    """StepRegressors agree with the single-call regressors and the robot."""
    for _ in range(count):
        q, dq, v, dv, a, b = _state(robot, rng)
        st = par.step(q, dq, v, dv)
        D, C = robot.mass_matrix(q), robot.coriolis(q, dq)
        assert st.Y.shape == (robot.nv, par.m)
        assert st.YD.shape == (robot.nv, robot.nv, par.m_D)
        assert st.YC.shape == (robot.nv, robot.nv, par.m_C)
        _close(st.Y, par.Y(q, dq, v, dv), scale=np.abs(st.Y).max(initial=0.0))
        _close(st.y0, par.known_torque(q, dq, v, dv))
        _close(st.Y_D(a), par.Y_D(q, a), scale=np.abs(st.Y_D(a)).max(initial=0.0))
        _close(st.Y_C(b), par.Y_C(q, dq, b), scale=np.abs(st.Y_C(b)).max(initial=0.0))
        _close(st.D_hat(par.theta_D), D)
        _close(st.C_hat(par.theta_C), C)
        _close(st.D, D)
        _close(st.C, C)
        _close(par.D_hat(q, par.theta_D), D)
        # batched over N models: rows of the batch are the single evaluations
        A = np.stack([a, b, v])
        _close(st.Y_D(A)[1], st.Y_D(b), scale=np.abs(st.Y_D(b)).max(initial=0.0))
        thetas = np.stack([par.theta_D, 2 * par.theta_D])
        _close(st.D_hat(thetas)[1], 2 * D - st.D0)


# ------------------------------------------------------------------ named robots
@pytest.mark.parametrize("name", ROBOTS)
def test_identities(name, named_robots, default_parametrizations, rng):
    check_identities(named_robots[name], default_parametrizations[name], rng)


@pytest.mark.parametrize("name", ROBOTS)
def test_default_has_no_known_remainder(name, named_robots, default_parametrizations, rng):
    par = default_parametrizations[name]
    assert not par.has_known
    assert len(par.free) == 10 * named_robots[name].nv
    q, dq, v, dv, *_ = _state(named_robots[name], rng)
    np.testing.assert_array_equal(par.known_torque(q, dq, v, dv), 0.0)


@pytest.mark.parametrize("name", ROBOTS)
def test_skew_symmetry(name, named_robots, rng):
    # Ḋ − 2C is far from zero on these arms, so its skew-symmetry is a real check
    assert check_skew(named_robots[name], rng) > 0.1


@pytest.mark.parametrize("name", ROBOTS)
def test_block_sizes_are_numeric_ranks(name, named_robots, default_parametrizations):
    check_ranks(named_robots[name], default_parametrizations[name])


@pytest.mark.parametrize("name", ROBOTS)
def test_step_regressors(name, named_robots, default_parametrizations, rng):
    check_step(named_robots[name], default_parametrizations[name], rng)


@pytest.mark.parametrize("name", ROBOTS)
def test_thetas_of_own_parameters(name, named_robots, default_parametrizations):
    par = default_parametrizations[name]
    th, thD, thC = par.thetas_of(named_robots[name].dynamic_parameters())
    np.testing.assert_allclose(th, par.theta, rtol=0, atol=1e-14 * max(1.0, np.abs(par.theta).max()))
    np.testing.assert_allclose(thD, par.theta_D, rtol=0, atol=1e-14 * max(1.0, np.abs(par.theta_D).max()))
    np.testing.assert_allclose(thC, par.theta_C, rtol=0, atol=1e-14 * max(1.0, np.abs(par.theta_C).max()))


def test_known_rank_counts():
    """The default thesis-arm parametrization (no declared zeros) has the 2R arm's
    textbook base sets: D and the inertial block θ1, θ2 and the first moments mx2, my2
    (4); gravity mx1 + l1 m2, my1, mx2, my2 (4); C mx2, my2 (2)."""
    par = mmac.parametrize(mmac.load_robot("thesis_2link"))
    assert [par.blocks[b].m for b in BLOCKS] == [4, 4, 4, 2]


# ------------------------------------------------------------------ random chains
@CHAIN_SETTINGS
@given(chains())
def test_random_chain_identities(chain):
    robot = mmac.load_robot(chain.path)
    assert robot.nv == chain.nv
    assert robot.joint_names == list(chain.joint_names)
    assert robot.link_names == list(chain.link_names)
    par = mmac.parametrize(robot)
    rng = np.random.default_rng(chain.nv)
    check_identities(robot, par, rng, count=3)
    check_skew(robot, rng, count=3)
    check_step(robot, par, rng, count=2)
    check_ranks(robot, par)


# ------------------------------------------------------------------ robot basics
PANDA_ARM_JOINTS = [f"panda_joint{k}" for k in range(1, 8)]


def check_forward_inverse(robot, rng, count=5):
    """ABA inverts RNEA, and RNEA is D q̈ + C q̇ + φ."""
    for _ in range(count):
        q, dq, _, ddq, *_ = _state(robot, rng)
        tau = robot.inverse_dynamics(q, dq, ddq)
        _close(tau, robot.mass_matrix(q) @ ddq + robot.coriolis(q, dq) @ dq + robot.gravity(q))
        D = robot.mass_matrix(q)
        # q̈ error bounded by cond(D) × round-off
        _close(robot.forward_dynamics(q, dq, tau), ddq, rtol=EXACT * np.linalg.cond(D))
        _close(robot.kinetic_energy(q, dq), 0.5 * dq @ D @ dq)


def check_gravity_is_potential_gradient(robot, rng, count=3, h=1e-6):
    for _ in range(count):
        q = robot.random_configuration(rng)
        grad = np.array(
            [(robot.potential_energy(q + h * e) - robot.potential_energy(q - h * e)) / (2 * h) for e in np.eye(robot.nv)]
        )
        phi = robot.gravity(q)
        _close(grad, phi, rtol=1e-6, scale=np.abs(phi).max())


def test_panda_locked_fingers(panda):
    assert panda.nv == 7
    assert panda.model.nq == 7
    assert panda.joint_names == PANDA_ARM_JOINTS
    assert not any("finger" in n for n in panda.joint_names)
    assert panda.link_names == [f"panda_link{k}" for k in range(1, 8)]
    assert all(j.kind == "revolute" for j in panda.joints)
    assert len(panda.parameter_names) == 70 and panda.parameter_names[60] == "panda_link7.m"
    # the locked hand and fingers are merged into link 7: no mass lost
    import pinocchio as pin

    full = pin.buildModelFromUrdf(str(panda.urdf_path))
    assert full.nv == 9
    total = sum(I.mass for I in full.inertias)
    assert sum(I.mass for I in panda.model.inertias) == pytest.approx(total, rel=1e-14)
    hand = [full.inertias[full.getJointId(n)].mass for n in ("panda_finger_joint1", "panda_finger_joint2")]
    assert panda.dynamic_parameters()[60] > full.inertias[full.getJointId("panda_joint7")].mass + sum(hand) - 1e-12
    # joint ranges are the URDF's limits
    assert np.all(panda.lower < panda.upper)
    np.testing.assert_allclose(panda.lower, full.lowerPositionLimit[:7])
    np.testing.assert_allclose(panda.upper, full.upperPositionLimit[:7])


def test_random_configuration_in_range(named_robots, rng):
    for robot in named_robots.values():
        for _ in range(20):
            q = robot.random_configuration(rng)
            assert q.shape == (robot.nv,)
            assert np.all(q >= robot.lower) and np.all(q <= robot.upper)


def test_continuous_joints():
    """Continuous joints are (cos, sin) in Pinocchio, one angle in mmac; the continuous
    double pendulum has the same dynamics as the revolute one."""
    cont = mmac.load_robot("double_pendulum_continuous")
    rev = mmac.load_robot("double_pendulum")
    assert cont.nv == 2 and cont.model.nq == 4
    assert [j.kind for j in cont.joints] == ["continuous", "continuous"]
    assert [j.kind for j in rev.joints] == ["revolute", "revolute"]
    np.testing.assert_array_equal(cont.dynamic_parameters(), rev.dynamic_parameters())
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, dq, _, ddq, *_ = _state(cont, rng)
        assert q.shape == (2,)
        np.testing.assert_allclose(cont.configuration(q), [np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])])
        np.testing.assert_allclose(cont.mass_matrix(q), rev.mass_matrix(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(cont.coriolis(q, dq), rev.coriolis(q, dq), rtol=0, atol=1e-14)
        np.testing.assert_allclose(cont.gravity(q), rev.gravity(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(cont.inverse_dynamics(q, dq, ddq), rev.inverse_dynamics(q, dq, ddq), rtol=0, atol=1e-13)
        # periodic in each angle
        shifted = q + 2 * np.pi * np.array([1, -3])
        np.testing.assert_allclose(cont.mass_matrix(shifted), cont.mass_matrix(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(cont.gravity(shifted), cont.gravity(q), rtol=0, atol=1e-13)
    par = mmac.parametrize(cont)
    check_identities(cont, par, rng)
    check_skew(cont, rng)
    check_step(cont, par, rng)
    check_forward_inverse(cont, rng)


@pytest.mark.parametrize("name", ROBOTS)
def test_forward_dynamics_inverts_inverse_dynamics(name, named_robots, rng):
    check_forward_inverse(named_robots[name], rng)


@pytest.mark.parametrize("name", ROBOTS)
def test_gravity_is_gradient_of_potential(name, named_robots, rng):
    check_gravity_is_potential_gradient(named_robots[name], rng)


def test_shape_errors(thesis_robot):
    # q is one coordinate per joint: Pinocchio's nq-sized configuration is refused,
    # also where nq ≠ nv (continuous joints) and it would otherwise be misread
    cont = mmac.load_robot("double_pendulum_continuous")
    with pytest.raises(mmac.ShapeError):
        cont.mass_matrix(np.array([1.0, 0.0, 1.0, 0.0]))
    with pytest.raises(mmac.ShapeError):
        cont.gravity(np.zeros(3))
    with pytest.raises(mmac.ShapeError):
        thesis_robot.mass_matrix(np.zeros(3))
    with pytest.raises(mmac.ShapeError):
        thesis_robot.with_parameters(np.ones(3))
    with pytest.raises(mmac.ShapeError):
        thesis_robot.with_payload(1.0, com=(0.0, 0.0))


def test_with_parameters_round_trip(ur5, rng):
    same = ur5.with_parameters(ur5.dynamic_parameters())
    np.testing.assert_array_equal(same.dynamic_parameters(), ur5.dynamic_parameters())
    assert same.joint_names == ur5.joint_names and same.link_names == ur5.link_names
    q, dq, *_ = _state(ur5, rng)
    _close(same.mass_matrix(q), ur5.mass_matrix(q))
    heavy = ur5.with_payload(2.0, com=(0.0, 0.0, 0.1))
    assert heavy.dynamic_parameters()[50] == pytest.approx(ur5.dynamic_parameters()[50] + 2.0)
    np.testing.assert_array_equal(heavy.dynamic_parameters()[:50], ur5.dynamic_parameters()[:50])
    check_forward_inverse(heavy, rng, count=2)


@CHAIN_SETTINGS
@given(chains())
def test_random_chain_basics(chain):
    robot = mmac.load_robot(chain.path)
    assert [j.kind for j in robot.joints] == list(chain.joint_types)
    assert robot.model.nq == robot.nv + chain.joint_types.count("continuous")
    rng = np.random.default_rng(3)
    check_forward_inverse(robot, rng, count=3)
    check_gravity_is_potential_gradient(robot, rng, count=2)


@pytest.mark.parametrize("name", ["thesis_2link", "ur5", "double_pendulum_continuous"])
def test_mass_matrices_of_a_trajectory(name, named_robots, rng):
    robot = named_robots.get(name) or mmac.load_robot(name)
    Q = np.array([robot.random_configuration(rng) for _ in range(6)])
    M = robot.mass_matrices(Q)
    assert M.shape == (6, robot.nv, robot.nv)
    for q, D in zip(Q, M):
        np.testing.assert_array_equal(D, robot.mass_matrix(q))
    assert robot.mass_matrices(Q[:0]).shape == (0, robot.nv, robot.nv)
    with pytest.raises(mmac.ShapeError, match=rf"Q: expected shape \(T, {robot.nv}\)"):
        robot.mass_matrices(Q[:, :1])
    bad = Q.copy()
    bad[3, 0] = np.nan
    with pytest.raises(mmac.ShapeError, match="non-finite entry in row 3"):
        robot.mass_matrices(bad)
