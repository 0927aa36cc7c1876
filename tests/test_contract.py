"""The contract of mmac.Controller, checked on every controller class mmac ships (and on
a user-written one): state shapes, the signals a run records, a save and reload that
compares equal, and a deep copy that continues exactly as the original, independently."""

from __future__ import annotations

import copy
import dataclasses
import warnings

import numpy as np
import pytest

import mmac
import mmac.physical
import mmac.thesis as th


class PDGravity(mmac.Controller):
    """A user-written law without state (as in the README)."""

    def __init__(self, robot, *, dt=1e-3):
        super().__init__(robot.nv, dt=dt)
        self.robot = robot

    def control(self, t, q, dq, x):
        qd, dqd, _ = self.desired(t)
        return self.robot.gravity(q) - 100.0 * (q - qd) - 20.0 * (dq - dqd)


class FilteredPD(mmac.Controller):
    """A user-written law with a state and a recorded signal: PD on a first-order filtered
    error z, ż = (e − z) / τ, clipped to a box."""

    def __init__(self, robot, *, dt=1e-3):
        super().__init__(robot.nv, dt=dt)
        self.robot = robot

    def initial_state(self):
        return np.zeros(self.nv)

    def state_bounds(self):
        return np.full(self.nv, -0.5), np.full(self.nv, 0.5)

    def control(self, t, q, dq, x):
        qd, dqd, _ = self.desired(t)
        return self.robot.gravity(q) - 80.0 * (q - qd) - 40.0 * x - 20.0 * (dq - dqd)

    def derivative(self, t, q, dq, x, u):
        return (q - self.desired(t)[0] - x) / 0.05

    @property
    def signal_specs(self):
        return (mmac.Signal("z", (self.nv,), "$z$", unit="rad"),)

    def signal_values(self, t, q, dq, X, records, plant):
        return {"z": X.copy()}


def _adaptive(robot, scheme, rule=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if rule is None:
            return th.controller("II", scheme, robot=robot)
        return mmac.AdaptiveController(th.parametrization(robot), th.models("II", scheme), Lambda=th.LAMBDA,
                                       theta_D_bounds=th.THETA_D_BOUNDS, rule=rule, trajectory=th.trajectory("II"))


def _nominal(robot):
    return mmac.NominalController(th.parametrization(robot), Lambda=1.0, Lambda1=0.8, trajectory=th.trajectory("II"))


def _baseline(robot, cls, **kw):
    return cls(th.parametrization(robot), trajectory=th.trajectory("II"), **kw)
def _ciliz_narendra(robot):
    par = th.parametrization(robot)
    lo, hi = th.THETA_D_BOUNDS
    models = [mmac.AdaptiveModel(par.theta * f, par.theta_D, par.theta_C) for f in (0.7, 1.05)]
    return mmac.CilizNarendraController(par, models, Kp=25.0, Kv=10.0, theta_bounds=(np.r_[lo, 0, 0], np.r_[hi, 100, 100]),
                                        T_min=0.5, trajectory=th.trajectory("II"))


def _adaptive_friction(robot):
    """The thesis's Case II models adapting joint friction too (docs/friction.md)."""
    par = th.parametrization(robot).with_friction("both", eps=0.05)
    models = [dataclasses.replace(mo, theta=np.r_[mo.theta, 0.1, 0.1, 0.1, 0.1]) for mo in th.models("II", "multiple")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mmac.AdaptiveController(par, models, Lambda=th.LAMBDA, theta_D_bounds=th.THETA_D_BOUNDS, T_min=0.5,
                                       trajectory=th.trajectory("II"))


def _second_level(robot):
    return mmac.SecondLevelController(_adaptive(robot, "multiple", mmac.Switching(0.5)), gamma=5.0, forgetting=1.0)


FACTORIES = {
    "nominal": _nominal,
    "computed-torque": lambda r: _baseline(r, mmac.control.ComputedTorque, theta_D=0.9 * th.parametrization(r).theta_D),
    "pd-gravity": lambda r: _baseline(r, mmac.control.PDPlusGravity),
    "slotine-li": lambda r: _baseline(r, mmac.control.SlotineLi, theta=0.8 * th.parametrization(r).theta, Gamma=2.0, K_D=5.0,
                                      theta_bounds=(0.5 * th.parametrization(r).theta, 1.5 * th.parametrization(r).theta)),
    "slotine-li-physical": lambda r: mmac.control.SlotineLi(th.parametrization(r, D="links"), Gamma=2.0, K_D=5.0,
                                                            theta=0.8 * th.parametrization(r, D="links").theta_D,
                                                            physical=True, trajectory=th.trajectory("II")),
    "composite": lambda r: _baseline(r, mmac.control.CompositeAdaptive, theta=0.8 * th.parametrization(r).theta, Gamma=2.0,
                                     K_D=5.0, R=0.5),
    "ciliz-narendra": _ciliz_narendra,
    "second-level": _second_level,
    "adaptive-single": lambda r: _adaptive(r, "single"),
    "adaptive-multiple": lambda r: _adaptive(r, "multiple"),
    "adaptive-softmin": lambda r: _adaptive(r, "multiple", mmac.SoftMin(0.2)),
    "adaptive-physical": lambda r: mmac.physical.thesis_controller("II", "multiple", robot=r),
    "adaptive-friction": lambda r: _adaptive_friction(r),
    "slotine-li-friction": lambda r: mmac.control.SlotineLi(th.parametrization(r).with_friction("both", eps=0.05), Gamma=2.0,
                                                            K_D=5.0, trajectory=th.trajectory("II")),
    "composite-friction": lambda r: mmac.control.CompositeAdaptive(th.parametrization(r).with_friction("both", eps=0.05),
                                                                   Gamma=2.0, K_D=5.0, R=0.5, trajectory=th.trajectory("II")),
    "user-pd": PDGravity,
    "user-filtered-pd": FilteredPD,
}


@pytest.fixture(params=sorted(FACTORIES))
def make(request, thesis_robot):
    return lambda: FACTORIES[request.param](thesis_robot)


def test_state_shapes_and_evaluation(make):
    c = make()
    c.reset(trajectory=c.trajectory or th.trajectory("II"))
    x = c.initial_state()
    assert isinstance(c, mmac.Controller) and x.shape == (c.state_size,)
    box = c.state_bounds()
    if box is not None:
        lo, hi = box
        assert lo.shape == hi.shape == x.shape and np.all(lo <= x) and np.all(x <= hi)
    u, dx = c.evaluate(0.1, th.Q0.copy(), th.DQ0.copy(), x.copy())
    assert u.shape == (c.nv,) and dx.shape == x.shape and np.all(np.isfinite(u)) and np.all(np.isfinite(dx))
    label, A = c.inverted_matrices()
    assert A.ndim == 3 and A.shape[1:] == (c.nv, c.nv)


def test_driven_by_its_own_torque_is_driven_by_none(make):
    """Every law that takes ``u_applied`` (what ``integrator = "rk4"``'s held-torque stages
    need): given its own torque, evaluate() returns that torque and the same derivative as
    without it; given another, it returns the other. Then the sampled loop runs under
    either integrator."""
    c = make()
    c.reset(trajectory=c.trajectory or th.trajectory("II"))
    x = c.initial_state()
    q, dq = th.Q0 + 0.1, th.DQ0 - 0.2
    u, dx = (a.copy() for a in c.evaluate(0.1, q, dq, x.copy()))
    if not c.takes_held_torque():  # (a user's law may not: it runs under "ab2")
        with pytest.raises(mmac.ConfigurationError, match="takes no u_applied"):
            c.integrator = "rk4"
        return
    u2, dx2 = c.evaluate(0.1, q, dq, x.copy(), u_applied=u.copy())
    np.testing.assert_array_equal(u2, u)
    np.testing.assert_allclose(dx2, dx, rtol=1e-12, atol=1e-12)
    w = u + 1.0
    u3, _ = c.evaluate(0.1, q, dq, x.copy(), u_applied=w)
    np.testing.assert_array_equal(u3, w)
    c.integrator = "rk4"
    for k in range(4):
        assert np.all(np.isfinite(c.update(k * c.dt, q, dq)))


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_signals_recorded_and_saved_equal(make, method, thesis_robot, tmp_path):
    c = make()
    traj = c.trajectory or th.trajectory("II")
    res = mmac.simulate(thesis_robot, c, traj, th.Q0, th.DQ0, t_final=0.6, dt=1e-3, method=method)
    T = res.t.size
    assert T == 601 and res.complete
    specs = {s.name: s for s in c.signal_specs}
    assert set(res.signals) == set(specs)
    for name, spec in specs.items():
        assert res.signals[name].shape == (T, *spec.shape), name
        assert getattr(res, name) is res.signals[name]
    assert res.sigma.shape == (T,) and res.n_models == c.N
    if c.N == 0:
        assert np.all(res.sigma == -1)
    res.save(tmp_path / "run")
    back = mmac.load_result(tmp_path / "run")
    for name in ("t", "q", "dq", "e", "u", "sigma"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert set(back.signals) == set(res.signals)
    for name in res.signals:
        np.testing.assert_array_equal(back.signals[name], res.signals[name])
    assert back.specs == res.specs and back.switches == res.switches and back.n_models == res.n_models


def _drive(c, plant, ticks, q, dq, k0=0):
    """update() at ticks k0 … k0 + ticks − 1 with the plant moved on by RK4 (torque held)."""
    taus = []
    for k in range(k0, k0 + ticks):
        tau = c.update(k * c.dt, q, dq)
        taus.append(tau)
        q, dq = _plant_step(plant, q, dq, tau, c.dt)
    return np.array(taus), q, dq


def _plant_step(plant, q, dq, tau, h):
    import pinocchio as pin

    def f(y):
        return np.concatenate((y[plant.nv :], pin.aba(plant.model, plant.data, y[: plant.nv], y[plant.nv :], tau)))

    y = np.concatenate((q, dq))
    k1 = f(y)
    k2 = f(y + h / 2 * k1)
    k3 = f(y + h / 2 * k2)
    k4 = f(y + h * k3)
    y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[: plant.nv], y[plant.nv :]


def test_deep_copy_continues_identically_and_independently(make, thesis_robot):
    c = make()
    c.reset(trajectory=c.trajectory or th.trajectory("II"))
    _, q, dq = _drive(c, thesis_robot, 600, th.Q0.copy(), th.DQ0.copy())  # past the first switch at T_min
    twin = copy.deepcopy(c)
    x_before = c.loop.x.copy()
    a, _, _ = _drive(twin, thesis_robot, 200, q, dq, k0=600)
    np.testing.assert_array_equal(c.loop.x, x_before)  # the copy's run leaves the original as it was
    b, _, _ = _drive(c, thesis_robot, 200, q, dq, k0=600)
    np.testing.assert_array_equal(a, b)
    assert c.log == twin.log and c.active_model == twin.active_model


def test_identical_models_equal_the_single_model_run(thesis_robot):
    """N identical models are the single-model scheme (they never switch: J ties), and
    mixed by SoftMin they are too, to round-off."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        par = th.parametrization(thesis_robot)
        one = th.models("II", "single")
        kw = dict(Lambda=th.LAMBDA, theta_D_bounds=th.THETA_D_BOUNDS, trajectory=th.trajectory("II"))
        single = mmac.AdaptiveController(par, one, lam=0.5, T_min=0.5, **kw)
        three = mmac.AdaptiveController(par, one * 3, lam=0.5, T_min=0.5, **kw)
        mixed = mmac.AdaptiveController(par, one * 3, lam=0.5, rule=mmac.SoftMin(0.1), **kw)
    runs = [mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=1.0, dt=1e-3) for c in (single, three, mixed)]
    np.testing.assert_array_equal(runs[1].q, runs[0].q)
    np.testing.assert_array_equal(runs[1].theta[:, 2], runs[0].theta[:, 0])
    assert runs[1].switches == []
    np.testing.assert_allclose(runs[2].q, runs[0].q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(runs[2].u, runs[0].u, rtol=0, atol=1e-9)


def test_a_mixing_rule_applies_the_weighted_candidates(thesis_robot):
    """The compiled step applies Σ w_i u_(i) (mmac.control.step.apply): with SoftMin's
    weights, the applied torque is the weighted sum of the one-model torques."""
    c = _adaptive(thesis_robot, "multiple", mmac.SoftMin(0.5))
    c.reset()
    x = c.initial_state()
    x[c._J] = [0.3, 0.1, 0.2]
    c.decide(1, 1e-3, x)
    w = c.rule.weights.copy()
    assert np.isclose(w.sum(), 1.0) and c.active_model == 1 and np.all(w > 0)
    q, dq = th.Q0.copy(), th.DQ0.copy()
    u = c.evaluate(0.1, q, dq, x.copy())[0]
    each = np.array([c.rhs(0.1, q, dq, x.copy(), i)[0] for i in range(3)])
    np.testing.assert_allclose(u, w @ each, rtol=1e-12, atol=1e-12)


def test_recorded_signals_are_drawn_and_their_figure_is_announced(thesis_robot, tmp_path):
    """A law's own signals get the "signals" figure of run_figures (each panel drawn as its
    spec says), and the overwrite check of `mmac run` knows that file before the run."""
    import mmac.artifacts
    import mmac.plots

    c = FilteredPD(thesis_robot)
    res = mmac.simulate(thesis_robot, c, th.trajectory("II"), th.Q0, th.DQ0, t_final=0.3, dt=1e-3)
    figs = mmac.plots.run_figures(res, tmp_path, "f")
    assert set(figs) == {"tracking", "joints", "torque", "signals"} and figs["signals"].stat().st_size > 1000
    fig = mmac.plots.signals(res)
    (ax,) = fig.axes[:1]
    assert ax.get_ylabel() == "z (rad)" and len(ax.get_lines()) == thesis_robot.nv
    paths = mmac.artifacts.run_paths(tmp_path, "f", 0, signal_names=[s.name for s in c.signal_specs])
    assert figs["signals"] in paths
    thesis = mmac.simulate(thesis_robot, _adaptive(thesis_robot, "multiple"), th.trajectory("II"), th.Q0, th.DQ0,
                           t_final=0.1, dt=1e-3)
    assert "signals" not in mmac.plots.run_figure_paths(tmp_path, "m", 3, tuple(thesis.signals))  # s_hat, s_tilde, V: internals
    fig = mmac.plots.signals(thesis, ["J", "V"])
    assert fig.axes[0].get_yscale() == "log"


class _Leaky(mmac.Controller):
    """A declared state of two: x1 decays, x2 runs down at rate 1 into its lower bound 0 (no event)."""

    def __init__(self, dt=1e-3):
        super().__init__(1, dt=dt)
        self.declare_state(np.array([1.0, 0.5]), np.array([-np.inf, 0.0]), np.array([np.inf, 2.0]),
                           event_lower=np.array([-np.inf, -np.inf]))

    def control(self, t, q, dq, x):
        return -x[:1]

    def derivative(self, t, q, dq, x, u):
        return np.array([-x[0], -1.0])


def test_a_declared_state_gives_the_defaults_and_the_loops_keep_its_box():
    ctrl = _Leaky()
    x0 = ctrl.initial_state()
    assert ctrl.state_size == 2 and np.array_equal(x0, [1.0, 0.5])
    x0[0] = 7.0  # a new array each time: the declared x(0) is not changed through it
    assert ctrl.initial_state()[0] == 1.0
    lo, hi = ctrl.state_bounds()
    assert np.array_equal(lo, [-np.inf, 0.0]) and np.array_equal(hi, [np.inf, 2.0])
    ev_lo, ev_hi = ctrl.event_bounds()
    assert np.array_equal(ev_lo, [-np.inf, -np.inf]) and ev_hi is hi
    assert mmac.Controller(1, dt=1e-3).state_size == 0 and mmac.Controller(1, dt=1e-3).state_bounds() is None
    ctrl.reset(trajectory=mmac.SetPoint(np.zeros(1)))
    for k in range(1000):  # x2 runs down at rate 1 and stops at its lower bound 0
        ctrl.update(k * 1e-3, np.zeros(1), np.zeros(1))
    assert ctrl.loop.x[1] == 0.0 and 0.3 < ctrl.loop.x[0] < 0.4


def test_a_kind_from_another_package_reaches_the_configs(tmp_path, monkeypatch):
    """A law outside mmac reached simulate() but not mmac run, compare or sweep, which know
    only the registry's kinds (a new user's report): an installed package's entry point in
    the group "mmac.controllers" registers its kind, loaded at the first lookup; a plugin that
    fails to load is left out with a warning naming it."""
    import sys
    import tomllib
    from pathlib import Path

    from mmac.config import parse_config
    from mmac.control import registry

    (tmp_path / "mmac_test_plugin.py").write_text(
        "from mmac.control import PDPlusGravity, registry\n"
        "def setup():\n"
        "    registry.register('test-pd', lambda spec: PDPlusGravity(spec.par, Kp=50.0, Kd=10.0, dt=spec.dt,\n"
        "                      trajectory=spec.trajectory), needs_models=False, summary='a test plugin')\n"
        "def broken():\n"
        "    raise RuntimeError('no licence server')\n")
    info = tmp_path / "mmac_test_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mmac-test-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[mmac.controllers]\ntest-pd = mmac_test_plugin:setup\n"
                                           "broken = mmac_test_plugin:broken\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_plugins", {"loaded": False})
    monkeypatch.setattr(registry, "KINDS", dict(registry.KINDS))
    examples = Path(__file__).resolve().parent.parent / "examples"
    data = tomllib.loads((examples / "thesis_2link.toml").read_text())
    del data["models"], data["bounds"]
    data["controller"] = {"kind": "test-pd"}
    with pytest.warns(UserWarning, match=r"controller plugin 'broken' \(mmac_test_plugin:broken\) was not loaded: "
                                         "RuntimeError: no licence server"):
        cfg = parse_config(data, base_dir=examples, source="<t>", t_final=0.01)
    assert type(cfg.controller).__name__ == "PDPlusGravity" and cfg.controller.Kp[0, 0] == 50.0
    assert cfg.simulate().complete
    assert "broken" not in registry.kinds() and "mmac_test_plugin" in sys.modules
