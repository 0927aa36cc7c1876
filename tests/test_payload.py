"""The adapted payload (mmac.payload), its boxes, and the Assumption 3.1 refusal with its cache."""

import numpy as np
import pinocchio as pin
import pytest

import mmac
from mmac import certificate, payload, thesis
from mmac.errors import ConfigurationError, ParametrizationError


@pytest.fixture(scope="module")
def ur5():
    return mmac.load_robot("ur5")


@pytest.fixture(scope="module")
def ur5_payload(ur5):
    return payload.payload_parametrization(ur5, link="wrist_3_link", grasp=[0.01, -0.02, 0.1])


def test_transport_map_is_pinocchio_s_rigid_transform():
    rng = np.random.default_rng(0)
    R = pin.rpy.rpyToMatrix(*rng.uniform(-1, 1, 3))
    M = pin.SE3(R, rng.uniform(-0.2, 0.2, 3))
    T = payload.transport_map(M)
    for _ in range(5):
        L = rng.standard_normal((3, 3))
        body = pin.Inertia(rng.uniform(0.1, 3), rng.uniform(-0.1, 0.1, 3), L @ L.T + 0.01 * np.eye(3))
        np.testing.assert_allclose(T @ body.toDynamicParameters(), M.act(body).toDynamicParameters(), atol=1e-12)


def test_payload_identity_at_random_states(ur5, ur5_payload):
    """Y θ + y0 = D v̇ + C v + φ of the arm carrying the payload (held at the grasp frame), θ its parameters."""
    par = ur5_payload
    assert par.theta_D_names and all(n.startswith("payload.") or "payload." in n for n in par.theta_names)
    grasp = np.array([0.01, -0.02, 0.1])
    com, inertia = np.array([0.02, 0.0, 0.05]), np.diag([0.004, 0.005, 0.003])
    plant = ur5.with_payload(1.7, com=grasp + com, inertia=inertia, link="wrist_3_link")
    theta, theta_D, theta_C = par.thetas_of(plant.dynamic_parameters())
    assert payload.payload_mass(par, theta) == pytest.approx(1.7, rel=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = ur5.random_configuration(rng)
        dq, v, dv = (rng.standard_normal(ur5.nv) for _ in range(3))
        st = par.step(q, dq, v, dv)
        rhs = plant.mass_matrix(q) @ dv + plant.coriolis(q, dq) @ v + plant.gravity(q)
        np.testing.assert_allclose(st.Y @ theta + st.y0, rhs, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(par.D_hat(q, theta_D), plant.mass_matrix(q), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(st.Y_C(v) @ theta_C + st.C0 @ v, plant.coriolis(q, dq) @ v, rtol=1e-10, atol=1e-10)


def test_payload_on_another_link_is_outside_the_model_class(ur5, ur5_payload):
    with pytest.raises(ParametrizationError):
        ur5_payload.thetas_of(ur5.with_payload(1.0, link="forearm_link").dynamic_parameters())


def test_payload_needs_its_link_known(ur5):
    with pytest.raises(ParametrizationError, match="declare the link known"):
        payload.payload_parametrization(ur5, link="wrist_3_link", known=["shoulder_link"])


def _corners(lo, hi):
    bits = (np.arange(2 ** lo.size)[:, None] >> np.arange(lo.size)[None, :]) & 1
    return np.where(bits == 1, hi, lo)


def test_box_corners_physical_and_widened_only_while_certified(ur5_payload):
    """A hull that is not physical at its corners (light payloads far out) is shrunk; the α kept is
    the edge: a little more and some corner's pseudo-inertia turns indefinite or the box fails."""
    par = ur5_payload
    b = payload.payload_box(par, mass=[0.5, 3.0], com=([-0.02, -0.02, 0.0], [0.02, 0.02, 0.1]), inertia=[1e-4, 1e-2])
    assert 0 < b.alpha < 1 and not b.covers_hypotheses
    for c in _corners(b.psi_lower, b.psi_upper):
        assert np.linalg.eigvalsh(payload.pseudo_inertia(c))[0] >= -1e-12
    assert b.certificate.passed
    # the certified θ_D box is the one the controller gets: its check is a cache hit
    before = certificate.cache_info()
    certificate.certify_inertia_box(par, *b.theta_D)
    assert certificate.cache_info().misses == before.misses
    wider = 1.05 * b.alpha
    lo, hi = b.psi_nominal - wider / b.alpha * (b.psi_nominal - b.psi_lower), b.psi_nominal + wider / b.alpha * (b.psi_upper - b.psi_nominal)
    worst = min(np.linalg.eigvalsh(payload.pseudo_inertia(c))[0] for c in _corners(lo, hi))
    assert worst < 0


def test_box_covers_every_hypothesis_when_consistent(ur5_payload):
    par = ur5_payload
    b = payload.payload_box(par, mass=[0.5, 4.0], com=[0.0, 0.0, 0.0], inertia=[2e-3, 3e-3])
    assert b.alpha == 1.0 and b.covers_hypotheses and b.exact_corners
    rng = np.random.default_rng(5)
    for _ in range(20):
        psi = pin.Inertia(rng.uniform(0.5, 4.0), np.zeros(3), np.diag(rng.uniform(2e-3, 3e-3, 3))).toDynamicParameters()
        assert np.all(psi >= b.psi_lower - 1e-15) and np.all(psi <= b.psi_upper + 1e-15)
    for c in _corners(b.psi_lower, b.psi_upper):
        assert np.linalg.eigvalsh(payload.pseudo_inertia(c))[0] >= 0
    # the certified box builds a controller around a 1 kg guess without a second certificate
    guess = pin.Inertia(1.0, np.zeros(3), np.diag([2.5e-3] * 3)).toDynamicParameters()
    theta_D0 = par.blocks["D"].beta @ par.free_map[:, -10:] @ guess
    misses = certificate.cache_info().misses
    mmac.AdaptiveController(par, [mmac.AdaptiveModel(np.zeros(par.m), theta_D0, np.zeros(par.m_C))], theta_D_bounds=b.theta_D)
    assert certificate.cache_info().misses == misses


def test_hull_box_is_the_models_hull():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 1.0, 3.0])
    lo, hi = payload.hull_box([a, b], relative=0.5, absolute=0.1)
    np.testing.assert_allclose(lo, [0.4, 0.4, 2.9])
    np.testing.assert_allclose(hi, [2.6, 2.6, 3.1])
    par = thesis.parametrization(mmac.load_robot("thesis_2link"))
    models = [mmac.AdaptiveModel(par.theta, k * par.theta_D, par.theta_C) for k in (0.9, 1.1)]
    lo, hi = payload.hull_box(models)
    np.testing.assert_allclose(lo, 0.9 * par.theta_D)
    np.testing.assert_allclose(hi, 1.1 * par.theta_D)


# ---------------------------------------------------------------- the refusal and its cache
def _thesis_models(par, lo, hi):
    return [mmac.AdaptiveModel(par.theta, np.clip(par.theta_D, lo, hi), par.theta_C)]


def test_thesis_box_certifies_and_builds():
    par = thesis.parametrization(mmac.load_robot("thesis_2link"))
    lo, hi = thesis.THETA_D_BOUNDS
    assert mmac.certify_inertia_box(par, lo, hi).passed
    mmac.AdaptiveController(par, _thesis_models(par, lo, hi), theta_D_bounds=(lo, hi))


def test_uncertified_box_is_refused_naming_the_margin():
    par = thesis.parametrization(mmac.load_robot("thesis_2link"))
    lo, hi = par.theta_D * np.array([-1.0, -1.0, 0.5]), par.theta_D * 3
    cert = mmac.certify_inertia_box(par, lo, hi)
    assert not cert.passed
    with pytest.raises(ConfigurationError) as info:
        mmac.AdaptiveController(par, _thesis_models(par, lo, hi), theta_D_bounds=(lo, hi))
    text = str(info.value)
    assert f"{cert.min_eigenvalue:.4g}" in text
    assert "q = [" + ", ".join(f"{x:.4g}" for x in cert.q_worst) + "]" in text
    assert "θ_D = [" + ", ".join(f"{x:.4g}" for x in cert.theta_D_worst) + "]" in text
    assert "certify=False" in text
    ctrl = mmac.AdaptiveController(par, _thesis_models(par, lo, hi), theta_D_bounds=(lo, hi), certify=False)
    assert ctrl.N == 1
    with pytest.raises(ConfigurationError, match="certify"):
        mmac.AdaptiveController(par, _thesis_models(par, lo, hi), theta_D_bounds=(lo, hi), certify="no")


def test_second_build_is_a_cache_hit():
    par = thesis.parametrization(mmac.load_robot("thesis_2link"))
    lo, hi = thesis.THETA_D_BOUNDS
    certificate.cache_clear()
    mmac.AdaptiveController(par, _thesis_models(par, lo, hi), theta_D_bounds=(lo, hi))
    assert certificate.cache_info()[:2] == (0, 1)
    mmac.AdaptiveController(par, _thesis_models(par, lo, hi), theta_D_bounds=(np.array(lo), np.array(hi)))
    assert certificate.cache_info()[:2] == (1, 1)
    # another box, or another parametrization of the same arm, is computed afresh
    mmac.AdaptiveController(par, _thesis_models(par, lo, hi), theta_D_bounds=(np.asarray(lo) * 0.99, hi))
    other = thesis.parametrization(mmac.load_robot("thesis_2link"))
    mmac.AdaptiveController(other, _thesis_models(other, lo, hi), theta_D_bounds=(lo, hi))
    assert certificate.cache_info().misses == 3


def test_toml_certify_option(tmp_path):
    from mmac.config import parse_config

    par = thesis.parametrization(mmac.load_robot("thesis_2link"))
    data = {"t_final": 0.01, "arm": {"robot": "thesis_2link"}, "parametrization": {"preset": "thesis"},
            "trajectory": {"kind": "set-point", "q_d": [1.0, 0.5]}, "models": [{}],
            "bounds": {"theta_D": {"lower": list(par.theta_D * [-1.0, -1.0, 0.5]), "upper": list(par.theta_D * 3)}}}
    with pytest.raises(ConfigurationError, match="Assumption 3.1"):
        parse_config(data)
    data["controller"] = {"certify": False}
    assert parse_config(data).controller.N == 1


def test_toml_payload_parametrization_and_box():
    from mmac.config import parse_config

    data = {"t_final": 0.01, "arm": {"robot": "ur5"},
            "parametrization": {"payload": {"link": "wrist_3_link", "grasp": [0, 0, 0.1]}},
            "trajectory": {"kind": "set-point", "q_d": [0.1, -1.0, 1.0, -1.5, -1.5, 0.0]},
            "plant": {"payload": {"mass": 3.0, "com": [0, 0, 0.1], "inertia": 2.5e-3, "link": "wrist_3_link"}},
            "models": [{"payload": {"mass": 1.0, "com": [0, 0, 0.1], "inertia": 2.5e-3, "link": "wrist_3_link"}}],
            "bounds": {"theta_D": {"payload": {"mass": [0.5, 4.0], "inertia": [2e-3, 3e-3]}}}}
    cfg = parse_config(data)
    par = cfg.par
    assert par.free[-10:] == tuple(f"payload.{s}" for s in ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz"))
    assert payload.payload_mass(par, cfg.truth[0]) == pytest.approx(3.0)
    assert payload.payload_mass(par, cfg.controller.state.theta[0]) == pytest.approx(1.0)
    direct = payload.payload_box(payload.payload_parametrization(cfg.robot, link="wrist_3_link", grasp=[0, 0, 0.1]),
                                 mass=[0.5, 4.0], com=[0, 0, 0], inertia=[2e-3, 3e-3])
    np.testing.assert_allclose(cfg.theta_D_bounds[0], direct.theta_D[0])
    np.testing.assert_allclose(cfg.theta_D_bounds[1], direct.theta_D[1])
    data["bounds"]["theta_D"]["payload"]["mass"] = [4.0, 0.5]
    with pytest.raises(ConfigurationError, match=r"bounds.theta_D.payload.*mass"):
        parse_config(data)
