"""Assumption 3.1 box check (mmac.certificate): exact vertex enumeration, Weyl bound, errors."""

from __future__ import annotations

import numpy as np
import pytest

import mmac
import mmac.thesis
from mmac import ConfigurationError, ShapeError
from mmac.certificate import InertiaCertificate, certify_inertia_box

LOWER = np.array([0.28, 0.0125, 0.0085])  # bounds (3.51)
UPPER = np.array([0.55, 0.0410, 0.0125])


@pytest.fixture(scope="module")
def par():
    return mmac.thesis.parametrization(mmac.load_robot("thesis_2link"))


@pytest.fixture(scope="module")
def thesis_cert(par):
    return certify_inertia_box(par, LOWER, UPPER)


@pytest.fixture(scope="module")
def ur5():
    return mmac.parametrize(mmac.load_robot("ur5"))


def analytic_D_hat(q2, th):
    """D̂ = [[θ1 + 2θ3 cos q2, θ2 + θ3 cos q2], [θ2 + θ3 cos q2, θ2]], broadcast over q2 and θ rows."""
    c = np.cos(q2)
    a = th[..., 0] + 2 * th[..., 2] * c
    b = th[..., 1] + th[..., 2] * c
    d = th[..., 1] + 0 * c
    return a, b, d


def analytic_lam_min(q2, th):
    a, b, d = analytic_D_hat(q2, th)
    return 0.5 * (a + d - np.sqrt((a - d) ** 2 + 4 * b**2))


def lam_min(par, q, theta):
    return float(np.linalg.eigvalsh(par.D_hat(q, theta))[0])


def is_vertex(theta, lower, upper):
    return bool(np.all(np.isclose(theta, lower, rtol=0, atol=1e-15) | np.isclose(theta, upper, rtol=0, atol=1e-15)))


def test_analytic_form_matches_parametrization(par):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 2)
        th = rng.uniform(LOWER, UPPER)
        a, b, d = analytic_D_hat(q[1], th)
        np.testing.assert_allclose(par.D_hat(q, th), [[a, b], [b, d]], rtol=1e-12, atol=1e-14)


def test_thesis_box_passes_exactly(par, thesis_cert):
    cert = thesis_cert
    assert isinstance(cert, InertiaCertificate)
    assert cert.passed and cert.verdict == "certified" and not cert.conservative
    assert cert.method == "vertices" and cert.n_vertices == 8
    assert cert.min_eigenvalue > 0
    assert cert.n_q_samples >= 2000 and cert.n_grid > 0
    assert is_vertex(cert.theta_D_worst, LOWER, UPPER)
    assert np.all(cert.q_worst >= par.robot.lower) and np.all(cert.q_worst <= par.robot.upper)
    # the reported value is attained at the reported point
    assert lam_min(par, cert.q_worst, cert.theta_D_worst) == pytest.approx(cert.min_eigenvalue, rel=1e-12)
    assert cert.attained_min == pytest.approx(cert.min_eigenvalue, rel=1e-12)


def test_thesis_box_brute_force(thesis_cert):
    """Independent check: dense q2 grid × (vertices and random interior θ_D), closed form."""
    cert = thesis_cert
    rng = np.random.default_rng(11)
    bits = (np.arange(8)[:, None] >> np.arange(3)) & 1
    vertices = LOWER + bits * (UPPER - LOWER)
    interior = rng.uniform(LOWER, UPPER, size=(300, 3))
    thetas = np.vstack([vertices, interior])
    q2 = np.linspace(-2 * np.pi, 2 * np.pi, 20001)[:, None]
    lam = analytic_lam_min(q2, thetas[None, :, :])
    assert lam.min() >= cert.min_eigenvalue - 1e-12
    # and the vertex minimum over the grid is the reported one (not merely a lower bound)
    assert lam[:, :8].min() == pytest.approx(cert.min_eigenvalue, rel=1e-9)
    # interior points are never below the vertex minimum (concavity in θ_D)
    assert lam[:, 8:].min() >= lam[:, :8].min()


def test_refinement_finds_minimum_between_samples(par, thesis_cert):
    """With few samples the local search still lands on the exact minimum (cos q2 = 1)."""
    coarse = certify_inertia_box(par, LOWER, UPPER, samples=20, seed=5)
    assert coarse.n_q_samples < 50
    assert coarse.min_eigenvalue == pytest.approx(thesis_cert.min_eigenvalue, rel=1e-7)
    raw = certify_inertia_box(par, LOWER, UPPER, samples=20, seed=5, refine=False)
    assert raw.min_eigenvalue >= coarse.min_eigenvalue


def test_singular_box_fails_and_reports_where(par):
    # det D̂ = θ1 θ2 − θ2² − θ3² cos² q2 vanishes at cos² q2 = 1 when θ2 (θ1 − θ2) = θ3²
    th1, th3 = 0.28, 0.0125
    th2_sing = 0.5 * (th1 - np.sqrt(th1**2 - 4 * th3**2))
    assert abs(np.linalg.det(par.D_hat([0.0, 0.0], [th1, th2_sing, th3]))) < 1e-12
    lower = np.array([0.28, 0.5 * th2_sing, 0.0085])
    upper = UPPER
    cert = certify_inertia_box(par, lower, upper)
    assert not cert.passed and cert.verdict == "violated"
    assert cert.method == "vertices"
    assert cert.min_eigenvalue < 0
    assert is_vertex(cert.theta_D_worst, lower, upper)
    assert lam_min(par, cert.q_worst, cert.theta_D_worst) <= 0
    a, b, d = analytic_D_hat(cert.q_worst[1], cert.theta_D_worst)
    assert a * d - b * b < 0
    assert "VIOLATED" in str(cert) and "sampled, not proven" in str(cert)


def test_weyl_is_conservative_on_thesis_box(par, thesis_cert):
    cert = certify_inertia_box(par, LOWER, UPPER, method="weyl")
    assert cert.method == "weyl" and cert.conservative
    np.testing.assert_allclose(cert.theta_D_worst, 0.5 * (LOWER + UPPER))
    assert np.isfinite(cert.min_eigenvalue)
    assert cert.min_eigenvalue <= thesis_cert.min_eigenvalue
    # a box point at q_worst is never below the true (vertex) minimum
    assert cert.attained_min >= thesis_cert.min_eigenvalue - 1e-12
    assert lam_min(par, cert.q_worst, cert.theta_D_attained) == pytest.approx(cert.attained_min, rel=1e-12)
    # Weyl's bound pays r_1 ‖D_1‖ = 0.135 on θ_D1 alone, far above λ_min ≈ 0.0104:
    # it cannot certify the (3.51) box, but no violating point exists either
    assert not cert.passed and cert.verdict == "inconclusive"
    assert "conservative" in cert.summary()


def test_weyl_passes_narrow_box(par):
    th = par.theta_D
    lower, upper = 0.99 * th, 1.01 * th
    weyl = certify_inertia_box(par, lower, upper, method="weyl")
    exact = certify_inertia_box(par, lower, upper, method="vertices")
    assert weyl.passed and exact.passed
    assert 0 < weyl.min_eigenvalue <= exact.min_eigenvalue


def test_margin(par, thesis_cert):
    lam = thesis_cert.min_eigenvalue
    assert certify_inertia_box(par, LOWER, UPPER, margin=0.5 * lam).passed
    assert not certify_inertia_box(par, LOWER, UPPER, margin=2 * lam).passed


def test_ur5_auto_uses_weyl(ur5):
    th = ur5.theta_D
    d = 0.01 * np.abs(th) + 1e-4
    cert = certify_inertia_box(ur5, th - d, th + d, samples=500)
    assert ur5.m_D > 12
    assert cert.method == "weyl"
    assert cert.n_vertices == 2**ur5.m_D
    assert np.isfinite(cert.min_eigenvalue) and np.isfinite(cert.attained_min)
    assert cert.q_worst.shape == (ur5.nv,) and cert.theta_D_worst.shape == (ur5.m_D,)
    np.testing.assert_allclose(cert.theta_D_worst, th)
    assert cert.min_eigenvalue <= cert.attained_min
    assert cert.attained_min > 0  # the true inertia is positive definite nearby
    assert cert.n_q_samples == 500 and cert.n_grid == 0
    assert "q is sampled, not proven" in str(cert)


def test_degenerate_box_is_a_point(ur5):
    th = ur5.theta_D
    cert = certify_inertia_box(ur5, th, th, samples=200)
    assert cert.method == "vertices" and cert.n_vertices == 1 and cert.passed
    np.testing.assert_allclose(cert.theta_D_worst, th)
    D = ur5.robot.mass_matrix(cert.q_worst)
    assert cert.min_eigenvalue == pytest.approx(np.linalg.eigvalsh(D)[0], rel=1e-9)


def test_seed_reproducible(par):
    a = certify_inertia_box(par, LOWER, UPPER, samples=100, seed=4, refine=False)
    b = certify_inertia_box(par, LOWER, UPPER, samples=100, seed=4, refine=False)
    assert a.min_eigenvalue == b.min_eigenvalue
    np.testing.assert_array_equal(a.q_worst, b.q_worst)


def test_result_is_frozen(thesis_cert):
    with pytest.raises(AttributeError):
        thesis_cert.passed = False
    with pytest.raises(ValueError):
        thesis_cert.q_worst[0] = 1.0


@pytest.mark.parametrize("which", ["lower", "upper"])
def test_shape_errors(par, which):
    good = {"lower": LOWER, "upper": UPPER}
    for bad in (LOWER[:2], np.ones((3, 1)), "abc"):
        kw = dict(good, **{which: bad})
        with pytest.raises(ShapeError, match=which):
            certify_inertia_box(par, kw["lower"], kw["upper"])
    bad = good[which].copy()
    bad[1] = np.nan
    kw = dict(good, **{which: bad})
    with pytest.raises(ShapeError, match=which):
        certify_inertia_box(par, kw["lower"], kw["upper"])
    bad[1] = np.inf
    with pytest.raises(ShapeError, match=which):
        certify_inertia_box(par, kw["lower"], kw["upper"])


def test_lower_above_upper(par):
    lower = LOWER.copy()
    lower[1] = 0.05
    with pytest.raises(ConfigurationError, match=r"lower\[1\].*theta_D2"):
        certify_inertia_box(par, lower, UPPER)


def test_option_errors(par, ur5):
    with pytest.raises(ConfigurationError, match="method"):
        certify_inertia_box(par, LOWER, UPPER, method="exact")
    with pytest.raises(ConfigurationError, match="samples"):
        certify_inertia_box(par, LOWER, UPPER, samples=0)
    with pytest.raises(ConfigurationError, match="max_vertices"):
        certify_inertia_box(par, LOWER, UPPER, max_vertices=0)
    with pytest.raises(ConfigurationError, match="margin"):
        certify_inertia_box(par, LOWER, UPPER, margin=np.nan)
    th = ur5.theta_D
    with pytest.raises(ConfigurationError, match="max_vertices"):
        certify_inertia_box(ur5, th - 1e-3, th + 1e-3, method="vertices")
    # auto switches to Weyl when max_vertices is exceeded
    assert certify_inertia_box(par, LOWER, UPPER, max_vertices=4, samples=50).method == "weyl"
