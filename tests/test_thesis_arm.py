"""The thesis arm against the thesis's closed-form model (docs/conventions.md#reproduction-case; thesis (3.43)–(3.50)).

Everything on the right-hand side is written here by hand from the thesis text,
independently of mmac: D (3.43), C (3.44), φ (3.45), θ* (3.46), Y (3.47), Y_C (3.48),
Y_D (3.49), and the printed values (3.50).
"""

from __future__ import annotations

import numpy as np
import pytest

import mmac
import mmac.thesis

# docs/conventions.md#reproduction-case / thesis 3.4.1
m1, m2 = 6.5225, 2.0458
l1 = 0.26
lc1, lc2 = 0.0983, 0.0229
I1, I2 = 0.1213, 0.0116
g = 9.81

TOL = 1e-12


def D_closed(q):
    """(3.43)."""
    c2 = np.cos(q[1])
    d11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2
    d12 = m2 * (lc2**2 + l1 * lc2 * c2) + I2
    d22 = m2 * lc2**2 + I2
    return np.array([[d11, d12], [d12, d22]])


def C_closed(q, dq):
    """(3.44)."""
    h = m2 * l1 * lc2 * np.sin(q[1])
    return np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])


def phi_closed(q):
    """(3.45), q1 from the horizontal."""
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array([(m1 * lc1 + m2 * l1) * g * c1 + m2 * lc2 * g * c12, m2 * lc2 * g * c12])


def theta_closed():
    """(3.46)."""
    return np.array(
        [
            m1 * lc1**2 + m2 * l1**2 + m2 * lc2**2 + I1 + I2,
            m2 * lc2**2 + I2,
            m2 * l1 * lc2,
            (m1 * lc1 + m2 * l1) * g,
            m2 * lc2 * g,
        ]
    )


def Y_closed(q, dq, v, dv):
    """(3.47)."""
    s2, c2 = np.sin(q[1]), np.cos(q[1])
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array(
        [
            [dv[0], dv[1], c2 * (2 * dv[0] + dv[1]) - s2 * dq[1] * v[0] - s2 * (dq[0] + dq[1]) * v[1], c1, c12],
            [0.0, dv[0] + dv[1], c2 * dv[0] + s2 * dq[0] * v[0], 0.0, c12],
        ]
    )


def Y_D_closed(q, a):
    """(3.49)."""
    c2 = np.cos(q[1])
    return np.array([[a[0], a[1], (2 * a[0] + a[1]) * c2], [0.0, a[0] + a[1], a[0] * c2]])


def Y_C_closed(q, dq, b):
    """(3.48)."""
    s2 = np.sin(q[1])
    return np.array([[-s2 * dq[1] * b[0] - s2 * (dq[0] + dq[1]) * b[1]], [s2 * dq[0] * b[0]]])


def random_states(rng, count=25):
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, 2)
        dq, v, dv, a, b = (rng.normal(scale=2.0, size=2) for _ in range(5))
        yield q, dq, v, dv, a, b


@pytest.fixture(scope="module")
def thesis_par(thesis_robot):
    return mmac.thesis.parametrization(thesis_robot)


def test_robot_structure(thesis_robot):
    assert thesis_robot.nv == 2
    assert thesis_robot.joint_names == ["joint1", "joint2"]
    assert thesis_robot.link_names == ["link1", "link2"]
    assert [j.kind for j in thesis_robot.joints] == ["revolute", "revolute"]


def test_dynamics_match_closed_form(thesis_robot, rng):
    for q, dq, _, _, _, _ in random_states(rng):
        np.testing.assert_allclose(thesis_robot.mass_matrix(q), D_closed(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(thesis_robot.coriolis(q, dq), C_closed(q, dq), rtol=0, atol=TOL)
        np.testing.assert_allclose(thesis_robot.gravity(q), phi_closed(q), rtol=0, atol=TOL)


def test_gravity_special_poses(thesis_robot):
    # arm horizontal: full gravity torque; arm straight up: none
    np.testing.assert_allclose(thesis_robot.gravity([0.0, 0.0]), [(m1 * lc1 + m2 * l1 + m2 * lc2) * g, m2 * lc2 * g], atol=TOL)
    np.testing.assert_allclose(thesis_robot.gravity([np.pi / 2, 0.0]), [0.0, 0.0], atol=TOL)


def test_regressors_match_closed_form(thesis_par, rng):
    for q, dq, v, dv, a, b in random_states(rng):
        np.testing.assert_allclose(thesis_par.Y(q, dq, v, dv), Y_closed(q, dq, v, dv), rtol=0, atol=TOL)
        np.testing.assert_allclose(thesis_par.Y_D(q, a), Y_D_closed(q, a), rtol=0, atol=TOL)
        np.testing.assert_allclose(thesis_par.Y_C(q, dq, b), Y_C_closed(q, dq, b), rtol=0, atol=TOL)


def test_step_regressors_match_closed_form(thesis_par, rng):
    for q, dq, v, dv, a, b in random_states(rng, 10):
        st = thesis_par.step(q, dq, v, dv)
        np.testing.assert_allclose(st.Y, Y_closed(q, dq, v, dv), rtol=0, atol=TOL)
        np.testing.assert_allclose(st.Y_D(a), Y_D_closed(q, a), rtol=0, atol=TOL)
        np.testing.assert_allclose(st.Y_C(b), Y_C_closed(q, dq, b), rtol=0, atol=TOL)
        np.testing.assert_array_equal(st.y0, 0.0)
        np.testing.assert_array_equal(st.D0, 0.0)
        np.testing.assert_array_equal(st.C0, 0.0)


def test_closed_forms_are_consistent(rng):
    """The hand-written closed forms agree among themselves: (3.47) θ* = (3.43)–(3.45)."""
    th = theta_closed()
    for q, dq, v, dv, a, b in random_states(rng, 10):
        np.testing.assert_allclose(Y_closed(q, dq, v, dv) @ th, D_closed(q) @ dv + C_closed(q, dq) @ v + phi_closed(q), atol=TOL)
        np.testing.assert_allclose(Y_D_closed(q, a) @ th[:3], D_closed(q) @ a, atol=TOL)
        np.testing.assert_allclose(Y_C_closed(q, dq, b) @ th[2:3], C_closed(q, dq) @ b, atol=TOL)


def test_theta_matches_closed_form(thesis_par):
    th = theta_closed()
    assert thesis_par.theta.shape == (5,)
    assert thesis_par.theta_D.shape == (3,)
    assert thesis_par.theta_C.shape == (1,)
    np.testing.assert_allclose(thesis_par.theta, th, rtol=0, atol=TOL)
    np.testing.assert_allclose(thesis_par.theta_D, th[:3], rtol=0, atol=TOL)
    np.testing.assert_allclose(thesis_par.theta_C, th[2:3], rtol=0, atol=TOL)
    assert thesis_par.inertial == slice(0, 3) and thesis_par.gravity == slice(3, 5)


def test_theta_printed_values(thesis_par):
    """(3.50), to the 4 decimals printed."""
    np.testing.assert_array_equal(np.round(thesis_par.theta, 4), [0.3353, 0.0127, 0.0122, 11.5078, 0.4596])
    np.testing.assert_array_equal(np.round(thesis_par.theta_D, 4), [0.3353, 0.0127, 0.0122])
    np.testing.assert_array_equal(np.round(thesis_par.theta_C, 4), [0.0122])


def test_thetas_of_own_parameters(thesis_par, thesis_robot):
    th, thD, thC = thesis_par.thetas_of(thesis_robot.dynamic_parameters())
    np.testing.assert_allclose(th, theta_closed(), atol=TOL)
    np.testing.assert_allclose(thD, theta_closed()[:3], atol=TOL)
    np.testing.assert_allclose(thC, theta_closed()[2:3], atol=TOL)


def test_thesis_parametrization_needs_a_2r_arm(panda):
    with pytest.raises(mmac.ParametrizationError):
        mmac.thesis.parametrization(panda)
