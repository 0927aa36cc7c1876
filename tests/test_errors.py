"""Issue 6 (reliability): the error hierarchy, one named-error test per configuration
check, atomic result files, and bit-identical reruns.

Each configuration test asserts the error type and that the message names the
parameter (with the model number where there are several) and the expected and
actual value or shape. The URDF cases are in ``test_bad_urdf.py``.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

import mmac
from mmac import AdaptiveController, AdaptiveModel, NominalController, thesis
from mmac.errors import RobotDescriptionError
from mmac.results import CORE, LEGACY_SIGNALS

ARRAYS = CORE + LEGACY_SIGNALS  # the arrays of a thesis-scheme result


# ====================================================================== the hierarchy
def test_hierarchy():
    """A base class, and subclasses for a bad robot description, a bad configuration and a
    diverged run; array errors are configuration errors."""
    assert RobotDescriptionError is mmac.URDFError
    for cls in (mmac.URDFError, mmac.UnknownRobotError, mmac.ParametrizationError, mmac.ConfigurationError,
                mmac.ShapeError, mmac.SimulationError, mmac.Diverged):
        assert issubclass(cls, mmac.MmacError)
    assert issubclass(mmac.ShapeError, mmac.ConfigurationError)
    assert issubclass(mmac.ConfigurationError, ValueError)  # as numpy's own argument errors
    assert issubclass(mmac.Diverged, mmac.SimulationError)
    assert issubclass(mmac.UnknownRobotError, KeyError)
    err = mmac.Diverged("q blew up", t=1.5, signal="q", model=None)
    assert (err.t, err.signal, err.model, err.partial) == (1.5, "q", None, None)


# ====================================================================== configuration checks
@pytest.fixture(scope="module")
def par():
    return thesis.parametrization(mmac.load_robot("thesis_2link"))


def model(par, **kw):
    base = {"theta": par.theta, "theta_D": par.theta_D, "theta_C": par.theta_C}
    return AdaptiveModel(**{**base, **kw})


def controller(par, models=None, **kw):
    kw.setdefault("trajectory", thesis.trajectory("I"))
    return AdaptiveController(par, [model(par)] if models is None else models, **kw)


def expect(error, words, build):
    with pytest.raises(error) as info:
        build()
    msg = str(info.value)
    for word in words:
        assert word in msg, msg
    return info.value


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("theta", [0.3, 0.01], ("model 2 theta", "(5,)", "(2,)")),
        ("theta_D", np.ones(4), ("model 2 theta_D", "(3,)", "(4,)")),
        ("theta_C", [], ("model 2 theta_C", "(1,)", "(0,)")),
        ("s_hat", [1.0, 1.0, 1.0], ("model 2 s_hat", "(2,)", "(3,)")),
        ("theta", [0.3, 0.01, np.nan, 10.0, 1.0], ("model 2 theta", "finite", "nan", "index 2")),
        ("theta", "0.3 0.01", ("model 2 theta", "str")),
        ("theta", None, ("model 2 theta", "None")),
        ("theta", [[0.3, 0.01], [0.01]], ("model 2 theta", "5 numbers")),
    ],
)
def test_initial_estimates_of_the_wrong_length(par, field, value, words):
    expect(mmac.ShapeError, words, lambda: controller(par, [model(par), model(par, **{field: value})]))


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("K0", [[1.0, 0.5], [0.0, 1.0]], ("model 2 K0", "symmetric positive definite", "asymmetric")),
        ("K0", -1.0, ("model 2 K0", "symmetric positive definite", "eigenvalues")),
        ("Gamma", 0.0, ("model 2 Gamma", "symmetric positive definite", "eigenvalues")),
        ("Gamma_D", [0.1, -0.1, 0.1], ("model 2 Gamma_D", "symmetric positive definite", "-0.1")),
        ("Gamma_C", -0.1, ("model 2 Gamma_C", "symmetric positive definite", "-0.1")),
    ],
)
def test_gains_not_symmetric_positive_definite(par, field, value, words):
    expect(mmac.ConfigurationError, words, lambda: controller(par, [model(par), model(par, **{field: value})]))


def test_gain_of_the_wrong_shape(par):
    expect(mmac.ShapeError, ("model 1 Gamma", "(5, 5)", "(3, 3)"), lambda: controller(par, [model(par, Gamma=np.eye(3))]))


@pytest.mark.parametrize("value", [-1.0, [[1.0, 0.0], [0.0, -1.0]], [[0.0, 1.0], [-1.0, 0.0]]])
def test_Lambda_without_positive_real_parts(par, value):
    expect(mmac.ConfigurationError, ("Lambda", "positive real parts", "eigenvalues"), lambda: controller(par, Lambda=value))
    expect(mmac.ConfigurationError, ("model 1 Lambda1", "positive real parts"), lambda: controller(par, [model(par, Lambda1=value)]))
    expect(mmac.ConfigurationError, ("Lambda1", "positive real parts"), lambda: NominalController(par, Lambda1=value))


@pytest.mark.parametrize("which", ["theta_D_bounds", "theta_bounds", "theta_C_bounds"])
def test_bounds_lower_above_upper(par, which):
    m = {"theta_D_bounds": par.m_D, "theta_bounds": par.m, "theta_C_bounds": par.m_C}[which]
    lo, hi = np.zeros(m), np.ones(m)
    lo[m - 1] = 2.0
    expect(mmac.ConfigurationError, (which, "lower ≤ upper", f"index {m - 1}", "2.0 > 1.0"), lambda: controller(par, **{which: (lo, hi)}))


@pytest.mark.parametrize(
    ("bounds", "error", "words"),
    [
        ([0.0, 1.0, 2.0], mmac.ConfigurationError, ("theta_D_bounds", "pair (lower, upper)")),
        ("box", mmac.ConfigurationError, ("theta_D_bounds", "pair")),
        (([0.0, 0.0], [1.0, 1.0]), mmac.ShapeError, ("theta_D_bounds lower", "(3,)", "(2,)")),
        ((0.0, [1.0, np.inf, 1.0]), mmac.ShapeError, ("theta_D_bounds upper", "finite", "inf")),
        (([[], [1]], None), mmac.ShapeError, ("theta_D_bounds lower", "(3,)", "[[], [1]]")),  # ragged (found by the fuzz)
    ],
)
def test_bounds_malformed(par, bounds, error, words):
    expect(error, words, lambda: controller(par, theta_D_bounds=bounds))


def test_theta_D0_outside_its_box_is_clipped_with_a_warning(par):
    """docs/conventions.md#clipping: θ_D(0) outside its box is clipped into it, with a warning naming the model."""
    lo, hi = np.array([0.28, 0.0125, 0.0085]), np.array([0.55, 0.0410, 0.0125])
    inside = np.array([0.3, 0.02, 0.01])
    outside = np.array([0.01, 0.02, 1.0])
    with pytest.warns(UserWarning, match=r"model 2: theta_D\(0\).*outside its projection box; clipped"):
        c = controller(par, [model(par, theta_D=inside), model(par, theta_D=outside)], theta_D_bounds=(lo, hi))
    np.testing.assert_array_equal(c.state.theta_D[0], inside)
    np.testing.assert_array_equal(c.state.theta_D[1], [0.28, 0.02, 0.0125])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # inside the box: no warning
        controller(par, [model(par, theta_D=inside)], theta_D_bounds=(lo, hi))


@pytest.mark.parametrize(
    ("models", "words"),
    [
        ([], ("models", "at least one", "N = 0")),
        (None, ("models", "sequence", "NoneType")),
        ("model", ("models", "AdaptiveModel")),
    ],
)
def test_no_models(par, models, words):
    expect(mmac.ConfigurationError, words, lambda: AdaptiveController(par, models))


def test_one_model_not_in_a_list(par):
    expect(mmac.ConfigurationError, ("models", "use [model]"), lambda: AdaptiveController(par, model(par)))


def test_a_model_that_is_not_an_AdaptiveModel(par):
    expect(mmac.ConfigurationError, ("models[1]", "model 2", "dict"), lambda: AdaptiveController(par, [model(par), {"theta": par.theta}]))


@pytest.mark.parametrize("dt", [0.0, -1e-3, np.nan, np.inf, "1e-3", None, [1e-3]])
def test_dt_not_positive(par, dt):
    expect(mmac.ConfigurationError, ("dt", "> 0"), lambda: controller(par, dt=dt))
    expect(mmac.ConfigurationError, ("dt", "> 0"), lambda: NominalController(par, dt=dt))


@pytest.mark.parametrize(("key", "value"), [("T_min", -0.5), ("lam", -1.0), ("eps0", -1e-9), ("lam", np.nan), ("T_min", "0.5")])
def test_switching_settings_negative(par, key, value):
    expect(mmac.ConfigurationError, (key, "≥ 0", repr(value) if isinstance(value, str) else str(value)),
           lambda: controller(par, **{key: value}))


def test_dwell_time_too_long_for_an_integer_tick_count(par):
    expect(mmac.ConfigurationError, ("T_min", "2^62"), lambda: controller(par, T_min=1e300, dt=1e-300))


@pytest.mark.parametrize("t_final", [0.0, -1.0, np.nan, "20", None, 1e-6])
def test_t_final_not_positive(par, t_final):
    c = controller(par)
    robot = par.robot
    expect(mmac.ConfigurationError, ("t_final",), lambda: mmac.simulate(robot, c, c.trajectory, thesis.Q0, thesis.DQ0, t_final=t_final, dt=1e-3))


def test_t_final_not_positive_in_a_thesis_run():
    expect(mmac.ConfigurationError, ("t_final", "> 0", "-1"), lambda: thesis.run("I", t_final=-1.0))


@pytest.mark.parametrize(
    ("label", "f", "error", "words"),
    [
        ("wrong length", lambda t: (np.zeros(3), np.zeros(3), np.zeros(3)), mmac.ShapeError, ("q_d at t=0", "(2,)", "(3,)")),
        ("NaN", lambda t: (np.array([np.nan, 0.0]), np.zeros(2), np.zeros(2)), mmac.ShapeError, ("q_d at t=0", "finite", "nan")),
        ("NaN velocity", lambda t: (np.zeros(2), np.array([0.0, np.inf]), np.zeros(2)), mmac.ShapeError, ("dq_d at t=0", "inf")),
        ("two outputs", lambda t: (np.zeros(2), np.zeros(2)), mmac.ConfigurationError, ("(q_d, dq_d, ddq_d)", "2-tuple")),
        ("None", lambda t: None, mmac.ConfigurationError, ("(q_d, dq_d, ddq_d)", "NoneType")),
        ("raises", lambda t: {}["q_d"], mmac.ConfigurationError, ("raised KeyError", "'q_d'")),
    ],
)
def test_trajectory_checked_when_bound(par, label, f, error, words):
    """A trajectory of the wrong shape or with NaN is refused when it is bound (evaluated once
    at t = 0), naming the trajectory: at construction, at reset and in simulate."""
    def my_trajectory(t):
        return f(t)

    words = ("trajectory", "my_trajectory", *words)
    expect(error, words, lambda: controller(par, trajectory=my_trajectory))
    c = controller(par)
    expect(error, words, lambda: c.reset(trajectory=my_trajectory))
    expect(error, words, lambda: mmac.simulate(par.robot, c, my_trajectory, thesis.Q0, thesis.DQ0, t_final=0.01, dt=1e-3))


def test_trajectory_not_callable(par):
    expect(mmac.ConfigurationError, ("trajectory", "callable", "list"), lambda: controller(par, trajectory=[np.pi, np.pi / 2]))


@pytest.mark.parametrize(
    ("build", "error", "words"),
    [
        (lambda: mmac.SetPoint([np.pi, np.nan]), mmac.ShapeError, ("SetPoint q_d", "finite", "nan")),
        (lambda: mmac.SetPoint("pi"), mmac.ShapeError, ("SetPoint q_d", "str")),
        (lambda: mmac.SetPoint([[1.0, 2.0]]), mmac.ShapeError, ("SetPoint q_d", "(1, 2)")),
        (lambda: mmac.Sinusoid([0.0, 0.0], [1.0, 1.0, 1.0], 1.0), mmac.ShapeError, ("Sinusoid amplitude", "(2,)", "(3,)")),
        (lambda: mmac.Sinusoid([0.0, 0.0], 1.0, np.inf), mmac.ShapeError, ("Sinusoid omega", "inf")),
        (lambda: mmac.MinimumJerk([0.0], [1.0, 1.0], 1.0), mmac.ShapeError, ("MinimumJerk q_goal", "(1,)", "(2,)")),
        (lambda: mmac.MinimumJerk([0.0], [1.0], 0.0), mmac.ConfigurationError, ("MinimumJerk duration", "> 0")),
        (lambda: mmac.MinimumJerk([0.0], [1.0], 1.0, t0=np.nan), mmac.ConfigurationError, ("MinimumJerk t0", "nan")),
    ],
)
def test_builtin_trajectories_checked_when_made(build, error, words):
    expect(error, words, build)


def test_builtin_trajectory_for_another_arm(par):
    expect(mmac.ShapeError, ("SetPoint", "nv=2", "(2,)", "(3,)"), lambda: controller(par, trajectory=mmac.SetPoint([0.0, 0.0, 0.0])))


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: thesis.run("IV"), ("unknown case 'IV'", "valid: I, II, III", "did you mean")),
        (lambda: thesis.run("ii"), ("unknown case 'ii'", "did you mean 'II'", "valid: I, II, III")),
        (lambda: thesis.run("I", "multi"), ("unknown scheme 'multi'", "did you mean 'multiple'", "single, multiple")),
        (lambda: thesis.models("III", "singel"), ("unknown scheme 'singel'", "did you mean 'single'")),
        (lambda: thesis.models("3", "single"), ("unknown case '3'", "valid: I, II, III")),
        (lambda: thesis.trajectory("Case I"), ("unknown case 'Case I'", "did you mean 'I'")),
        (lambda: thesis.controller("II", "mutliple"), ("unknown scheme 'mutliple'", "did you mean 'multiple'")),
        (lambda: thesis.run("I", method="RK4", t_final=0.01), ("unknown method 'RK4'", "did you mean 'rk4'", "rk4, sampled")),
    ],
)
def test_unknown_case_and_scheme_names(call, words):
    expect(mmac.ConfigurationError, words, call)


@pytest.mark.parametrize(
    ("kw", "words"),
    [
        ({"known": ("link1.Izzz",)}, ("known", "'link1.Izzz'", "did you mean 'link1.Izz'")),
        ({"zero": ("lnk2",)}, ("zero", "'lnk2'", "did you mean 'link2'")),
        ({"known": "link1"}, ("known", "sequence", "'link1'")),
        ({"inertial": {"theta1": {"link1.Izzz": 1.0}}}, ("inertial", "'link1.Izzz'", "did you mean 'link1.Izz'")),
        ({"inertial": {"theta1": {"link1.Izz": "one"}}}, ("inertial", "theta1", "link1.Izz", "'one'")),
        ({"gravity": ["theta4"]}, ("gravity", "mapping")),
    ],
)
def test_unknown_parameter_names(kw, words):
    expect(mmac.ParametrizationError, words, lambda: mmac.parametrize(mmac.load_robot("thesis_2link"), **kw))


@pytest.mark.parametrize(("kw", "words"), [({"samples": 0}, ("samples", "> 0")), ({"seed": -1}, ("seed",)), ({"rtol": "tiny"}, ("rtol",))])
def test_parametrize_settings(kw, words):
    expect(mmac.ConfigurationError, words, lambda: mmac.parametrize(mmac.load_robot("thesis_2link"), **kw))


def test_wrong_objects_for_the_robot_or_parametrization(par):
    expect(mmac.ConfigurationError, ("robot", "Robot", "str"), lambda: mmac.parametrize("thesis_2link"))
    expect(mmac.ConfigurationError, ("par", "Parametrization", "Robot"), lambda: AdaptiveController(par.robot, [model(par)]))
    expect(mmac.ConfigurationError, ("par", "Parametrization", "Robot"), lambda: mmac.certify_inertia_box(par.robot, [0] * 3, [1] * 3))
    c = controller(par)
    expect(mmac.ConfigurationError, ("robot", "Robot"), lambda: mmac.simulate(par, c, c.trajectory, thesis.Q0, thesis.DQ0, t_final=0.01, dt=1e-3))


@pytest.mark.parametrize(
    ("call", "error", "words"),
    [
        (lambda r: r.mass_matrix([0.1]), mmac.ShapeError, ("q", "(2,)", "(1,)")),
        (lambda r: r.mass_matrix([np.nan, 0.1]), mmac.ShapeError, ("q", "finite", "nan")),
        (lambda r: r.forward_dynamics([0.1, 0.2], [0.0], [0.0, 0.0]), mmac.ShapeError, ("dq", "(2,)", "(1,)")),
        (lambda r: r.forward_dynamics([0.1, 0.2], [0.0, 0.0], "tau"), mmac.ShapeError, ("tau", "str")),
        (lambda r: r.inverse_dynamics([0.1, 0.2], [0.0, 0.0], [[0.0, 0.0]]), mmac.ShapeError, ("ddq", "(1, 2)")),
        (lambda r: r.coriolis([0.1, 0.2], [0.0, np.inf]), mmac.ShapeError, ("dq", "inf")),
        (lambda r: r.gravity(None), mmac.ShapeError, ("q", "None")),
        (lambda r: r.random_configuration(0), mmac.ConfigurationError, ("rng", "Generator")),
        (lambda r: r.with_payload("1 kg"), mmac.URDFError, ("payload mass", "'1 kg'")),
        (lambda r: r.with_payload(1.0, inertia=-np.eye(3)), mmac.URDFError, ("semi-definite",)),
        (lambda r: r.with_payload(1.0, inertia=[1.0, 2.0]), mmac.ShapeError, ("payload inertia", "(3, 3)", "(2,)")),
        (lambda r: r.with_payload(1.0, link="link3"), mmac.URDFError, ("'link3'", "did you mean", "link1, link2")),
    ],
)
def test_robot_arguments(call, error, words):
    expect(error, words, lambda: call(mmac.load_robot("thesis_2link")))


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda p: p.Y([0.1, 0.2], [0.0, 0.0], [0.0], [0.0, 0.0]), ("v", "(2,)", "(1,)")),
        (lambda p: p.Y_D([0.1, 0.2], [np.nan, 0.0]), ("a", "nan")),
        (lambda p: p.Y_C([0.1, 0.2], [0.0, 0.0], "b"), ("b", "str")),
        (lambda p: p.D_hat([0.1, 0.2], [1.0]), ("theta_D", "(3,)", "(1,)")),
        (lambda p: p.thetas_of(np.zeros(3)), ("pi", "(20,)", "(3,)")),
    ],
)
def test_parametrization_arguments(par, call, words):
    expect(mmac.ShapeError, words, lambda: call(par))


def test_simulate_arguments(par):
    c = controller(par)

    def sim(**kw):
        args = {"q0": thesis.Q0, "dq0": thesis.DQ0, "t_final": 0.01, "dt": 1e-3, **kw}
        return mmac.simulate(par.robot, c, c.trajectory, args.pop("q0"), args.pop("dq0"), **args)

    expect(mmac.ShapeError, ("q0", "(2,)", "(3,)"), lambda: sim(q0=np.zeros(3)))
    expect(mmac.ShapeError, ("dq0", "nan"), lambda: sim(dq0=[np.nan, 0.0]))
    expect(mmac.ConfigurationError, ("dt", "> 0", "'fast'"), lambda: sim(dt="fast"))
    expect(mmac.ConfigurationError, ("substeps", "integer", "0.5"), lambda: sim(method="sampled", substeps=0.5))
    expect(mmac.ConfigurationError, ("save_path", "path", "int"), lambda: sim(save_path=3))
    unbound = controller(par)
    unbound.trajectory = None
    expect(mmac.ConfigurationError, ("trajectory", "None"),
           lambda: mmac.simulate(par.robot, unbound, None, thesis.Q0, thesis.DQ0, t_final=0.01, dt=1e-3))


def test_update_arguments(par):
    c = controller(par)
    expect(mmac.ShapeError, ("q", "(2,)", "(3,)"), lambda: c.update(0.0, np.zeros(3), np.zeros(2)))
    expect(mmac.ShapeError, ("dq", "finite", "inf"), lambda: c.update(0.0, np.zeros(2), [np.inf, 0.0]))


def test_rhs_arguments(par):
    c = controller(par)
    x = c.initial_state()
    expect(mmac.ShapeError, ("x (controller state)", f"({x.size},)", "(3,)"), lambda: c.rhs(0.0, thesis.Q0, thesis.DQ0, np.zeros(3), 0))
    expect(mmac.ShapeError, ("x (controller state)", "nan"), lambda: c.rhs(0.0, thesis.Q0, thesis.DQ0, np.full(x.size, np.nan), 0))
    c.trajectory = None
    expect(mmac.ConfigurationError, ("no trajectory",), lambda: c.rhs(0.0, thesis.Q0, thesis.DQ0, x, 0))
    nominal = mmac.NominalController(par, trajectory=thesis.trajectory("I"))
    expect(mmac.ShapeError, ("x (controller state)", "(0,)", "(2,)"), lambda: nominal.rhs(0.0, thesis.Q0, thesis.DQ0, np.zeros(2)))


# ====================================================================== atomic result files
@pytest.fixture(scope="module")
def short_run():
    return thesis.run("I", "multiple", t_final=0.05)


def _files(folder):
    return sorted(p.name for p in folder.iterdir())


def test_save_roundtrip_and_permissions(tmp_path, short_run):
    npz, _ = short_run.save(tmp_path / "run")
    assert _files(tmp_path) == ["run.json", "run.npz"]  # no temporary file left
    back = mmac.load_result(tmp_path / "run")
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(short_run, name))
    umask = os.umask(0)
    os.umask(umask)
    assert npz.stat().st_mode & 0o777 == 0o666 & ~umask  # as an ordinary open(), not mkstemp's 0600


@pytest.mark.parametrize("failure", [OSError("disk full"), KeyboardInterrupt()])
def test_interrupted_save_leaves_no_corrupt_file(tmp_path, short_run, monkeypatch, failure):
    """An exception while writing (half the .npz written) leaves the previous files intact and
    no partial or temporary file behind."""
    short_run.save(tmp_path / "run")
    before = {name: (tmp_path / name).read_bytes() for name in _files(tmp_path)}

    def broken_savez(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise failure

    monkeypatch.setattr(np, "savez_compressed", broken_savez)
    expected = mmac.MmacError if isinstance(failure, OSError) else KeyboardInterrupt
    with pytest.raises(expected):
        short_run.save(tmp_path / "run")
    assert {name: (tmp_path / name).read_bytes() for name in _files(tmp_path)} == before
    with pytest.raises(expected):
        short_run.save(tmp_path / "fresh")
    assert _files(tmp_path) == ["run.json", "run.npz"]  # no fresh.* at all


def test_save_into_an_unwritable_place(tmp_path, short_run):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(mmac.MmacError, match="file"):
        short_run.save(blocker / "run")


@pytest.mark.parametrize(
    ("npz", "js", "words"),
    [
        (b"not a zip", "{}", ("run.npz", "not a readable")),
        (None, "not json", ("run.json", "metadata")),
        (None, '{"info": {}}', ("run.json", "metrics")),
    ],
)
def test_load_corrupt_result(tmp_path, short_run, npz, js, words):
    short_run.save(tmp_path / "run")
    if npz is not None:
        (tmp_path / "run.npz").write_bytes(npz)
    (tmp_path / "run.json").write_text(js)
    expect(mmac.MmacError, words, lambda: mmac.load_result(tmp_path / "run"))


# ====================================================================== determinism
def _digest(res) -> str:
    h = hashlib.sha256()
    for name in ARRAYS:
        h.update(np.ascontiguousarray(getattr(res, name)).tobytes())
    return h.hexdigest()


def _random_case(seed: int, method: str):
    """Random initial estimates, gains, state and trajectory, all from one seed."""
    rng = np.random.default_rng(seed)
    robot = mmac.load_robot("thesis_2link")
    par = thesis.parametrization(robot)
    models = [
        AdaptiveModel(par.theta * rng.uniform(0.5, 1.5, par.m), rng.uniform(*thesis.THETA_D_BOUNDS),
                      par.theta_C * rng.uniform(0.5, 1.5, par.m_C), s_hat=rng.normal(size=2), K0=rng.uniform(0.5, 2.0),
                      Gamma=rng.uniform(1.0, 10.0))
        for _ in range(3)
    ]
    traj = mmac.Sinusoid(rng.uniform(-1, 1, 2), rng.uniform(0, 1, 2), rng.uniform(0.5, 2.0), rng.uniform(0, np.pi, 2))
    c = AdaptiveController(par, models, theta_D_bounds=thesis.THETA_D_BOUNDS, T_min=0.02, dt=1e-3)
    return mmac.simulate(robot, c, traj, robot.random_configuration(rng), rng.normal(size=2), t_final=0.2, dt=1e-3, method=method)


def test_same_inputs_give_bit_identical_results():
    a = thesis.run("I", "multiple", t_final=0.3)
    b = thesis.run("I", "multiple", t_final=0.3)
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.switches == b.switches
    for method in ("rk4", "sampled"):
        a, b = _random_case(7, method), _random_case(7, method)
        for name in ARRAYS:
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), (method, name)
        assert not np.array_equal(_random_case(8, method).q, a.q)  # the seed matters


def test_bit_identical_across_processes():
    """Another interpreter, with another string-hash seed (set and dict orders of names),
    gives the same bits."""
    here = _digest(_random_case(3, "rk4"))
    code = "import sys; sys.path.insert(0, sys.argv[1]); import test_errors as t; print(t._digest(t._random_case(3, 'rk4')))"
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code, os.path.dirname(__file__)], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == here


def test_forward_dynamics_overflow_is_an_error_not_a_nan(thesis_robot):
    """Finite inputs whose acceleration overflows double precision: a named error."""
    with pytest.raises(mmac.ConfigurationError, match=r"forward_dynamics of 'thesis_2link'.*not finite.*1e\+200"):
        thesis_robot.forward_dynamics([0.0, 0.0], [1e200, 1e200], [0.0, 0.0])
    assert np.all(np.isfinite(thesis_robot.forward_dynamics([0.0, 0.0], [1.0, 1.0], [0.0, 0.0])))


def test_ragged_sequences_are_named_not_numpy_errors(par):
    """A ragged sequence where a scalar or a vector is expected (np.ndim raises on it) gives a
    ShapeError naming the key: friction values and model-grid axes (the fuzz found the box case)."""
    from mmac.plant import Friction

    expect(mmac.ShapeError, ("friction.viscous", "(2,)"), lambda: Friction([[], [1]], 0.0).vectors(2))
    expect(mmac.ShapeError, ("theta", "(5,)"), lambda: mmac.model_grid(par, theta=[[[], [1]]]))
