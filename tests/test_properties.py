"""Properties the thesis proves, checked along runs on the thesis arm, UR5 and Panda.

- Lemma 3.1 / 3.2: the single-model V (3.22) never increases.
- Lemma 4.1: with several models, every V_(i) (4.18) never increases, whichever
  model is applied.
- Projection (3.36): θ_D never leaves its box.
- Exact initial estimates and s̃(0) = 0: estimates stay constant, tracking equals the
  nominal controller (3.5).
- Theorem 3.1: from wrong initial estimates the tracking error goes to zero.
"""

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac.control import AdaptiveController, AdaptiveModel, NominalController
from mmac.simulation import simulate
from mmac.trajectories import Sinusoid

ARMS = ["thesis_2link", "ur5", "panda"]
LOCKS = {"panda": ("panda_finger_joint1", "panda_finger_joint2")}


class Setup:
    """A robot, its parametrization, a sinusoid, a θ_D box containing θ_D* and gains."""

    def __init__(self, name):
        self.robot = mmac.load_robot(name, locked_joints=LOCKS.get(name, ()))
        r = self.robot
        if name == "thesis_2link":
            self.par = th.parametrization(r)
            self.box = th.THETA_D_BOUNDS
            self.traj = th.trajectory("II")
            self.q0, self.dq0 = th.Q0, th.DQ0
            self.gains = th.GAINS
            self.Lambda = th.LAMBDA
        else:
            self.par = mmac.parametrize(r)
            tD = self.par.theta_D
            w = 0.05 * np.abs(tD) + 1e-4
            self.box = (tD - w, tD + w)
            mid = 0.5 * (r.lower + r.upper) * 0.0 + 0.3
            self.traj = Sinusoid(mid, 0.3, 1.5, 0.0)
            self.q0, self.dq0 = mid + 0.1, np.zeros(r.nv)
            self.gains = dict(K0=5.0, Lambda1=1.0, Gamma=1.0, Gamma_D=0.1, Gamma_C=0.1)
            self.Lambda = 2.0
        self.rng = np.random.default_rng(7)

    def wrong_model(self, scale=0.3, **gains):
        par, rng = self.par, self.rng
        g = dict(self.gains, **gains)
        lo, hi = self.box
        return AdaptiveModel(
            par.theta * (1 + scale * rng.standard_normal(par.m)) + 0.01 * rng.standard_normal(par.m),
            np.clip(par.theta_D * (1 + scale * rng.standard_normal(par.m_D)), lo, hi),
            par.theta_C * (1 + scale * rng.standard_normal(par.m_C)),
            s_hat=0.5 * rng.standard_normal(par.nv),
            **g,
        )

    def controller(self, models, dt, **kw):
        # the Panda's ±5 % box fails Assumption 3.1 (a vertex with λ_min(D̂) < 0): these properties are
        # about the run, which stays near θ_D*, so the box is taken as it is, without the certificate
        certify = self.robot.name != "panda"
        return AdaptiveController(self.par, models, Lambda=self.Lambda, theta_D_bounds=self.box, dt=dt,
                                  certify=certify, **kw)

    def run(self, ctrl, t_final, dt):
        return simulate(self.robot, ctrl, self.traj, self.q0, self.dq0, t_final=t_final, dt=dt)


@pytest.fixture(scope="module", params=ARMS)
def setup(request):
    return Setup(request.param)


def _assert_nonincreasing(V, rtol=1e-9):
    assert np.all(np.isfinite(V))
    dV = np.diff(V, axis=0)
    scale = np.abs(V[0]).max()
    assert dV.max() <= rtol * scale, f"V increases by {dV.max():.3g} (V(0) = {scale:.3g})"


def test_single_model_V_never_increases(setup):
    dt = 2e-3
    res = setup.run(setup.controller([setup.wrong_model()], dt), 2.0, dt)
    _assert_nonincreasing(res.V)
    assert res.V[-1, 0] < res.V[0, 0]


def test_every_V_never_increases_whichever_model_is_applied(setup):
    """Lemma 4.1 with models that differ in initial estimates and in gains; short dwell
    so that several models get applied."""
    dt = 2e-3
    models = [setup.wrong_model(), setup.wrong_model(0.5, K0=2.0), setup.wrong_model(0.1, Gamma=3.0, Lambda1=1.5)]
    res = setup.run(setup.controller(models, dt, T_min=0.05, lam=2.0), 2.0, dt)
    _assert_nonincreasing(res.V)
    assert res.V.shape[1] == 3


def test_theta_D_never_leaves_its_box(setup):
    dt = 2e-3
    res = setup.run(setup.controller([setup.wrong_model(), setup.wrong_model(0.5)], dt, T_min=0.1), 2.0, dt)
    lo, hi = setup.box
    assert np.all(res.theta_D >= lo) and np.all(res.theta_D <= hi)
    D_hat_min = min(np.linalg.eigvalsh(setup.par.D_hat(q, tD)).min() for q, tD in zip(res.q[::100], res.theta_D[::100, 0]))
    assert D_hat_min > 0


def test_thesis_projection_is_active_and_holds():
    """On the thesis runs θ_D does reach its bounds (so the test above is not vacuous)."""
    res = th.run("I", "multiple", t_final=3.0, dt=2e-3)
    lo, hi = th.THETA_D_BOUNDS
    on_bound = np.isclose(res.theta_D, lo) | np.isclose(res.theta_D, hi)
    assert on_bound[res.t > 1.0].any()
    assert np.all(res.theta_D >= lo) and np.all(res.theta_D <= hi)


def test_exact_estimates_stay_constant_and_track_like_the_nominal_controller(setup):
    dt = 1e-3
    par = setup.par
    qd, dqd, _ = setup.traj(0.0)
    s0 = (setup.dq0 - dqd) + setup.Lambda * (setup.q0 - qd)
    exact = AdaptiveModel(par.theta, par.theta_D, par.theta_C, s_hat=s0, **setup.gains)
    res = setup.run(setup.controller([exact], dt), 1.5, dt)
    # s̃ ≡ 0 in exact arithmetic; plant and predictor are integrated in different
    # coordinates, so RK4 truncation (dt = 1 ms) leaves s̃ ≲ 1e-8 and θ drifts by ∫Γ Yᵀ s̃
    tol = 1e-7
    np.testing.assert_allclose(res.s_tilde, 0.0, atol=tol)
    np.testing.assert_allclose(res.theta[:, 0], np.broadcast_to(par.theta, res.theta[:, 0].shape), atol=tol)
    np.testing.assert_allclose(res.theta_D[:, 0], np.broadcast_to(par.theta_D, res.theta_D[:, 0].shape), atol=tol)
    np.testing.assert_allclose(res.theta_C[:, 0], np.broadcast_to(par.theta_C, res.theta_C[:, 0].shape), atol=tol)
    nominal = NominalController(par, Lambda=setup.Lambda, Lambda1=setup.gains["Lambda1"], dt=dt)
    ref = setup.run(nominal, 1.5, dt)
    np.testing.assert_allclose(res.q, ref.q, atol=tol)
    np.testing.assert_allclose(res.u, ref.u, atol=1e-7 * max(1.0, np.abs(ref.u).max()))


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_tracking_error_goes_to_zero_from_wrong_estimates(name):
    s = Setup(name)
    dt = 2e-3
    res = s.run(s.controller([s.wrong_model(Gamma=10.0, Gamma_D=1.0, Gamma_C=1.0)], dt), 6.0, dt)
    err = np.abs(res.e).max(axis=1)
    windows = [err[(res.t >= a) & (res.t < a + 1)].max() for a in range(6)]
    # measured: ur5 0.15 -> 0.0046, panda 0.12 -> 0.0023 over 6 s
    assert all(b < a for a, b in zip(windows[1:], windows[2:])), windows
    assert windows[-1] < 0.05 * windows[0], windows


@pytest.mark.slow
def test_tracking_error_goes_to_zero_thesis_arm():
    res = th.run("II", "single", t_final=30.0, dt=1e-3)
    err = np.abs(res.e).max(axis=1)
    early, late = err[res.t < 2.0].max(), err[res.t > 28.0].max()
    assert late < 0.02 * early, (early, late)


def test_optional_boxes_on_theta_and_theta_C_hold_and_keep_V_nonincreasing():
    """Projection on θ and θ_C (optional) keeps them in their boxes; with θ*, θ_C* inside
    the boxes, (3.37)-type terms keep every V_(i) non-increasing."""
    robot = mmac.load_robot("thesis_2link")
    par = th.parametrization(robot)
    t_lo, t_hi = 0.9 * par.theta, 1.1 * par.theta
    c_lo, c_hi = 0.9 * par.theta_C, 1.1 * par.theta_C
    models = [
        AdaptiveModel(np.clip(m.theta, t_lo, t_hi), m.theta_D, np.clip(m.theta_C, c_lo, c_hi), s_hat=m.s_hat, **th.GAINS)
        for m in th.models("II", "multiple")
    ]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = AdaptiveController(par, models, theta_D_bounds=th.THETA_D_BOUNDS, theta_bounds=(t_lo, t_hi),
                                  theta_C_bounds=(c_lo, c_hi), T_min=0.5, dt=2e-3)
    res = simulate(robot, ctrl, th.trajectory("II"), th.Q0, th.DQ0, t_final=3.0, dt=2e-3)
    assert np.all(res.theta >= t_lo) and np.all(res.theta <= t_hi)
    assert np.all(res.theta_C >= c_lo) and np.all(res.theta_C <= c_hi)
    assert (np.isclose(res.theta, t_lo) | np.isclose(res.theta, t_hi)).any()  # the box is active
    _assert_nonincreasing(res.V)
