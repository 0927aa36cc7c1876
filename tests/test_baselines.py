"""The baseline controllers (issue 15, items 1–3): computed torque (2.7) and PD + gravity,
Slotine–Li, composite adaptation. Properties, not stored numbers: the closed-loop error
equation (2.8) against its closed form, Lyapunov functions that never increase and the
energy balances they come from, the Γ = 0 law against the passivity controller, the
filtered-torque identity τ_f = W_f θ*, and every kind through a config, `mmac run`, the
figures and the replay. Derivations: docs/baselines.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import simpson

import mmac
import mmac.thesis as th
from mmac.cli import main
from mmac.config import parse_config
from mmac.control import CompositeAdaptive, ComputedTorque, PDPlusGravity, SlotineLi
from mmac.control.kernels import signals
from mmac.errors import ConfigurationError

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

PANDA_LOCKS = ["panda_finger_joint1", "panda_finger_joint2"]

#: a persistently exciting reference for the thesis arm: two frequencies, both joints
PE = mmac.Sinusoid([np.pi / 3, np.pi / 6], [1.0, 0.8], [1.0, 2.3], [0.0, np.pi / 2])


@pytest.fixture(scope="module")
def thesis_par(thesis_robot):
    return th.parametrization(thesis_robot)


@pytest.fixture(scope="module")
def panda():
    robot = mmac.load_robot("panda", locked_joints=PANDA_LOCKS)
    return robot, mmac.parametrize(robot)


def _closed_form(t, e0, de0, kp, kv):
    """The solution of ë + k_v ė + k_p e = 0 per joint (underdamped: k_v² < 4 k_p), (T, nv)."""
    alpha = kv / 2.0
    omega = np.sqrt(kp - alpha**2)
    t = t[:, None]
    return np.exp(-alpha * t) * (e0 * np.cos(omega * t) + (de0 + alpha * e0) / omega * np.sin(omega * t))


def _ct_case(robot):
    n = robot.nv
    mid = np.zeros(n) if not np.all(np.isfinite(robot.lower)) else 0.5 * (robot.lower + robot.upper)
    traj = mmac.Sinusoid(mid, 0.3, np.linspace(0.8, 1.6, n))
    kp, kv = np.linspace(16.0, 36.0, n), np.linspace(4.0, 6.0, n)
    e0, de0 = 0.1 * np.cos(np.arange(n)), 0.2 * np.sin(np.arange(n) + 1.0)
    qd, dqd, _ = traj(0.0)
    return traj, kp, kv, e0, de0, qd + e0, dqd + de0


# ====================================================================== computed torque
@pytest.mark.parametrize("arm", ["thesis_2link", "panda"])
def test_computed_torque_error_obeys_2_8(arm, thesis_robot, thesis_par, panda):
    """With the true parameters the error obeys (2.8), ë + K_v ė + K_p e = 0: the run's e(t)
    equals the closed-form solution to 1e-6 rad over 5 s (RK4 at dt = 1 ms); with a wrong
    θ_D it does not (the comparison can fail)."""
    robot, par = (thesis_robot, thesis_par) if arm == "thesis_2link" else panda
    traj, kp, kv, e0, de0, q0, dq0 = _ct_case(robot)
    ref = None
    for scale in (1.0, 1.2):
        c = ComputedTorque(par, Kp=kp, Kv=kv, theta_D=scale * par.theta_D, trajectory=traj)
        res = mmac.simulate(robot, c, traj, q0, dq0, t_final=5.0, dt=1e-3, method="rk4")
        ref = _closed_form(res.t, e0, de0, kp, kv)
        gap = np.abs(res.e - ref).max()
        if scale == 1.0:
            assert res.complete and gap < 1e-6, gap
        else:
            assert gap > 1e-3, gap


def test_computed_torque_refuses_an_indefinite_inertia_estimate(thesis_robot, thesis_par, tmp_path):
    """mmac compare examples/compare/thesis_case_i.toml ran computed torque on the thesis's
    model 1, θ_D = (0.01, 0.01, 0.01), whose D̂(q) is indefinite: the arm reached 5660 rad/s
    and 8910 rad of error, reported as a complete run (a new user's report). It is refused,
    naming θ_D, λ_min and q; certify=False runs it anyway; compare lists it as skipped."""
    traj = th.trajectory("I")
    with pytest.raises(mmac.ConfigurationError, match=r"theta_D = \[0.01, 0.01, 0.01\]: D̂\(q\) is not positive definite "
                                                      r"\(λ_min = -0.01 at q = .*certify=False"):
        ComputedTorque(thesis_par, theta_D=[0.01, 0.01, 0.01], trajectory=traj)
    ComputedTorque(thesis_par, theta_D=[0.01, 0.01, 0.01], trajectory=traj, certify=False)
    ComputedTorque(thesis_par, theta_D=1.2 * thesis_par.theta_D, trajectory=traj)  # positive definite: accepted
    from mmac.compare import compare

    c = compare(EXAMPLES / "compare" / "thesis_case_i.toml", t_final=0.01)
    assert "computed-torque" not in c.results and "not positive definite" in c.skipped["computed-torque"]


@pytest.mark.parametrize("law", ["pd-gravity", "computed-torque"])
def test_a_fixed_gain_law_too_stiff_for_dt_says_so(law, thesis_robot, thesis_par):
    """pd-gravity's default gains diverged in 3 ms on a Kinova (D66 = 7.8e-4 kg m²) with
    only "joint speed exceeds 10000": the Diverged message now gives the error dynamics'
    fastest pole against dt. A law that does not diverge gets no hint."""
    traj = th.trajectory("I")
    stiff = (PDPlusGravity(thesis_par, Kp=1e6, Kd=1e5, trajectory=traj) if law == "pd-gravity"
             else ComputedTorque(thesis_par, Kp=1e8, Kv=2e4, trajectory=traj))
    with pytest.raises(mmac.Diverged, match=r"fastest pole \|λ\| = .* 1/s, \|λ\|·dt = .* at dt = 0.001 s: too stiff"):
        mmac.simulate(thesis_robot, stiff, traj, th.Q0, th.DQ0, t_final=0.5, dt=1e-3)
    assert stiff.failure_hint(np.zeros(0)) != ""
    calm = PDPlusGravity(thesis_par, trajectory=traj) if law == "pd-gravity" else ComputedTorque(thesis_par, trajectory=traj)
    assert calm.failure_hint(np.zeros(0)) == ""


def test_pd_gravity_set_point_energy(thesis_robot, thesis_par):
    """PD + exact gravity at a set point: V = ½ q̇ᵀ D q̇ + ½ eᵀ K_p e never increases (V̇ =
    −q̇ᵀ K_d q̇) and e → 0. Allowed increase between samples: 1e-10 V(0), RK4's error at 1 ms."""
    goal = mmac.SetPoint([np.pi / 2, 0.3])
    Kp, Kd = np.diag([60.0, 40.0]), np.diag([12.0, 8.0])
    c = PDPlusGravity(thesis_par, Kp=Kp, Kd=Kd, trajectory=goal)
    res = mmac.simulate(thesis_robot, c, goal, th.Q0, th.DQ0, t_final=8.0, dt=1e-3)
    D = thesis_robot.mass_matrices(res.q)
    V = 0.5 * (np.einsum("ti,tij,tj->t", res.dq, D, res.dq) + np.einsum("ti,ij,tj->t", res.e, Kp, res.e))
    assert np.diff(V).max() <= 1e-10 * V[0]
    assert np.abs(res.e[-1]).max() < 1e-3 * np.abs(res.e[0]).max()


def test_pd_gravity_compensates_the_given_estimate(thesis_robot, thesis_par):
    """At rest on the set point the torque is φ̂(q): the URDF's φ with the true θ, and the
    gravity block of a wrong θ scaled with it (φ̂ is linear in θ's gravity part)."""
    goal = mmac.SetPoint([0.4, -0.2])
    q = goal(0.0)[0]
    true = PDPlusGravity(thesis_par, trajectory=goal).control(0.0, q, np.zeros(2), None)
    np.testing.assert_allclose(true, thesis_robot.gravity(q), rtol=1e-12, atol=1e-12)
    wrong = PDPlusGravity(thesis_par, theta=1.3 * thesis_par.theta, trajectory=goal).control(0.0, q, np.zeros(2), None)
    np.testing.assert_allclose(wrong, 1.3 * true, rtol=1e-12, atol=1e-12)


# ====================================================================== Slotine–Li
def _V_checks(res, V0_tol=1e-10):
    """V finite, and never increasing by more than V0_tol V(0) between samples."""
    V = res.V
    assert V.shape == res.t.shape and np.all(np.isfinite(V))
    return np.diff(V).max() <= V0_tol * V[0], np.diff(V).max()


def _energy_residual(res, K_D, R=None):
    """(V(T) − V(0) + ∫ (sᵀ K_D s + εᵀ R ε) dt) / V(0) (Simpson's rule, error O(dt⁴): about
    4e-8 at 1 ms on these runs, 16 times less at 0.5 ms): 0 for V̇ = −sᵀ K_D s − εᵀ R ε,
    negative where projection takes more energy out."""
    rate = np.einsum("ti,ij,tj->t", res.s, K_D, res.s)
    if R is not None:
        rate = rate + np.einsum("ti,ij,tj->t", res.epsilon, R, res.epsilon)
    return (res.V[-1] - res.V[0] + simpson(rate, x=res.t)) / res.V[0]


def _energy_gap(res, K_D, R=None):
    return abs(_energy_residual(res, K_D, R))


@pytest.mark.parametrize("seed, boxed, traj", [(0, False, "II"), (1, True, "II"), (2, False, "I"), (3, True, "I"),
                                               (4, True, "PE")])
def test_slotine_li_V_never_increases(seed, boxed, traj, thesis_robot, thesis_par):
    """Slotine–Li's V = ½ sᵀ D s + ½ θ̃ᵀ Γ⁻¹ θ̃ never increases, with and without a box
    holding θ*, from random θ̂(0) (±40 %), on a set point and on sinusoids. Allowed increase
    between samples: 1e-10 V(0) (RK4 at 1 ms; the observed maximum is negative on every run).
    Without a box V decreases by exactly ∫ sᵀ K_D s (to 1e-6 V(0): the quadrature's error),
    with one by at least that much (projection only takes energy out)."""
    par = thesis_par
    rng = np.random.default_rng(seed)
    theta0 = par.theta * rng.uniform(0.6, 1.4, par.m)
    box = (0.5 * par.theta, 1.5 * par.theta) if boxed else None
    trajectory = PE if traj == "PE" else th.trajectory(traj)
    K_D = np.diag([4.0, 2.0])
    c = SlotineLi(par, theta=theta0, Gamma=np.diag(rng.uniform(2.0, 20.0, par.m)), K_D=K_D, theta_bounds=box,
                  trajectory=trajectory)
    res = mmac.simulate(thesis_robot, c, trajectory, th.Q0, th.DQ0, t_final=10.0, dt=1e-3)
    ok, worst = _V_checks(res)
    assert ok, worst
    if boxed:  # projection was active, kept θ̂ in the box, and only took energy out
        assert np.all(res.theta >= box[0]) and np.all(res.theta <= box[1])
        assert np.any((res.theta == box[0]) | (res.theta == box[1]))
        assert _energy_residual(res, K_D) < 1e-6
    else:
        assert _energy_gap(res, K_D) < 1e-6


def test_slotine_li_V_never_increases_on_the_panda(panda):
    """The same on the Panda (51 parameters, a box holding θ*), over 2 s."""
    robot, par = panda
    rng = np.random.default_rng(5)
    theta0 = par.theta * rng.uniform(0.7, 1.3, par.m)
    box = (par.theta - 0.5 * np.abs(par.theta) - 1e-3, par.theta + 0.5 * np.abs(par.theta) + 1e-3)
    traj, *_ = _ct_case(robot)
    c = SlotineLi(par, theta=theta0, Gamma=0.5, K_D=10.0, Lambda=5.0, theta_bounds=box, trajectory=traj)
    q0, dq0 = traj(0.0)[0] + 0.05, traj(0.0)[1]
    res = mmac.simulate(robot, c, traj, q0, dq0, t_final=2.0, dt=1e-3)
    ok, worst = _V_checks(res)
    assert ok, worst


def test_slotine_li_without_adaptation_is_the_passivity_controller(thesis_robot, thesis_par):
    """θ̂(0) = θ* and Γ = 0: θ̂ stays θ*, and the torque of every instant equals the
    true-parameter passivity controller u = D v̇ + C v + φ − K_D s (to round-off). Γ = 0
    exactly is allowed (positive semidefinite); V is then ½ sᵀ D s, still non-increasing."""
    par, traj = thesis_par, th.trajectory("II")
    K_D = np.array([[5.0, 1.0], [1.0, 3.0]])
    c = SlotineLi(par, theta=par.theta, Gamma=0.0, K_D=K_D, Lambda=th.LAMBDA, trajectory=traj)
    res = mmac.simulate(thesis_robot, c, traj, th.Q0, th.DQ0, t_final=5.0, dt=1e-3)
    assert np.array_equal(res.theta, np.broadcast_to(par.theta, res.theta.shape))
    ref = []
    for t, q, dq in zip(res.t, res.q, res.dq):
        _, _, v, dv, s = signals(q, dq, *traj(t), np.asarray(th.LAMBDA, float) * np.eye(2))
        ref.append(thesis_robot.mass_matrix(q) @ dv + thesis_robot.coriolis(q, dq) @ v + thesis_robot.gravity(q) - K_D @ s)
    ref = np.array(ref)
    np.testing.assert_allclose(res.u, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    ok, worst = _V_checks(res)
    assert ok, worst


def test_slotine_li_law_is_its_regressor_form(thesis_par):
    """The compiled tick (3 Pinocchio calls by polarization) is u = Y θ̂ + y0 − K_D s and
    θ̂̇ = −Γ Yᵀ s with the parametrization's own Y (3.3), on a parametrization with known links."""
    robot = mmac.load_robot("panda", locked_joints=PANDA_LOCKS)
    par = mmac.parametrize(robot, known=["panda_link1", "panda_link2"])
    rng = np.random.default_rng(3)
    traj, *_ = _ct_case(robot)
    theta = par.theta * rng.uniform(0.5, 1.5, par.m)
    G = np.diag(rng.uniform(0.1, 2.0, par.m))
    c = SlotineLi(par, theta=theta, Gamma=G, K_D=3.0, Lambda=2.0, trajectory=traj)
    q, dq = robot.random_configuration(rng), rng.standard_normal(robot.nv)
    u, dx = c.evaluate(0.7, q, dq, theta.copy())
    _, _, v, dv, s = signals(q, dq, *traj(0.7), 2.0 * np.eye(robot.nv))
    Y = par.Y(q, dq, v, dv)
    np.testing.assert_allclose(u, Y @ theta + par.known_torque(q, dq, v, dv) - 3.0 * s, rtol=0, atol=1e-11)
    np.testing.assert_allclose(dx, -G @ Y.T @ s, rtol=0, atol=1e-11)


# ====================================================================== composite
def test_composite_filtered_torque_identity(thesis_robot, thesis_par):
    """τ_f = W_f θ* exactly (docs/baselines.md#composite): with θ̂ = θ* and Γ = 0 the
    prediction error ε stays at zero from a moving start (q̇(0) ≠ 0: the filter of
    d/dt (D q̇) starts at the first measurement), up to RK4's error, which falls with dt⁴."""
    par, traj = thesis_par, th.trajectory("II")
    worst = []
    for dt in (1e-3, 5e-4):
        c = CompositeAdaptive(par, theta=par.theta, Gamma=0.0, K_D=5.0, lambda_f=10.0, trajectory=traj, dt=dt)
        res = mmac.simulate(thesis_robot, c, traj, th.Q0, th.DQ0, t_final=2.0, dt=dt)
        worst.append(np.abs(res.epsilon).max())
        assert np.abs(res.u).max() > 1.0  # the torque is no small one: ε ≈ 0 says something
    assert worst[0] < 1e-7 and worst[1] < worst[0] / 10, worst


def test_composite_filter_sees_the_applied_torque(thesis_robot, thesis_par):
    """Under a torque limit (simulate(saturate=True)) the filter takes the clipped torque, the
    one the arm gets: with θ̂ = θ* and Γ = 0, ε stays at zero while the limit is active."""
    import copy

    plant = copy.deepcopy(thesis_robot)
    plant.model.effortLimit = np.array([4.0, 1.5])
    par, traj = thesis_par, th.trajectory("II")
    c = CompositeAdaptive(par, theta=par.theta, Gamma=0.0, K_D=5.0, lambda_f=10.0, trajectory=traj)
    res = mmac.simulate(plant, c, traj, th.Q0, th.DQ0, t_final=2.0, dt=1e-3, saturate=True)
    assert res.info["saturation"]["ticks"] > 100
    assert np.abs(res.epsilon).max() < 1e-7


def test_composite_prediction_error_vanishes_and_V_never_increases(thesis_robot, thesis_par):
    """On a persistently exciting sinusoid the prediction error ε → 0 (its RMS over the last
    second below 1 % of the first second's) and V = ½ sᵀ D s + ½ θ̃ᵀ Γ⁻¹ θ̃ never increases
    (allowed: 1e-10 V(0) between samples)."""
    par = thesis_par
    c = CompositeAdaptive(par, theta=0.7 * par.theta, Gamma=100.0, K_D=5.0, lambda_f=10.0, R=0.3, trajectory=PE)
    res = mmac.simulate(thesis_robot, c, PE, th.Q0, th.DQ0, t_final=15.0, dt=1e-3)
    eps = np.linalg.norm(res.epsilon, axis=1)
    first, last = np.sqrt(np.mean(eps[res.t <= 1.0] ** 2)), np.sqrt(np.mean(eps[res.t >= 14.0] ** 2))
    assert last < 1e-2 * first, (first, last)
    ok, worst = _V_checks(res)
    assert ok, worst


def test_composite_energy_balance(thesis_robot, thesis_par):
    """V decreases by exactly ∫ (sᵀ K_D s + εᵀ R ε) dt (V̇ = −sᵀ K_D s − εᵀ R ε, the derivation's
    claim), to 1e-6 V(0). (From a start far from the reference with a large Γ the first
    milliseconds are fast and RK4's own error at 1 ms reaches 1e-5 V(0); it falls as dt⁴.)"""
    par = thesis_par
    K_D, R = np.diag([5.0, 3.0]), np.array([[0.3, 0.1], [0.1, 0.2]])
    c = CompositeAdaptive(par, theta=0.7 * par.theta, Gamma=10.0, K_D=K_D, lambda_f=10.0, R=R, trajectory=PE)
    qd, dqd, _ = PE(0.0)
    res = mmac.simulate(thesis_robot, c, PE, qd + 0.1, dqd - 0.2, t_final=4.0, dt=1e-3)
    assert _energy_gap(res, K_D, R) < 1e-6


def test_composite_with_a_box(thesis_robot, thesis_par):
    """With a box holding θ*, θ̂ stays in it and V still never increases."""
    par = thesis_par
    box = (0.8 * par.theta, 1.2 * par.theta)
    c = CompositeAdaptive(par, theta=0.85 * par.theta, Gamma=50.0, K_D=4.0, R=0.3, theta_bounds=box, trajectory=PE)
    res = mmac.simulate(thesis_robot, c, PE, th.Q0, th.DQ0, t_final=5.0, dt=1e-3)
    assert np.all(res.theta >= box[0]) and np.all(res.theta <= box[1])
    ok, worst = _V_checks(res)
    assert ok, worst


# ====================================================================== configs, CLI, figures, replay
BASE = {
    "t_final": 0.3,
    "arm": {"robot": "thesis_2link"},
    "parametrization": {"preset": "thesis"},
    "initial": {"q": ["pi/6", "pi/3"], "dq": [0.2, 0.1]},
    "trajectory": {"kind": "sinusoid", "offset": ["pi/3", "pi/6"], "amplitude": 1.0, "omega": 1.0,
                   "phase": [0.0, "pi/2"]},
}
KINDS = {
    "computed-torque": ({"Kp": [25.0, 36.0], "Kv": 10.0}, [{"theta_D": "true*1.1"}], ComputedTorque),
    "pd-gravity": ({"Kp": 80.0, "Kd": "3*diag(D(q0))"}, [], PDPlusGravity),
    "slotine-li": ({"K_D": 5.0}, [{"theta": "true*0.8", "gains": {"Gamma": 5.0}}], SlotineLi),
    "composite": ({"K_D": 5.0, "lambda_f": 8.0, "R": 0.5}, [{"theta": "true*0.8", "gains": {"Gamma": 5.0}}],
                  CompositeAdaptive),
}


def _config(kind):
    options, models, _ = KINDS[kind]
    data = {**BASE, "name": kind.replace("-", "_"), "controller": {"kind": kind, **options}}
    if models:
        data["models"] = models
    return data


def _toml(data) -> str:
    def value(x):
        if isinstance(x, str):
            return f'"{x}"'
        if isinstance(x, list):
            return "[" + ", ".join(value(v) for v in x) + "]"
        if isinstance(x, dict):
            return "{" + ", ".join(f"{k} = {value(v)}" for k, v in x.items()) + "}"
        return repr(x)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, (dict, list))]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += [f"[{k}]"] + [f"{a} = {value(b)}" for a, b in v.items()]
        elif k == "models":
            for mt in v:
                lines += ["[[models]]"] + [f"{a} = {value(b)}" for a, b in mt.items()]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_kind_runs_through_config_cli_figures_and_replay(kind, tmp_path, capsys):
    """A config selects the kind and its options; `mmac run` writes the result, figures and
    replay page; the reloaded result draws its figures and replays."""
    data = _config(kind)
    cfg = parse_config(data)
    assert isinstance(cfg.controller, KINDS[kind][2])
    path = tmp_path / f"{kind}.toml"
    path.write_text(_toml(data), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    name = data["name"]
    res = mmac.load_result(out / f"{name}.npz")
    assert res.complete and res.t.size == 301 and res.n_models == 0
    specs = {s.name for s in cfg.controller.signal_specs}
    assert set(res.signals) == specs
    if "V" in specs:
        assert np.all(np.isfinite(res.V)) and np.diff(res.V).max() <= 1e-10 * res.V[0]
    kinds = ("tracking", "joints", "torque") + (("signals",) if specs else ())  # θ̂, V, ... drawn by plots.signals
    assert sorted(p.name for p in out.glob("*.png")) == sorted(f"{name}_{k}.png" for k in kinds)
    figs = mmac.plots.run_figures(res, tmp_path / "figs", name)
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in figs.values())
    page = mmac.replay.save_html(res, tmp_path / f"{name}.html")
    assert page.stat().st_size > 1000 and (out / f"{name}.html").stat().st_size > 1000


def test_config_estimates_and_gains_reach_the_controller():
    """The one [[models]] table's estimates and gains, and the options, are the controller's."""
    cfg = parse_config(_config("computed-torque"))
    c, par = cfg.controller, cfg.par
    np.testing.assert_allclose(c.theta_D, 1.1 * par.theta_D)
    np.testing.assert_array_equal(c.Kp, np.diag([25.0, 36.0]))
    sl = parse_config(_config("slotine-li")).controller
    np.testing.assert_allclose(sl.initial_state(), 0.8 * par.theta)
    np.testing.assert_array_equal(sl.Gamma, 5.0 * np.eye(par.m))
    comp = parse_config(_config("composite")).controller
    assert comp.lambda_f == 8.0 and np.array_equal(comp.R, 0.5 * np.eye(2))


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(models=[{}, {}]), r"one set of estimates: expected at most one \[\[models\]\] table, got 2"),
    (lambda d: d["controller"].update(Kq=1.0), r"unknown key 'controller.Kq'"),
    (lambda d: d["controller"].update(Kp=-1.0), r"Kp: expected a symmetric positive definite matrix"),
    (lambda d: d["controller"].update(Kp="2*diag(D(q))"), r"controller.Kp: expected a number, a list"),
    (lambda d: d.update(bounds={"theta_D": {"lower": 0.0, "upper": 1.0}}), r"bounds.theta_D: kind 'computed-torque' does not use"),
])
def test_config_mistakes_are_named(change, message):
    data = _config("computed-torque")
    change(data)
    with pytest.raises(ConfigurationError, match=message):
        parse_config(data)


def test_adaptive_kinds_need_one_model_and_refuse_other_boxes():
    data = _config("slotine-li")
    del data["models"]
    with pytest.raises(ConfigurationError, match=r"models"):
        parse_config(data)
    data = _config("composite")
    data["bounds"] = {"theta_C": {"center": "true", "relative": 0.2}}
    with pytest.raises(ConfigurationError, match=r"bounds.theta_C: kind 'composite' does not use a box on theta_C \(only on theta\)"):
        parse_config(data)
    data = _config("composite")
    data["controller"]["lambda_f"] = 0.0
    with pytest.raises(ConfigurationError, match=r"controller.lambda_f: expected a number > 0"):
        parse_config(data)


def test_bad_gains_in_python_are_named(thesis_par):
    with pytest.raises(ConfigurationError, match=r"Gamma: expected a symmetric positive semidefinite"):
        SlotineLi(thesis_par, Gamma=-1.0)
    with pytest.raises(ConfigurationError, match=r"Gamma must be diagonal when θ is projected"):
        SlotineLi(thesis_par, Gamma=np.ones((5, 5)) + np.eye(5), theta_bounds=(0.5 * thesis_par.theta, 2 * thesis_par.theta))
    with pytest.raises(ConfigurationError, match=r"lambda_f"):
        CompositeAdaptive(thesis_par, lambda_f=-1.0)
    with pytest.raises(ConfigurationError, match=r"par must be a mmac Parametrization"):
        ComputedTorque(object())
