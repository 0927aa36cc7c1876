"""Assumption 3.1 box check (mmac.certificate): exact vertex enumeration, hybrid and Weyl bounds, errors."""

from __future__ import annotations

import numpy as np
import pytest

import mmac
import mmac.thesis
from mmac import ConfigurationError, ShapeError
from mmac import certificate_search as cert_search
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


def ur5_box(th, rel, ab):
    d = rel * np.abs(th) + ab
    return th - d, th + d


def check_hybrid_identity(par, cert):
    """min_eigenvalue = λ_min(D̂(q_worst, θ_worst)) − Σ_{j∈R} r_j ‖D_j(q_worst)‖₂, θ_worst an E-vertex with R at the centre."""
    names = list(par.theta_D_names)
    E = np.array([names.index(n) for n in cert.theta_D_enumerated], dtype=int)
    R = np.setdiff1d(np.flatnonzero(cert.upper > cert.lower), E)
    centre, radius = 0.5 * (cert.lower + cert.upper), 0.5 * (cert.upper - cert.lower)
    assert is_vertex(cert.theta_D_worst[E], cert.lower[E], cert.upper[E])
    np.testing.assert_allclose(cert.theta_D_worst[R], centre[R], rtol=0, atol=1e-15)
    _, Dj = par.D_hat_terms(cert.q_worst)
    Dj = 0.5 * (Dj + np.swapaxes(Dj, -1, -2))
    pen = sum(radius[j] * np.abs(np.linalg.eigvalsh(Dj[j])).max() for j in R)
    assert cert.weyl_penalty == pytest.approx(pen, rel=1e-9, abs=1e-15)
    lam = lam_min(par, cert.q_worst, cert.theta_D_worst)
    assert cert.min_eigenvalue == pytest.approx(lam - cert.weyl_penalty, rel=1e-9, abs=1e-13)
    # attained_min is λ_min at a reported box point, never below the bound
    assert np.all(cert.theta_D_attained >= cert.lower) and np.all(cert.theta_D_attained <= cert.upper)
    assert lam_min(par, cert.q_worst, cert.theta_D_attained) == pytest.approx(cert.attained_min, rel=1e-9, abs=1e-14)
    assert cert.min_eigenvalue <= cert.attained_min <= lam + 1e-14


@pytest.mark.parametrize(
    "max_vertices, enumerated, verdict",
    [(2, ("theta_D1",), "inconclusive"), (4, ("theta_D1", "theta_D2"), "certified"), (7, ("theta_D1", "theta_D2"), "certified")],
)
def test_hybrid_between_weyl_and_exact_on_thesis_box(par, thesis_cert, max_vertices, enumerated, verdict):
    """r_j ‖D_j‖₂ = 0.135, 0.023, 0.0048 (‖D_1‖ = 1, ‖D_2‖ = 1.618, ‖D_3‖ = (1+√2)|cos q2|): E is taken in that order."""
    hyb = certify_inertia_box(par, LOWER, UPPER, method="hybrid", max_vertices=max_vertices)
    assert hyb.method == "hybrid" and hyb.conservative
    assert hyb.theta_D_enumerated == enumerated and hyb.n_enumerated_vertices == 2 ** len(enumerated)
    assert hyb.n_vertices == 8 and hyb.verdict == verdict
    weyl = certify_inertia_box(par, LOWER, UPPER, method="weyl")
    assert weyl.min_eigenvalue < hyb.min_eigenvalue <= thesis_cert.min_eigenvalue
    check_hybrid_identity(par, hyb)
    assert hyb.attained_min >= thesis_cert.min_eigenvalue - 1e-12
    # on one and the same sample set (no refinement) the ordering holds sample by sample
    kw = {"samples": 200, "seed": 2, "refine": False}
    raw = [
        certify_inertia_box(par, LOWER, UPPER, method=m, max_vertices=max_vertices, **kw).min_eigenvalue
        for m in ("weyl", "hybrid")
    ] + [certify_inertia_box(par, LOWER, UPPER, method="vertices", **kw).min_eigenvalue]
    assert raw[0] <= raw[1] + 1e-12 and raw[1] <= raw[2] + 1e-12
    summary = hyb.summary()
    assert "Hybrid bound" in summary and "conservative" in summary and ", ".join(enumerated) in summary


def test_hybrid_all_enumerated_is_exact(par, thesis_cert):
    hyb = certify_inertia_box(par, LOWER, UPPER, method="hybrid", max_vertices=8)
    assert hyb.method == "hybrid" and not hyb.conservative
    assert hyb.theta_D_enumerated == ("theta_D1", "theta_D2", "theta_D3") == thesis_cert.theta_D_enumerated
    assert hyb.min_eigenvalue == pytest.approx(thesis_cert.min_eigenvalue, rel=1e-12)
    np.testing.assert_array_equal(hyb.theta_D_worst, thesis_cert.theta_D_worst)
    np.testing.assert_allclose(hyb.q_worst, thesis_cert.q_worst, rtol=0, atol=1e-12)
    assert hyb.attained_min == hyb.min_eigenvalue and hyb.weyl_penalty == 0
    assert "exact in θ_D" in hyb.summary() and "conservative" not in hyb.summary()


def test_hybrid_without_enumeration_is_weyl(par):
    weyl = certify_inertia_box(par, LOWER, UPPER, method="weyl", samples=300)
    hyb = certify_inertia_box(par, LOWER, UPPER, method="hybrid", max_vertices=1, samples=300)
    assert weyl.theta_D_enumerated == hyb.theta_D_enumerated == ()
    assert hyb.min_eigenvalue == pytest.approx(weyl.min_eigenvalue, rel=1e-12)
    assert weyl.weyl_penalty == pytest.approx(0.135 + 0.01425 * (1 + 5**0.5) / 2 + 0.002 * (1 + 2**0.5), rel=1e-9)
    assert "Weyl's bound" in weyl.summary()


def test_hybrid_finds_violation(par):
    """The singular box of test_singular_box_fails_and_reports_where, with only 1 or 2 parameters enumerated."""
    th1, th3 = 0.28, 0.0125
    th2_sing = 0.5 * (th1 - np.sqrt(th1**2 - 4 * th3**2))
    lower = np.array([0.28, 0.5 * th2_sing, 0.0085])
    exact = certify_inertia_box(par, lower, UPPER)
    for mv in (2, 4):
        hyb = certify_inertia_box(par, lower, UPPER, method="hybrid", max_vertices=mv)
        assert hyb.verdict == "violated" and hyb.conservative
        assert hyb.min_eigenvalue <= exact.min_eigenvalue <= hyb.attained_min < 0
        assert lam_min(par, hyb.q_worst, hyb.theta_D_attained) < 0


def test_ur5_auto_uses_hybrid(ur5):
    th = ur5.theta_D
    lower, upper = ur5_box(th, 0.01, 1e-4)
    cert = certify_inertia_box(ur5, lower, upper, samples=500)
    assert ur5.m_D > 12
    assert cert.method == "hybrid" and cert.conservative
    assert cert.n_vertices == 2**ur5.m_D and cert.n_enumerated_vertices == 4096
    assert len(cert.theta_D_enumerated) == 12 and set(cert.theta_D_enumerated) <= set(ur5.theta_D_names)
    order = [ur5.theta_D_names.index(n) for n in cert.theta_D_enumerated]
    assert order == sorted(order)
    assert np.isfinite(cert.min_eigenvalue) and np.isfinite(cert.attained_min)
    assert cert.q_worst.shape == (ur5.nv,) and cert.theta_D_worst.shape == (ur5.m_D,)
    check_hybrid_identity(ur5, cert)
    assert cert.attained_min > 0  # the true inertia is positive definite nearby
    assert cert.n_q_samples == 500 and cert.n_grid == 0
    assert "q is sampled, not proven" in str(cert)
    # plain Weyl pays every ‖D_j‖ in full and cannot certify this box (measured −0.075); the hybrid does (0.0115)
    weyl = certify_inertia_box(ur5, lower, upper, samples=500, method="weyl")
    np.testing.assert_allclose(weyl.theta_D_worst, th)
    assert weyl.verdict == "inconclusive" and weyl.min_eigenvalue < -0.05
    assert cert.verdict == "certified" and cert.min_eigenvalue > 0.005


def test_ur5_small_box_hybrid_certifies_weyl_does_not(ur5):
    """±0.5 % + 1e-5: hybrid bound 0.0150 (λ_min(D) ≈ 0.0158 at its worst q), Weyl −0.028 (measured, 2000 samples)."""
    lower, upper = ur5_box(ur5.theta_D, 0.005, 1e-5)
    hyb = certify_inertia_box(ur5, lower, upper, samples=300)
    weyl = certify_inertia_box(ur5, lower, upper, samples=300, method="weyl")
    assert hyb.method == "hybrid" and hyb.verdict == "certified" and hyb.min_eigenvalue > 0.01
    assert weyl.verdict == "inconclusive" and weyl.min_eigenvalue < 0 < weyl.attained_min
    assert hyb.min_eigenvalue <= hyb.attained_min
    assert "CERTIFIED" in str(hyb) and "Hybrid bound" in str(hyb)


@pytest.mark.parametrize("rel", [0.01, 0.3])
def test_screened_enumeration_matches_brute_force(ur5, rel):
    """The LDLᵀ-screened vertex minimum equals eigvalsh on all 2^12 vertices (also for a wide box)."""
    rng = np.random.default_rng(7)
    Q = rng.uniform(ur5.robot.lower, ur5.robot.upper, size=(12, ur5.nv))
    D0, Dj = cert_search.terms(ur5, Q)
    th = ur5.theta_D
    r = rel * np.abs(th) + 1e-4
    E = np.sort(rng.choice(ur5.m_D, 12, replace=False))
    Dc = D0 + np.einsum("j,qjab->qab", th, Dj)
    rD = Dj[:, E] * r[E][:, None, None]
    scale = cert_search.norms(Dc) + cert_search.norms(Dj[:, E]) @ r[E]
    lam, arg = cert_search.vertex_minima(Dc, rD, scale)
    full = cert_search.vertex_lambdas(Dc, rD, cert_search.signs(12))
    np.testing.assert_allclose(lam, full.min(axis=1), rtol=0, atol=1e-14)
    np.testing.assert_allclose(full[np.arange(Q.shape[0]), arg], full.min(axis=1), rtol=0, atol=1e-14)


def test_pd_packed_matches_eigenvalues():
    rng = np.random.default_rng(5)
    for nv in (1, 2, 6, 7):
        A = rng.standard_normal((400, nv, nv))
        A = A @ np.swapaxes(A, 1, 2) - rng.uniform(0, 2, (400, 1, 1)) * np.eye(nv)
        iu = np.triu_indices(nv)
        ok = cert_search.pd_packed(np.ascontiguousarray(A[:, iu[0], iu[1]].T), nv)
        np.testing.assert_array_equal(ok, np.linalg.eigvalsh(A)[:, 0] > 0)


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
    with pytest.raises(ConfigurationError, match="hybrid"):
        certify_inertia_box(par, LOWER, UPPER, method="vertices", max_vertices=4)
    # auto switches to the hybrid (2 of the 3 parameters enumerated) when max_vertices is exceeded
    cert = certify_inertia_box(par, LOWER, UPPER, max_vertices=4, samples=50)
    assert cert.method == "hybrid" and cert.theta_D_enumerated == ("theta_D1", "theta_D2")
