"""Adaptive joint friction: θ's viscous and Coulomb columns Y_f(q̇) (docs/friction.md).

Identities: Y_f(q̇) θ_f* is the plant's friction torque at every state, whatever v; the
step's stacked regressor carries the same columns; friction estimates frozen at zero on
an arm without friction change nothing, bit for bit; frozen at the true values on an
arm with friction, the controller is the rigid one plus the exact compensation.
Properties: Slotine–Li's V never increases with friction in the model class, the
thesis scheme's V (3.22) neither, the friction estimates stay non-negative; and on the
thesis arm with friction, adapting it lowers the tracking error (measured).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac import AdaptiveController, ConfigurationError, Friction, SlotineLi
from mmac.labels import parameter_labels
from mmac.parameter_table import parameter_rows

FRICTION = Friction([0.6, 0.3], [0.5, 0.2], eps=0.05)  # a smooth Coulomb term RK4 at 1 ms resolves


@pytest.fixture(scope="module")
def arm():
    return mmac.load_robot("thesis_2link")


@pytest.fixture(scope="module")
def par(arm):
    return th.parametrization(arm)


@pytest.fixture(scope="module")
def parf(par):
    return par.with_friction("both", eps=FRICTION.eps)




# ---------------------------------------------------------------------- the regressor
@pytest.mark.parametrize("name", ["thesis_2link", "ur5"])
@pytest.mark.parametrize("kind", ["viscous", "coulomb", "both"])
def test_friction_columns_are_the_friction_torque(name, kind):
    """Y θ with the friction columns minus the rigid Y θ is F_v q̇ + F_c tanh(q̇/ε) (mmac.Friction's
    own torque) at random states, for any v and v̇ (to 1e-12); the step's stacked regressor
    and the single evaluation Y agree; the names are F_v[joint] / F_c[joint]."""
    robot = mmac.load_robot(name)
    rigid = mmac.parametrize(robot)
    par = rigid.with_friction(kind, eps=0.02)
    n, m = robot.nv, rigid.m
    assert par.m == m + n * (2 if kind == "both" else 1)
    assert par.theta_names[:m] == rigid.theta_names
    assert par.theta_names[m] == ("F_c" if kind == "coulomb" else "F_v") + f"[{robot.joint_names[0]}]"
    rng = np.random.default_rng(3)
    Fv, Fc = rng.uniform(0.1, 2.0, n), rng.uniform(0.1, 2.0, n)
    truth = Friction(Fv if kind != "coulomb" else 0.0, Fc if kind != "viscous" else 0.0, eps=0.02)
    theta_f = par.friction.truth(truth)
    theta = np.concatenate([rigid.theta, theta_f])
    tau_f = truth.torque(n)
    for _ in range(5):
        q = robot.random_configuration(rng)
        dq, v, dv = (rng.standard_normal(n) for _ in range(3))
        Y = par.Y(q, dq, v, dv)
        rigid_part = rigid.Y(q, dq, v, dv) @ rigid.theta
        assert np.abs(Y @ theta - rigid_part - tau_f(dq)).max() <= 1e-12 * max(1.0, np.abs(rigid_part).max())
        assert np.array_equal(Y[:, m:], par.Y(q, dq, 2 * v + 1, -dv)[:, m:])  # Y_f depends on q̇ only
        st = par.step(q, dq, v, dv)
        assert np.abs(st.Y - Y).max() <= 1e-12 * max(1.0, np.abs(Y).max())
        np.testing.assert_array_equal(st.Y_D(dv), rigid.step(q, dq, v, dv).Y_D(dv))


def test_thetas_of_gives_the_plant_friction(parf, arm, with_friction):
    """θ_f* = [F_v; F_c] of the URDF (θ* of the parametrization) and of a given Friction."""
    assert np.array_equal(parf.theta[parf.friction_slice], np.zeros(4))  # the shipped arm has none
    rough = with_friction(arm, [0.6, 0.3], [0.5, 0.2])
    theta, _, _ = parf.thetas_of(rough.dynamic_parameters(), parf.urdf_friction(rough))
    np.testing.assert_array_equal(theta[parf.friction_slice], [0.6, 0.3, 0.5, 0.2])
    np.testing.assert_array_equal(parf.thetas_of(arm.dynamic_parameters(), FRICTION)[0][parf.friction_slice],
                                  [0.6, 0.3, 0.5, 0.2])
    assert "F_v[joint1]" in parf.describe() and "θ friction" in parf.describe()
    labels = parameter_labels(parf, "theta")
    assert "F_v[joint2]" in labels[6] and "F_c[joint1]" in labels[7]  # the figures' legends
    assert labels[6].endswith("[N·m·s/rad]") and labels[7].endswith("[N·m]")
    fingers = mmac.parametrize(mmac.load_robot("panda", locked_joints=("panda_finger_joint2",)), friction="both")
    rows = [r for r in parameter_rows(fingers) if r.name.endswith("[panda_finger_joint1]")]
    assert [r.unit for r in rows] == ["N·s/m", "N"]  # a prismatic joint's friction


# ---------------------------------------------------------------------- the compiled step
@pytest.mark.parametrize("name", ["thesis_2link", "ur5"])  # the Coriolis basis, and each model's W_C(q, q̇, ŝ)
def test_compiled_step_adds_the_friction_columns(name):
    """The thesis scheme's compiled step with friction columns, against the same models without
    them (base parameters, N = 2, same θ_f in both models): u gains Y_f(q̇) θ_f, s̃ and every
    rigid derivative are unchanged, and θ̇_f(i) = −Γ_f Y_f(q̇)ᵀ s̃_(i) (3.21), at random states."""
    robot = mmac.load_robot(name)
    rigid = mmac.parametrize(robot)
    par = rigid.with_friction("both", eps=0.05)
    n, m, mf = robot.nv, rigid.m, par.friction.m
    rng = np.random.default_rng(7)
    theta_f = rng.uniform(0.2, 1.0, mf)
    gamma_f = rng.uniform(1.0, 3.0, mf)
    models_r, models_f = [], []
    for k in range(2):
        th0 = rigid.theta * rng.uniform(0.8, 1.2, m)
        common = dict(theta_D=rigid.theta_D * rng.uniform(0.9, 1.1, rigid.m_D), theta_C=rigid.theta_C,
                      s_hat=rng.standard_normal(n) * 0.1, K0=2.0, Lambda1=1.5, Gamma_D=0.1, Gamma_C=0.1)
        models_r.append(mmac.AdaptiveModel(th0, Gamma=2.0, **common))
        models_f.append(mmac.AdaptiveModel(np.r_[th0, theta_f], Gamma=np.diag(np.r_[np.full(m, 2.0), gamma_f]), **common))
    traj = mmac.Sinusoid(np.zeros(n), 0.4, 1.3)
    c_r = AdaptiveController(rigid, models_r, Lambda=2.0, trajectory=traj)
    c_f = AdaptiveController(par, models_f, Lambda=2.0, trajectory=traj)
    x_r, x_f = c_r.initial_state(), c_f.initial_state()
    K_r, K_f = x_r.size // 2, x_f.size // 2
    keep = np.r_[np.arange(n + m), np.arange(n + m + mf, K_f)]  # the rigid entries of a model's row
    for _ in range(4):
        q, dq = robot.random_configuration(rng), rng.standard_normal(n)
        t = float(rng.uniform(0, 3))
        u_r, dx_r, st_r = c_r.rhs(t, q, dq, x_r, sigma=0)
        u_f, dx_f, st_f = c_f.rhs(t, q, dq, x_f, sigma=0)
        Yf = par.friction.regressor(dq)
        scale = max(1.0, np.abs(u_r).max())
        assert np.abs(u_f - u_r - Yf @ theta_f).max() <= 1e-12 * scale
        np.testing.assert_array_equal(st_f, st_r)
        for i in range(2):
            row_r, row_f = dx_r[i * K_r : (i + 1) * K_r], dx_f[i * K_f : (i + 1) * K_f]
            assert np.abs(row_f[keep] - row_r).max() <= 1e-10 * max(1.0, np.abs(row_r).max())
            np.testing.assert_allclose(row_f[n + m : n + m + mf], -gamma_f * (Yf.T @ st_f[i]), rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------------- the thesis scheme
def _models(par, friction0=None, gamma_f=5.0):
    """The thesis's Case I models, with friction estimates friction0 (default 0) and gain gamma_f."""
    out = []
    for mo in th.models("I", "multiple"):
        if par.friction is not None:
            f0 = np.zeros(par.friction.m) if friction0 is None else np.asarray(friction0, float)
            mo = dataclasses.replace(mo, theta=np.concatenate([mo.theta, f0]),
                                     Gamma=np.diag(np.concatenate([np.full(5, float(mo.Gamma)), np.full(par.friction.m, gamma_f)])))
        out.append(mo)
    return out


def _controller(par, models, **kw):
    with warnings.catch_warnings():  # θ_D(0) of the thesis's models 1 and 2 is clipped into (3.51)
        warnings.filterwarnings("ignore", message="model .* outside its projection box")
        return AdaptiveController(par, models, Lambda=th.LAMBDA, theta_D_bounds=th.THETA_D_BOUNDS, lam=th.LAM,
                                  T_min=th.T_MIN, dt=1e-3, **kw)


def _frozen(par, values):
    """A θ box that freezes the friction entries at ``values`` and leaves the rest free (±1e9)."""
    lo, hi = np.full(par.m, -1e9), np.full(par.m, 1e9)
    lo[par.friction_slice] = hi[par.friction_slice] = values
    return lo, hi


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_frozen_zero_friction_changes_nothing(par, parf, arm, method):
    """No friction in the plant, friction estimates frozen at 0: the same run as without friction
    columns, bit for bit (q, u, σ and every rigid estimate), with the three models switching."""
    traj = th.trajectory("I")
    a = mmac.simulate(arm, _controller(par, _models(par)), traj, th.Q0, th.DQ0, t_final=1.5, dt=1e-3, method=method)
    box = _frozen(parf, 0.0)
    b = mmac.simulate(arm, _controller(parf, _models(parf), theta_bounds=box), traj, th.Q0, th.DQ0, t_final=1.5, dt=1e-3,
                      method=method)
    assert a.switches, "the models should switch in this run"
    for key in ("q", "dq", "u", "sigma", "J", "theta_D", "theta_C", "s_hat"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    np.testing.assert_array_equal(a.theta, b.theta[..., :5])
    assert np.all(b.theta[..., 5:] == 0.0)


def test_frozen_true_friction_is_exact_compensation(par, parf, arm):
    """Friction in the plant and the estimates frozen at its true values: the run is the rigid
    controller's on the arm without friction (to round-off), and the torque is the rigid one
    plus F_v q̇ + F_c tanh(q̇/ε) exactly."""
    traj = th.trajectory("I")
    truth = parf.friction.truth(FRICTION)
    a = mmac.simulate(arm, _controller(par, _models(par)), traj, th.Q0, th.DQ0, t_final=1.5, dt=1e-3)
    c = _controller(parf, _models(parf, truth), theta_bounds=_frozen(parf, truth))
    b = mmac.simulate(arm, c, traj, th.Q0, th.DQ0, t_final=1.5, dt=1e-3, friction=FRICTION)
    np.testing.assert_array_equal(a.sigma, b.sigma)
    assert np.abs(a.q - b.q).max() < 1e-10 and np.abs(a.theta - b.theta[..., :5]).max() < 1e-9
    tau_f = FRICTION.torque(2)
    np.testing.assert_allclose(b.u - np.apply_along_axis(tau_f, 1, b.dq), a.u, rtol=0, atol=1e-8)


def _rms_tail(res, seconds):
    k = res.t >= res.t[-1] - seconds
    return float(np.sqrt(np.mean(np.sum(res.e[k] ** 2, axis=1))))


def test_adapting_friction_lowers_the_tracking_error(par, parf, arm):
    """The thesis arm with viscous and Coulomb friction (FRICTION) on Case II's sinusoid, the
    three models of Case I, 15 s: adapting friction from θ_f(0) = 0 (Γ_f = 5) against not
    adapting it. RMS ‖e‖ over the last 5 s, measured 0.215 rad without and 0.0095 rad with
    (docs/friction.md); the criterion, fixed before measuring, is half. The friction estimates
    stay non-negative (their default box [0, ∞)). (On Case I's set point q̇ → 0 and the
    friction torque with it: both runs converge there, docs/friction.md.)"""
    traj = th.trajectory("II")
    off = mmac.simulate(arm, _controller(par, _models(par)), traj, th.Q0, th.DQ0, t_final=15.0, dt=1e-3, friction=FRICTION)
    on = mmac.simulate(arm, _controller(parf, _models(parf)), traj, th.Q0, th.DQ0, t_final=15.0, dt=1e-3, friction=FRICTION)
    e_off, e_on = _rms_tail(off, 5.0), _rms_tail(on, 5.0)
    assert np.all(on.theta[..., 5:] >= 0.0)
    assert np.count_nonzero(on.theta[1:, :, 5:] == 0.0) > 100  # the projection held some at 0 (3.36)
    assert e_on < 0.5 * e_off, (e_on, e_off)


def test_thesis_V_never_increases_with_friction(arm, with_friction):
    """One model (Ch. 3) on an arm whose URDF friction is in the model class: V (3.22) with
    θ̃_f in it never increases (Lemma 3.1 holds as is with the friction columns)."""
    rough = with_friction(arm, [0.6, 0.3], [0.5, 0.2])
    parf = th.parametrization(rough).with_friction("both", eps=FRICTION.eps)
    model = _models(parf)[2]
    c = _controller(parf, [model])
    res = mmac.simulate(rough, c, th.trajectory("I"), th.Q0, th.DQ0, t_final=5.0, dt=1e-3,
                        friction=parf.urdf_friction(rough))
    V = res.V[:, 0]
    assert np.all(np.isfinite(V))
    assert np.diff(V).max() <= 1e-9 * V[0], np.diff(V).max()
    assert np.abs(res.theta[-1, 0, 5:] - res.theta[0, 0, 5:]).max() > 1e-3  # the friction estimates moved


def test_slotine_li_V_never_increases_with_friction(arm, with_friction):
    """Slotine–Li with the friction columns on an arm whose URDF friction is in the model
    class: V = ½ sᵀ D s + ½ θ̃ᵀ Γ⁻¹ θ̃ (θ̃_f included) never increases (V̇ = −sᵀ K_D s)."""
    rough = with_friction(arm, [0.6, 0.3], [0.5, 0.2])
    parf = th.parametrization(rough).with_friction("both", eps=FRICTION.eps)
    rng = np.random.default_rng(0)
    theta0 = parf.theta * rng.uniform(0.6, 1.4, parf.m)
    theta0[parf.friction_slice] = 0.0
    c = SlotineLi(parf, theta=theta0, Gamma=np.diag(rng.uniform(2.0, 20.0, parf.m)), K_D=np.diag([4.0, 2.0]),
                  trajectory=th.trajectory("I"))
    res = mmac.simulate(rough, c, th.trajectory("I"), th.Q0, th.DQ0, t_final=5.0, dt=1e-3, friction=parf.urdf_friction(rough))
    assert np.all(np.isfinite(res.V))
    assert np.diff(res.V).max() <= 1e-10 * res.V[0], np.diff(res.V).max()
    assert np.abs(res.theta[-1, 5:]).max() > 1e-3


def test_composite_with_friction(arm, with_friction):
    """Composite adaptation with the friction columns, in Y and in N (u = d/dt (D q̇) − Cᵀ q̇ +
    φ + Y_f(q̇) θ_f*: friction has no d/dt term), on an arm whose URDF friction is in the
    model class, Case II's sinusoid. With θ̂ = θ* held (Γ = 0) the filtered-torque
    prediction is exact, ε = W_f θ* − τ_f = 0 to RK4's error (measured 1e-12 after the first
    second); adapting from 0.7 θ*, V never increases (1e-10 V(0) between samples). (ε then
    falls from 0.32 to 0.038 RMS over 15 s, slower than on the rigid arm: docs/friction.md.)"""
    rough = with_friction(arm, [0.6, 0.3], [0.5, 0.2])
    parf = th.parametrization(rough).with_friction("both", eps=FRICTION.eps)
    traj = th.trajectory("II")
    friction = parf.urdf_friction(rough)
    held = mmac.CompositeAdaptive(parf, theta=parf.theta, Gamma=0.0, K_D=5.0, lambda_f=10.0, R=0.3, trajectory=traj)
    res = mmac.simulate(rough, held, traj, th.Q0, th.DQ0, t_final=3.0, dt=1e-3, friction=friction)
    assert np.abs(res.epsilon[res.t >= 1.0]).max() < 1e-9 * np.abs(res.u).max()
    c = mmac.CompositeAdaptive(parf, theta=0.7 * parf.theta, Gamma=100.0, K_D=5.0, lambda_f=10.0, R=0.3, trajectory=traj)
    res = mmac.simulate(rough, c, traj, th.Q0, th.DQ0, t_final=6.0, dt=1e-3, friction=friction)
    assert np.all(np.isfinite(res.V)) and np.diff(res.V).max() <= 1e-10 * res.V[0], np.diff(res.V).max()
    assert np.abs(res.theta[-1, 5:] - res.theta[0, 5:]).max() > 1e-2  # the friction estimates moved


# ---------------------------------------------------------------------- bad input
def test_bad_friction_options_are_named(arm, par, parf):
    with pytest.raises(ConfigurationError, match="friction: expected None, \"viscous\""):
        par.with_friction("dry")
    with pytest.raises(ConfigurationError, match="friction_eps"):
        mmac.parametrize(arm, friction="coulomb", friction_eps=-1.0)
    with pytest.raises(ConfigurationError, match="outside the model class"):  # a Coulomb ε not the columns'
        parf.thetas_of(arm.dynamic_parameters(), Friction(0.0, 0.3, eps=1e-3))
    lo, hi = _frozen(parf, 0.0)
    lo[parf.friction_slice.start + 1] = -0.1
    with pytest.raises(ConfigurationError, match=r"F_v\[joint2\].*non-negative"):
        _controller(parf, _models(parf), theta_bounds=(lo, hi))
    with pytest.raises(ConfigurationError, match=r"F_v\[joint2\].*non-negative"):
        SlotineLi(parf, Gamma=1.0, theta_bounds=(lo, hi))
    coupled = [dataclasses.replace(mo, Gamma=mo.Gamma + 0.1 * np.eye(9, k=4)) for mo in _models(parf)]
    with pytest.raises(ConfigurationError, match="friction rows"):
        _controller(parf, [dataclasses.replace(mo, Gamma=(mo.Gamma + mo.Gamma.T) / 2) for mo in coupled])
    with pytest.raises(mmac.ShapeError, match="model 1 theta"):  # θ(0) without its friction entries
        _controller(parf, _models(par))
    with pytest.raises(ConfigurationError, match="CilizNarendraController does not take friction columns"):
        mmac.CilizNarendraController(parf, _models(parf), trajectory=th.trajectory("I"))
    with pytest.raises(ConfigurationError, match="ComputedTorque does not take friction columns"):
        mmac.ComputedTorque(parf, trajectory=th.trajectory("I"))
    links = mmac.parametrize(arm, D="links", friction="viscous")  # physical Slotine–Li adapts θ_D's link parameters only
    with pytest.raises(ConfigurationError, match="physical: .*no friction columns"):
        SlotineLi(links, Gamma=1.0, physical=True)


# ---------------------------------------------------------------------- TOML
def test_toml_friction_keys(tmp_path):
    """examples/thesis_friction.toml: [parametrization] friction and friction_eps build the
    thesis parametrization with the friction columns, the same controller as in Python
    (a short run equal bit for bit); a bad value is named."""
    from pathlib import Path

    from mmac.config import load_config

    path = Path(__file__).resolve().parents[1] / "examples" / "thesis_friction.toml"
    with warnings.catch_warnings():  # models 1 and 2: θ_D(0) clipped into (3.51)
        warnings.filterwarnings("ignore", message=".*outside its projection box")
        cfg = load_config(path, t_final=0.3)
    par = cfg.controller.par
    assert par.friction.kinds == ("viscous", "coulomb") and par.friction.eps == 0.05
    assert par.theta_names[5:] == ("F_v[joint1]", "F_v[joint2]", "F_c[joint1]", "F_c[joint2]")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="model .* outside its projection box")
        res = cfg.simulate()
    assert res.info["friction"]["coulomb"] == [0.5, 0.2]
    parf = th.parametrization(mmac.load_robot("thesis_2link")).with_friction("both", eps=0.05)
    mine = _controller(parf, [dataclasses.replace(mo, Gamma=np.diag([10.0] * 5 + [5.0] * 4)) for mo in _models(parf)])
    ref = mmac.simulate(mmac.load_robot("thesis_2link"), mine, th.trajectory("II"), th.Q0, th.DQ0, t_final=0.3, dt=1e-3,
                        friction=Friction([0.6, 0.3], [0.5, 0.2], eps=0.05))
    np.testing.assert_array_equal(res.q, ref.q)
    np.testing.assert_array_equal(cfg.truth[0][5:], [0.6, 0.3, 0.5, 0.2])  # θ_f* of [plant] friction, for the figures
    text = path.read_text().replace('friction = "both"', 'friction = "dry"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ConfigurationError, match="parametrization.friction: unknown value 'dry'"):
        load_config(bad)
