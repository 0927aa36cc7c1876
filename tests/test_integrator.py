"""How update() advances the controller's state over a period: Controller.integrator.

"ab2" (the default) is the two-step Adams–Bashforth rule from one evaluation a tick;
"rk4" is the classical RK4 under the torque held over the period. The property that
tells them apart is Lemma 4.1: every model's V_(i) is non-increasing whatever model is
applied, which the sampled loop keeps under "rk4" and may lose under "ab2" (docs/performance.md,
"The sampled loop's integrator").
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mmac
from mmac import thesis as th
from mmac.config import load_config

KINOVA = Path(__file__).parent / "data" / "kinova_sampled.toml"


def _max_rise(V):
    """The largest one-tick increase of each model's V_(i), relative to its start."""
    return np.diff(V, axis=0).max(axis=0) / V[0]


def test_rk4_keeps_every_model_lyapunov_non_increasing_where_ab2_does_not(capsys):
    """The Kinova with its last link adapted (physical ε = 1e-5), sampled at 1 kHz, 0.3 s.
    Under the two-step rule the models not applied diverge: model 1's D̂ nears singular,
    its predictor's rate reaches ~1e3 rad/s², and its V went 0.75 → 1e11 (model 2's
    0.066 → 1e7), which also stopped a run with q̇ noise of 1e-3 at 0.56 s. Under RK4 with
    the torque held, every V_(i) decreases at every tick (Lemma 4.1)."""
    cfg = load_config(KINOVA)
    assert cfg.controller.integrator == "ab2"
    ab2 = cfg.simulate()
    cfg.controller.integrator = "rk4"
    rk4 = cfg.simulate()
    assert rk4.sigma[0] == ab2.sigma[0] == 0 and len(ab2.switches) >= 1
    V_ab2, V_rk4 = ab2.signals["V"], rk4.signals["V"]
    assert V_ab2[-1, 0] > 1e6 * V_ab2[0, 0]  # measured 1.4e11 times (a model not applied from t = 0.1 s)
    assert np.all(_max_rise(V_rk4) < 1e-9), _max_rise(V_rk4)  # measured: every rise negative
    assert np.all(V_rk4[-1] < V_rk4[0])
    # mmac run says so after a sampled run in which a model's V grew (and not otherwise)
    from mmac.cli import _lyapunov_line

    _lyapunov_line(ab2, cfg.controller)
    said = capsys.readouterr().out
    assert "V of model 1 (3.22) grew" in said and 'integrator = "rk4" keeps it' in said
    _lyapunov_line(rk4, cfg.controller)
    assert capsys.readouterr().out == ""


def _kinova(tmp_path, *, mass, z, eps, t_final, integrator="rk4"):
    """tests/data/kinova_sampled.toml with another payload, margin ε, horizon and integrator."""
    import re

    text = KINOVA.read_text().replace("t_final = 0.3", f"t_final = {t_final}")
    text = re.sub(r"^physical = .*$", f"physical = {eps}", text, flags=re.MULTILINE)
    text = re.sub(r"^payload = \{mass = 0\.7.*$", f"payload = {{mass = {mass}, com = [0.0, 0.0, {z}], inertia = 0.0005}}",
                  text, flags=re.MULTILINE)
    text = text.replace('method = "sampled"', f'method = "sampled"\nintegrator = "{integrator}"')
    path = tmp_path / "kinova.toml"
    path.write_text(text)
    return load_config(path)


def test_rk4_splits_the_ticks_too_fast_for_one_step(tmp_path):
    """A plant where one RK4 step a tick is not enough either (a draw of
    benchmarks/sampled_integrator.py: payload 0.528 kg, ε = 1e-4): at t = 0.43 s model 1's
    D̂ neared singular, its stages' h·|λ| reached ~90, and its V went 0.43 → 5.9e12 until the
    run stopped at 0.82 s. Split where the stages show h·|λ| > 1.5 (up to 16 substeps),
    every V stays non-increasing; 89 of the 3000 ticks were split."""
    cfg = _kinova(tmp_path, mass=0.5285, z=-0.0545, eps=1e-4, t_final=1.0)
    cfg.controller.max_substeps = 1
    with pytest.raises(mmac.Diverged) as err:
        cfg.simulate()
    V = err.value.partial.signals["V"]
    assert err.value.partial.t[-1] < 0.9 and V[-1, 0] > 1e6 * V[0, 0]
    cfg.controller.max_substeps = 16
    res = cfg.simulate()
    V = res.signals["V"]
    assert np.all(V <= V[0] * (1 + 1e-9)), (V / V[0]).max(axis=0)
    assert 0 < res.info["split_ticks"] == cfg.controller.loop.split_ticks < 0.1 * len(res.t)


def test_rk4_splits_nothing_where_one_step_is_enough(thesis_robot):
    """The thesis's Case I with three models, 2 s at 1 ms: few ticks are split (the cost of
    "rk4" is its four evaluations, not its substeps)."""
    c = th.controller("I", "multiple", robot=thesis_robot)
    c.integrator = "rk4"
    res = mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=2.0, dt=1e-3, method="sampled")
    assert res.info["split_ticks"] < 0.01 * len(res.t)  # measured 12 of 2001


def test_max_substeps_is_checked(tmp_path):
    c = th.controller("I", "multiple")
    assert c.max_substeps == 16
    for bad, match in ((3, "power of two"), (0, "max_substeps"), (1.5, "max_substeps"), (2**11, "up to 1024")):
        with pytest.raises(mmac.ConfigurationError, match=match):
            c.max_substeps = bad
    assert _with_top(tmp_path, 'method = "sampled"\nintegrator = "rk4"\nmax_substeps = 4').controller.max_substeps == 4
    with pytest.raises(mmac.ConfigurationError, match=r'max_substeps: .*give integrator = "rk4"'):
        _with_top(tmp_path, 'method = "sampled"\nmax_substeps = 4')
    with pytest.raises(mmac.ConfigurationError, match=r"max_substeps: expected a power of two .* up to 1024"):
        _with_top(tmp_path, 'method = "sampled"\nintegrator = "rk4"\nmax_substeps = 1e300')


def _with_top(tmp_path, lines: str):
    """tests/data/kinova_sampled.toml loaded with its ``method = "sampled"`` line replaced by ``lines``."""
    path = tmp_path / "k.toml"
    path.write_text(KINOVA.read_text().replace('method = "sampled"', lines))
    return load_config(path)


def _one_model_without_box(robot, dt, model=3):
    """Model 3 of the thesis (estimates near θ*), no box: the state stays off every bound,
    so one tick is the held-torque ODE alone."""
    theta, theta_D, theta_C = th.MODELS[model]
    m = mmac.AdaptiveModel(theta, theta_D, theta_C, s_hat=th.S_HAT0, **th.GAINS)
    return mmac.AdaptiveController(th.parametrization(robot), [m], Lambda=th.LAMBDA, dt=dt,
                                   trajectory=th.trajectory("II"))


def _one_tick_error(robot, dt, integrator):
    """|x after one tick − the held-torque ODE solved to 1e-13 (DOP853)|: the controller's
    ẋ = f(t, q(t), q̇(t), x, u₀) from 0 to dt, u₀ the torque returned at t = 0 and held,
    (q, q̇) linear between the two measurements (which differ by O(dt))."""
    q0, dq0 = th.Q0, th.DQ0
    q1, dq1 = q0 + dt * dq0 + 5 * dt, dq0 - 10 * dt
    c = _one_model_without_box(robot, dt)
    c.integrator = integrator
    u0 = c.update(0.0, q0, dq0)
    x0 = c.loop.x.copy()
    ref = _one_model_without_box(robot, dt)

    def f(t, x):
        w = t / dt
        return ref.rhs(t, q0 + w * (q1 - q0), dq0 + w * (dq1 - dq0), x, u_applied=u0)[1]

    sol = solve_ivp(f, (0.0, dt), x0, method="DOP853", rtol=1e-13, atol=1e-15)
    c.update(dt, q1, dq1)
    assert c.loop.substeps == 1  # (one RK4 step: not split)
    return np.abs(c.loop.x - sol.y[:, -1]).max()


def test_rk4_tick_is_the_held_torque_ode_to_high_order(thesis_robot):
    """One rk4 tick solves the held-torque ODE with a local error of order ≥ 5 in dt (RK4's
    h⁵; measured 1.4e-6 at 2 ms, 1.9e-8 at 1 ms: a ratio of 72), checked against an
    independent integrator: the RK4 rule, its stages' held torque and interpolated
    measurements. The two-step rule's first step is Euler's (order 2 locally)."""
    e2, e1 = _one_tick_error(thesis_robot, 2e-3, "rk4"), _one_tick_error(thesis_robot, 1e-3, "rk4")
    assert e2 / e1 > 2**5 * 0.8, (e2, e1)
    assert e1 < 1e-7
    a2, a1 = _one_tick_error(thesis_robot, 2e-3, "ab2"), _one_tick_error(thesis_robot, 1e-3, "ab2")
    assert 2**2 * 0.8 < a2 / a1 < 2**3 and a1 > 1e3 * e1, (a2, a1)


def test_integrator_setting_is_checked(thesis_robot):
    c = th.controller("I", "multiple", robot=thesis_robot)
    assert c.integrator == "ab2" and c.takes_held_torque()
    with pytest.raises(mmac.ConfigurationError, match=r"integrator: expected one of 'rk4', 'ab2', got 'rk5'"):
        c.integrator = "rk5"
    c.integrator = "rk4"
    assert c.integrator == "rk4"

    class NoHeldTorque(mmac.Controller):
        def evaluate(self, t, q, dq, x, *, clip=False, out=None):
            return np.zeros(self.nv), np.zeros(0)

    law = NoHeldTorque(2, dt=1e-3)
    assert not law.takes_held_torque() and law.integrator == "ab2"
    with pytest.raises(mmac.ConfigurationError, match=r"integrator 'rk4': NoHeldTorque.evaluate\(\) takes no u_applied"):
        law.integrator = "rk4"


def test_config_integrator_key(tmp_path):
    assert _with_top(tmp_path, 'method = "sampled"\nintegrator = "rk4"').controller.integrator == "rk4"
    with pytest.raises(mmac.ConfigurationError, match=r"integrator: .*method = 'rk4' integrates it with the plant"):
        _with_top(tmp_path, 'method = "rk4"\nintegrator = "rk4"')
    with pytest.raises(mmac.ConfigurationError, match=r"integrator: unknown value 'euler'"):
        _with_top(tmp_path, 'method = "sampled"\nintegrator = "euler"')


def test_diverged_in_the_sampled_loop_names_the_integrator(thesis_robot):
    """A run that fails in the sampled loop under the two-step rule, with models not applied,
    says which integrator keeps them stable."""
    c = th.controller("I", "multiple", robot=thesis_robot)
    c.update(0.0, th.Q0, th.DQ0)
    assert 'integrator = "rk4"' in c.failure_hint(c.loop.x)
    c.integrator = "rk4"
    assert "integrator" not in c.failure_hint(c.loop.x)


def test_missed_ticks_and_resume_under_rk4(thesis_robot):
    """rk4 over an elapsed 3 dt (missed ticks advanced) stays in the box, and a loop resumed
    after a continuous-time simulation interpolates from the simulation's last state."""
    c = th.controller("I", "multiple", robot=thesis_robot)
    c.integrator = "rk4"
    c.missed_ticks = "advance"
    c.update(0.0, th.Q0, th.DQ0)
    c.update(1e-3, th.Q0, th.DQ0)
    c.update(4e-3, th.Q0, th.DQ0)
    lo, hi = c.state_bounds()
    assert c.loop.tick == 4 and np.all(c.loop.x >= lo) and np.all(c.loop.x <= hi)
    res = mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=0.05, dt=1e-3)
    np.testing.assert_array_equal(c.loop.q, res.q[-1])
    u = c.update(0.051, res.q[-1], res.dq[-1])
    assert np.all(np.isfinite(u)) and c.loop.tick == 51


def test_second_level_takes_rk4(thesis_robot):
    """Second-level adaptation's models are an AdaptiveController's: they take the held torque."""
    from mmac.control.second_level import SecondLevelController

    c = SecondLevelController(th.controller("I", "multiple", robot=thesis_robot))
    c.integrator = "rk4"
    for k in range(5):
        u = c.update(k * 1e-3, th.Q0, th.DQ0)
    assert np.all(np.isfinite(u)) and c.loop.tick == 4


@pytest.mark.filterwarnings("ignore:.*outside its projection box")
def test_every_kind_takes_rk4_and_its_stages_see_the_held_torque():
    """Every controller kind mmac ships runs the sampled loop under "rk4" (its evaluate()
    takes u_applied). The kinds whose state sees the torque (Ciliz–Narendra's and the
    composite law's filters τ_f) are driven by the held one at the stages: checked by
    their derivative under a torque given. The composite law on the thesis example stops
    at 0.12 s under "ab2" (an implausible plant acceleration) and completes 0.5 s under "rk4"."""
    import tomllib

    from mmac.compare import _variant, available_controllers
    from mmac.config import parse_config

    root = Path(__file__).parents[1] / "examples"
    data = tomllib.loads((root / "thesis_2link.toml").read_text())
    data["method"] = "sampled"
    ran = {}
    for name in available_controllers(data):
        runs = {}
        for integrator in ("ab2", "rk4"):
            d = _variant(data, name)
            d["integrator"] = integrator
            try:
                cfg = parse_config(d, base_dir=root, source=f"[{name}]", t_final=0.5)
            except mmac.ConfigurationError:  # (computed torque refuses the thesis's model 1, under either)
                continue
            c = cfg.controller
            assert c.integrator == integrator and c.takes_held_torque(), name
            try:
                runs[integrator] = cfg.simulate()
            except mmac.Diverged as exc:
                runs[integrator] = exc.partial
            if integrator == "rk4" and c.state_size and hasattr(c, "lambda_f"):  # composite: τ̇_f = λ_f (u − τ_f)
                x = c.initial_state()
                w = np.array([3.0, -2.0])
                u, dx = c.evaluate(0.0, th.Q0, th.DQ0, x, u_applied=w)
                np.testing.assert_array_equal(u, w)
                np.testing.assert_allclose(dx[-2:], c.lambda_f * (w - x[-2:]), rtol=1e-14)
        ran[name] = runs
    assert {"single", "multiple", "slotine-li", "composite", "ciliz-narendra", "second-level"} <= set(ran)
    assert ran["composite"]["ab2"].t[-1] < 0.2 and ran["composite"]["rk4"].t[-1] == pytest.approx(0.5)
    from mmac.control.ciliz_narendra import CilizNarendraController

    cn = parse_config(_variant(data, "ciliz-narendra"), base_dir=root, source="[cn]").controller
    assert isinstance(cn, CilizNarendraController)
    x = cn.initial_state()
    w = np.array([3.0, -2.0])
    u, dx = cn.evaluate(0.0, th.Q0, th.DQ0, x, u_applied=w)
    np.testing.assert_array_equal(u, w)
    np.testing.assert_allclose(dx[:2], cn.alpha * (w - x[:2]), rtol=1e-14)  # (2.37): τ̇_f = α (u − τ_f)
