"""Parametrization declarations (mmac.parametrize): what is accepted, what must be
rejected with ParametrizationError, and adapting a subset of the links with the rest
known (the payload use case)."""

from __future__ import annotations

import numpy as np
import pytest

import mmac
import mmac.thesis
from mmac.regressors import BLOCKS, LinkRegressor, sample_block
from mmac.robot import PARAMETER_SUFFIXES

EXACT = 1e-10


def _close(lhs, rhs, rtol=EXACT):
    lhs, rhs = np.asarray(lhs), np.asarray(rhs)
    ref = max(1.0, np.abs(rhs).max(initial=0.0))
    err = np.abs(lhs - rhs).max(initial=0.0)
    assert err <= rtol * ref, f"mismatch {err:.3g} > {rtol:.1g} × {ref:.3g}"


def thesis_declaration(robot, *, drop=None, zero=None):
    """The thesis's declaration (3.46)–(3.49), written here independently of mmac.thesis:
    ``drop=(block, name, term)`` removes one term (or a whole combination if term is None)."""
    l1, g = 0.26, 9.81
    theta_D = {
        "theta1": {"link1.Izz": 1.0, "link2.m": l1**2, "link2.Izz": 1.0},
        "theta2": {"link2.Izz": 1.0},
        "theta3": {"link2.mx": l1},
    }
    decl = dict(
        zero=("link1.my", "link1.mz", "link2.my", "link2.mz") if zero is None else zero,
        inertial={k: dict(v) for k, v in theta_D.items()},
        gravity={"theta4": {"link1.mx": g, "link2.m": g * l1}, "theta5": {"link2.mx": g}},
        D={f"theta_D{k + 1}": dict(v) for k, v in enumerate(theta_D.values())},
        C={"theta_C": {"link2.mx": l1}},
    )
    if drop is not None:
        block, name, term = drop
        if term is None:
            del decl[block][name]
        else:
            del decl[block][name][term]
    return decl


def _state(robot, rng):
    n = robot.nv
    q = robot.random_configuration(rng)
    return (q, *(rng.standard_normal(n) for _ in range(5)))


def check_with_known(par, plant, rng, thetas=None, count=4):
    """Y θ + y0 = D v̇ + C v + φ, Y_D θ_D + D0 a = D a, Y_C θ_C + C0 b = C b for the
    ``plant``'s D, C, φ, with θ = ``thetas`` (default: the parametrization's own)."""
    th, thD, thC = (par.theta, par.theta_D, par.theta_C) if thetas is None else thetas
    for _ in range(count):
        q, dq, v, dv, a, b = _state(plant, rng)
        D, C, phi = plant.mass_matrix(q), plant.coriolis(q, dq), plant.gravity(q)
        st = par.step(q, dq, v, dv)
        _close(st.Y @ th + st.y0, D @ dv + C @ v + phi)
        _close(par.Y(q, dq, v, dv) @ th + par.known_torque(q, dq, v, dv), D @ dv + C @ v + phi)
        _close(st.y0, par.known_torque(q, dq, v, dv))
        _close(st.Y_D(a) @ thD + st.D0 @ a, D @ a)
        _close(par.Y_D(q, a) @ thD + st.D0 @ a, D @ a)
        _close(st.Y_C(b) @ thC + st.C0 @ b, C @ b)
        _close(par.Y_C(q, dq, b) @ thC + st.C0 @ b, C @ b)
        _close(st.D_hat(thD), D)
        _close(st.C_hat(thC), C)
        _close(par.D_hat(q, thD), D)
        D0, terms = par.D_hat_terms(q)
        _close(D0 + np.tensordot(thD, terms, 1), D)


# ------------------------------------------------------------------ the thesis declaration
def test_independent_thesis_declaration_matches_mmac_thesis(thesis_robot, rng):
    par = mmac.parametrize(thesis_robot, **thesis_declaration(thesis_robot))
    ref = mmac.thesis.parametrization(thesis_robot)
    np.testing.assert_allclose(par.theta, ref.theta, rtol=0, atol=1e-14)
    np.testing.assert_allclose(par.theta_D, ref.theta_D, rtol=0, atol=1e-14)
    np.testing.assert_allclose(par.theta_C, ref.theta_C, rtol=0, atol=1e-14)
    assert par.theta_names == ("theta1", "theta2", "theta3", "theta4", "theta5")
    assert par.theta_D_names == ("theta_D1", "theta_D2", "theta_D3")
    assert par.theta_C_names == ("theta_C",)
    q, dq, v, dv, a, b = _state(thesis_robot, rng)
    np.testing.assert_allclose(par.Y(q, dq, v, dv), ref.Y(q, dq, v, dv), rtol=0, atol=1e-13)
    check_with_known(par, thesis_robot, rng)


def test_equivalent_declaration_is_accepted(thesis_robot, rng):
    """θ_D1 without I2 (which θ_D2 carries): a different but exact basis of the same
    combinations, so it is accepted, with a different regressor."""
    decl = thesis_declaration(thesis_robot, drop=("D", "theta_D1", "link2.Izz"))
    par = mmac.parametrize(thesis_robot, **decl)
    th = mmac.thesis.parametrization(thesis_robot).theta_D
    np.testing.assert_allclose(par.theta_D, [th[0] - th[1], th[1], th[2]], rtol=0, atol=1e-14)
    check_with_known(par, thesis_robot, rng)


def test_rescaled_declaration_rescales_regressor(thesis_robot, rng):
    """θ3 declared as 2 m2 l1 lc2: still exact, its regressor column halves."""
    decl = thesis_declaration(thesis_robot)
    decl["inertial"]["theta3"] = {"link2.mx": 2 * 0.26}
    par = mmac.parametrize(thesis_robot, **decl)
    ref = mmac.thesis.parametrization(thesis_robot)
    assert par.theta[2] == pytest.approx(2 * ref.theta[2], rel=1e-14)
    q, dq, v, dv, *_ = _state(thesis_robot, rng)
    np.testing.assert_allclose(par.Y(q, dq, v, dv)[:, 2], ref.Y(q, dq, v, dv)[:, 2] / 2, rtol=0, atol=1e-13)
    check_with_known(par, thesis_robot, rng)


@pytest.mark.parametrize(
    "drop",
    [
        ("inertial", "theta1", "link2.m"),  # l1² m2 missing from θ1
        ("inertial", "theta1", "link1.Izz"),  # I1 + m1 lc1² missing
        ("inertial", "theta3", None),  # no Coriolis / cos q2 parameter at all
        ("gravity", "theta4", "link2.m"),  # m2 l1 g missing
        ("gravity", "theta5", None),
        ("D", "theta_D1", "link2.m"),
        ("D", "theta_D3", None),
        ("C", "theta_C", None),
    ],
    ids=lambda d: "-".join(str(x) for x in d),
)
def test_declaration_missing_a_term(thesis_robot, drop):
    decl = thesis_declaration(thesis_robot, drop=drop)
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, **decl)
    assert drop[0] in str(info.value)


def test_declaration_without_on_axis_zeros(thesis_robot):
    """Without declaring my, mz zero, link2.my is free and the thesis's θ does not
    cover it (the URDF has my = 0, but the model class would not be parametrized)."""
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, **thesis_declaration(thesis_robot, zero=()))
    assert "my" in str(info.value)


@pytest.mark.parametrize("name", ["link2.mx", "link1.Izz", "link2.m", "link2"])
def test_zero_that_the_urdf_sets(thesis_robot, name):
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, zero=(name,))
    assert "link2" in str(info.value) or "link1" in str(info.value)


def test_zero_declared_with_default_blocks(thesis_robot):
    """Declaring the on-axis zeros alone: the default base sets become the thesis's sizes."""
    par = mmac.parametrize(thesis_robot, zero=("link1.my", "link1.mz", "link2.my", "link2.mz"))
    assert [par.blocks[b].m for b in BLOCKS] == [3, 2, 3, 1]
    check_with_known(par, thesis_robot, np.random.default_rng(3))


# ------------------------------------------------------------------ names
@pytest.mark.parametrize(
    "kwargs",
    [
        dict(known=("link3",)),
        dict(known=("link1.mass",)),
        dict(zero=("link2.foo",)),
        dict(zero=("base_link.m",)),
        dict(D={"a": {"link9.m": 1.0}}),
        dict(C={"a": {"link2.MX": 1.0}}),
    ],
    ids=["known-link", "known-param", "zero-param", "zero-fixed-link", "D-link", "C-case"],
)
def test_unknown_names(thesis_robot, kwargs):
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, **kwargs)
    bad = next(iter(kwargs.values()))
    bad = bad[0] if isinstance(bad, tuple) else next(iter(bad["a"]))
    assert bad in str(info.value)


def test_declared_combination_uses_known_parameter(thesis_robot):
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, known=("link1",), C={"theta_C": {"link1.mx": 1.0}})
    assert "link1.mx" in str(info.value)


def test_declared_combination_uses_zero_parameter(thesis_robot):
    decl = thesis_declaration(thesis_robot)
    decl["C"] = {"theta_C": {"link2.mx": 0.26, "link2.my": 1.0}}
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, **decl)
    assert "link2.my" in str(info.value)


def test_known_and_zero(thesis_robot):
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, known=("link2",), zero=("link2.my",))
    assert "link2.my" in str(info.value)


def test_empty_and_non_finite_combinations(thesis_robot):
    decl = thesis_declaration(thesis_robot)
    decl["C"] = {"theta_C": {}}
    with pytest.raises(mmac.ParametrizationError, match="theta_C"):
        mmac.parametrize(thesis_robot, **decl)
    decl["C"] = {"theta_C": {"link2.mx": float("nan")}}
    with pytest.raises(mmac.ParametrizationError, match="non-finite"):
        mmac.parametrize(thesis_robot, **decl)


@pytest.mark.parametrize("block", ["inertial", "D"])
def test_dependent_combinations(thesis_robot, block):
    """θ2 and a multiple of it: linearly dependent, so θ is not unique."""
    decl = thesis_declaration(thesis_robot)
    decl[block] = {**decl[block], "extra": {"link2.Izz": 3.0}}
    with pytest.raises(mmac.ParametrizationError) as info:
        mmac.parametrize(thesis_robot, **decl)
    assert "dependent" in str(info.value) and block in str(info.value)


def test_dependent_combinations_sum(thesis_robot):
    decl = thesis_declaration(thesis_robot)
    decl["D"]["theta_D4"] = {"link1.Izz": 1.0, "link2.m": 0.26**2, "link2.Izz": 2.0, "link2.mx": 0.26}
    with pytest.raises(mmac.ParametrizationError, match="dependent"):
        mmac.parametrize(thesis_robot, **decl)


def test_declared_subset_with_known_link(thesis_robot, rng):
    """link1 known: a declaration of link2's parameters only (θ1 without I1 + m1 lc1²),
    with the known remainder carrying link 1."""
    l1, g = 0.26, 9.81
    par = mmac.parametrize(
        thesis_robot,
        known=("link1",),
        zero=("link2.my", "link2.mz"),
        inertial={"a": {"link2.Izz": 1.0, "link2.m": l1**2}, "b": {"link2.Izz": 1.0}, "c": {"link2.mx": l1}},
        gravity={"d": {"link2.m": g * l1}, "e": {"link2.mx": g}},
        D={"a": {"link2.Izz": 1.0, "link2.m": l1**2}, "b": {"link2.Izz": 1.0}, "c": {"link2.mx": l1}},
        C={"c": {"link2.mx": l1}},
    )
    assert par.has_known
    assert set(par.free) == {f"link2.{s}" for s in PARAMETER_SUFFIXES} - {"link2.my", "link2.mz"}
    check_with_known(par, thesis_robot, rng)
    # a payload on link 2 along its axis stays in the class
    plant = thesis_robot.with_payload(0.3, com=(0.2, 0.0, 0.0))
    check_with_known(par, plant, rng, thetas=par.thetas_of(plant.dynamic_parameters()))
    # off the axis, link2.my (declared zero) changes: outside the class
    with pytest.raises(mmac.ParametrizationError, match="link2.my"):
        par.thetas_of(thesis_robot.with_payload(0.3, com=(0.2, 0.05, 0.0)).dynamic_parameters())


def test_default_is_independent_of_sampling(ur5):
    a = mmac.parametrize(ur5)
    b = mmac.parametrize(ur5, seed=11, samples=25)
    assert [a.blocks[k].m for k in BLOCKS] == [b.blocks[k].m for k in BLOCKS]


# ------------------------------------------------------------------ adapting a subset
@pytest.fixture(scope="module", params=["panda", "ur5"])
def last_link_case(request, panda, ur5):
    robot = {"panda": panda, "ur5": ur5}[request.param]
    return robot, mmac.parametrize(robot, known=robot.link_names[:-1])


def test_last_link_only_is_adapted(last_link_case):
    robot, par = last_link_case
    last = robot.link_names[-1]
    k = robot.nv - 1
    own = slice(10 * k, 10 * k + 10)
    assert par.free == tuple(f"{last}.{s}" for s in PARAMETER_SUFFIXES)
    assert par.has_known
    for name in BLOCKS:
        bm = par.blocks[name]
        assert 0 < bm.m <= 10
        mask = np.ones(10 * robot.nv, bool)
        mask[own] = False
        # θ depends on the last link's parameters only, and the regressor maps only into them
        np.testing.assert_array_equal(bm.beta[:, mask], 0.0)
        np.testing.assert_array_equal(bm.G[mask, :], 0.0)
        # the known part is everything else, at the URDF values
        np.testing.assert_array_equal(bm.pi_fixed[mask], robot.dynamic_parameters()[mask])
        np.testing.assert_array_equal(bm.pi_fixed[own], 0.0)
    # block sizes: numeric rank of the last link's columns of fresh samples
    reg = LinkRegressor(robot)
    rng = np.random.default_rng(2024)
    for name in BLOCKS:
        W = sample_block(reg, name, rng, 30)[:, own]
        norms = np.linalg.norm(W, axis=0)
        live = norms > 1e-12 * norms.max()
        s = np.linalg.svd(W[:, live] / norms[live], compute_uv=False)
        s = s / s[0]
        r = int(np.sum(s > 1e-8))
        assert par.blocks[name].m == r
        assert r == s.size or s[r] < 1e-6 * s[r - 1]


def test_last_link_identities(last_link_case, rng):
    robot, par = last_link_case
    check_with_known(par, robot, rng)
    q, dq, v, dv, *_ = _state(robot, rng)
    assert np.abs(par.known_torque(q, dq, v, dv)).max() > 0.1  # the known links do matter


def test_last_link_payload_is_in_class(last_link_case, rng):
    robot, par = last_link_case
    plant = robot.with_payload(0.5, com=(0, 0, 0.05))
    thetas = par.thetas_of(plant.dynamic_parameters())
    th, thD, thC = thetas
    assert th.shape == par.theta.shape and thD.shape == par.theta_D.shape and thC.shape == par.theta_C.shape
    assert not np.allclose(th, par.theta)  # the payload is visible in θ
    check_with_known(par, plant, rng, thetas=thetas)
    # and the nominal θ does not describe the payload plant
    q, dq, v, dv, *_ = _state(plant, rng)
    st = par.step(q, dq, v, dv)
    rhs = plant.mass_matrix(q) @ dv + plant.coriolis(q, dq) @ v + plant.gravity(q)
    assert np.abs(st.Y @ par.theta + st.y0 - rhs).max() > 1e-3


def test_plant_changing_a_known_link_is_outside(last_link_case):
    robot, par = last_link_case
    middle = robot.link_names[2]
    plant = robot.with_payload(0.5, com=(0.1, 0.05, 0.02), link=middle)
    with pytest.raises(mmac.ParametrizationError) as info:
        par.thetas_of(plant.dynamic_parameters())
    assert middle in str(info.value)


def test_known_whole_robot_has_empty_theta(thesis_robot, rng):
    """Everything known: θ is empty and the known remainder is the whole dynamics."""
    par = mmac.parametrize(thesis_robot, known=tuple(thesis_robot.link_names))
    assert par.m == par.m_D == par.m_C == 0
    check_with_known(par, thesis_robot, rng)


# ------------------------------------------------------------------ the hot path's gathers
@pytest.mark.parametrize("case", ["default", "thesis", "equivalent", "rescaled", "known_link"])
def test_hot_path_gathers_equal_the_G_products(thesis_robot, ur5, rng, case):
    """step_fast forms Y, YD, YC by gathering BlockMap.cols (then H for declared blocks)
    instead of multiplying by G; the regressors are the same matrices (BlockMap doc)."""
    robot = ur5 if case == "default" else thesis_robot
    if case == "default":
        par = mmac.parametrize(ur5)
    elif case == "known_link":
        par = mmac.parametrize(thesis_robot, known=("link1",), zero=("link2.my", "link2.mz"),
                               D={"a": {"link2.Izz": 1.0, "link2.m": 0.26**2}, "b": {"link2.Izz": 1.0}, "c": {"link2.mx": 0.26}})
    else:
        decl = thesis_declaration(thesis_robot, drop=("D", "theta_D1", "link2.Izz") if case == "equivalent" else None)
        if case == "rescaled":
            decl["inertial"]["theta3"] = {"link2.mx": 2 * 0.26}
        par = mmac.parametrize(thesis_robot, **decl)
    if case == "default":
        assert all(par.blocks[b].H is None for b in BLOCKS)  # base parameters: pure column selections
    else:
        assert any(par.blocks[b].H is not None for b in BLOCKS)
    reg = LinkRegressor(robot)
    for _ in range(3):
        q, dq, v, dv, *_ = _state(robot, rng)
        st = par.step(q, dq, v, dv)
        bases = reg.bases(q, dq)
        Y = np.hstack([reg.inertial(q, dq, v, dv) @ par.blocks["inertial"].G, reg.gravity(q) @ par.blocks["gravity"].G])
        _close(st.Y, Y, 1e-12)
        _close(st.YD, bases.W_D @ par.blocks["D"].G, 1e-12)
        _close(st.YC, bases.W_C @ par.blocks["C"].G, 1e-12)
