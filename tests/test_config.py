"""Run configurations (``mmac.config``): what a TOML file builds, and how a bad one is refused.

A configuration that states the thesis's Case I must give exactly ``mmac.thesis.run``'s
run; every value form ("true*0.8", random within the bounds, "k*diag(D(q0))", "pi/3",
the three box forms) builds what it says; every mistake (unknown key, wrong shape,
missing key, unknown name) is a one-message error naming the key's path, what was
expected, and the nearest valid key or name.
"""

from __future__ import annotations

import copy
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac.config import load_config, parse_config
from mmac.config_values import tomllib
from mmac.errors import ConfigurationError, MmacError, ShapeError, UnknownRobotError
from mmac.robot import bundled_robot_path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
pytestmark = pytest.mark.filterwarnings("ignore:.*outside its projection box")


def example(name: str) -> dict:
    return tomllib.loads((EXAMPLES / f"{name}.toml").read_text())


def build(data: dict, **kw):
    return parse_config(data, source="cfg.toml", **kw)


def thesis_config() -> dict:
    return example("thesis_2link")


# ============================================================================ what it builds
def test_thesis_config_is_the_thesis_case_i_run():
    cfg = load_config(EXAMPLES / "thesis_2link.toml", t_final=0.3)
    assert cfg.name == "thesis_case_I" and cfg.t_final == 0.3 and cfg.dt == 1e-3
    assert cfg.truth is not None and np.allclose(cfg.truth[0], th.parametrization(cfg.robot).theta)
    mine, ref = cfg.simulate(), th.run("I", "multiple", t_final=0.3)
    for name in mmac.results.CORE + mmac.results.LEGACY_SIGNALS:
        np.testing.assert_array_equal(getattr(mine, name), getattr(ref, name), err_msg=name)
    assert mine.switches == ref.switches


def test_example_configs_load(panda, ur5):
    panda_cfg = load_config(EXAMPLES / "panda.toml", t_final=0.1)
    assert panda_cfg.robot.nv == 7 and panda_cfg.controller.N == 3
    assert panda_cfg.labels == ("20% light", "20% heavy", "random")
    lo, hi = panda_cfg.theta_D_bounds
    assert np.all((panda_cfg.truth[1] >= lo) & (panda_cfg.truth[1] <= hi))  # the plant's θ_D lies in the box
    ur5_cfg = load_config(EXAMPLES / "ur5.toml", t_final=0.1)
    assert ur5_cfg.robot.nv == 6 and ur5_cfg.plant is not ur5_cfg.robot
    lo, hi = ur5_cfg.theta_D_bounds
    assert np.all((ur5_cfg.truth[1] >= lo) & (ur5_cfg.truth[1] <= hi))
    # "true" of a model with a payload guess: the URDF arm carrying it
    guess = ur5_cfg.par.thetas_of(ur5.with_payload(2.0, com=(0.0, 0.12, 0.0)).dynamic_parameters())
    np.testing.assert_allclose(ur5_cfg.controller.unpack(ur5_cfg.controller.initial_state())[1][2], guess[0])


def test_estimate_forms_and_expressions():
    data = thesis_config()
    data["initial"]["q"] = ["pi/6 + 0.1", "-pi/2**2"]
    data["bounds"]["theta"] = {"center": "true", "relative": 0.5}
    data["models"] = [
        {"theta": "true", "theta_D": "true*1.02", "theta_C": "true*0.5"},
        {"theta": {"random": {"seed": 3, "within": "bounds"}}, "theta_D": {"random": {"seed": 4}},
         "theta_C": {"random": {"seed": 5, "scale": [0.5, 1.5]}}},
        {"theta": {"random": {"seed": 3, "within": "bounds"}}, "theta_D": [0.3, 0.02, 0.01], "theta_C": [0.01]},
    ]
    cfg = build(data)
    np.testing.assert_allclose(cfg.q0, [np.pi / 6 + 0.1, -np.pi / 4])
    par = cfg.par
    _, theta, theta_D, theta_C, _ = cfg.controller.unpack(cfg.controller.initial_state())
    np.testing.assert_allclose(theta[0], par.theta)
    np.testing.assert_allclose(theta_D[0], 1.02 * par.theta_D)
    np.testing.assert_allclose(theta_C[0], 0.5 * par.theta_C)
    lo, hi = par.theta - 0.5 * np.abs(par.theta), par.theta + 0.5 * np.abs(par.theta)
    assert np.all((theta[1] >= lo) & (theta[1] <= hi)) and not np.allclose(theta[1], par.theta)
    np.testing.assert_array_equal(theta[1], theta[2])  # same seed, same draw
    D_lo, D_hi = th.THETA_D_BOUNDS
    assert np.all((theta_D[1] >= D_lo) & (theta_D[1] <= D_hi))  # "within" defaults to the bounds
    assert 0.5 * par.theta_C[0] <= theta_C[1][0] <= 1.5 * par.theta_C[0]


def test_gain_forms(thesis_robot):
    data = thesis_config()
    data["gains"].update(K0=[1.0, 2.0], Lambda1=[[0.8, 0.1], [0.0, 0.8]], Gamma="2*diag(D(q0))".replace("2*", "3*"))
    with pytest.raises(ConfigurationError, match=r"gains.Gamma: .*only for joint-space gains"):
        build(data)
    data["gains"]["Gamma"] = 10.0
    data["models"][2]["gains"] = {"K0": "30*diag(D(q0))"}
    c = build(data).controller
    np.testing.assert_array_equal(c.K0[0], np.diag([1.0, 2.0]))
    np.testing.assert_array_equal(c.Lambda1[1], [[0.8, 0.1], [0.0, 0.8]])
    D0 = thesis_robot.mass_matrix(np.array([np.pi / 6, np.pi / 3]))
    np.testing.assert_allclose(c.K0[2], 30 * np.diag(np.diag(D0)))
    np.testing.assert_array_equal(c.Gamma[0], 10.0 * np.eye(5))


def test_box_forms():
    data = thesis_config()
    data["bounds"]["theta_D"] = {"center": [0.4, 0.02, 0.01], "relative": 0.1, "absolute": [0.0, 0.001, 0.0]}
    lo, hi = build(data).theta_D_bounds
    np.testing.assert_allclose(lo, [0.36, 0.017, 0.009])
    np.testing.assert_allclose(hi, [0.44, 0.023, 0.011])
    data["bounds"]["theta_D"] = {"hull": "models", "relative": 0.5}
    data["controller"] = {"certify": False}  # this wide hull fails Assumption 3.1 (refused by default)
    lo, hi = build(data).theta_D_bounds
    D0 = np.array([m["theta_D"] for m in data["models"]], float)
    w = D0.max(0) - D0.min(0)
    np.testing.assert_allclose(lo, D0.min(0) - 0.5 * w)
    np.testing.assert_allclose(hi, D0.max(0) + 0.5 * w)
    data["bounds"]["theta_D"] = {"lower": "true*0.9", "upper": "true*1.1"}
    par = th.parametrization(mmac.load_robot("thesis_2link"))
    np.testing.assert_allclose(build(data).theta_D_bounds[0], 0.9 * par.theta_D)


def test_plant_changes(thesis_robot):
    data = thesis_config()
    data["plant"] = {"payload": {"mass": 0.5, "com": [0.1, 0, 0]}, "scale": {"link1": 1.1, "link2.m": 1.05}}
    cfg = build(data)
    pi, pi0 = cfg.plant.dynamic_parameters(), thesis_robot.dynamic_parameters()
    np.testing.assert_allclose(pi[:10], 1.1 * pi0[:10])
    assert pi[10] == pytest.approx(1.05 * pi0[10] + 0.5)  # link 2 mass, scaled, + payload
    assert cfg.truth is not None and not np.allclose(cfg.truth[0], cfg.par.theta)
    assert cfg.robot.dynamic_parameters()[10] == pi0[10]  # the model is unchanged
    data["plant"] = {"payload": [{"mass": 0.2}, {"mass": 0.3, "link": "link1", "inertia": [1e-3, 1e-3, 1e-3]}]}
    pi = build(data).plant.dynamic_parameters()
    assert pi[0] == pytest.approx(pi0[0] + 0.3) and pi[10] == pytest.approx(pi0[10] + 0.2)


def test_plant_outside_the_parametrization_has_no_truth():
    data = example("ur5")
    data["plant"]["payload"]["link"] = "forearm_link"  # a link declared known
    cfg = build(data, t_final=0.1)
    assert cfg.truth is None


def test_urdf_path_relative_to_the_config(tmp_path):
    shutil.copy(bundled_robot_path("thesis_2link"), tmp_path / "arm.urdf")
    text = (EXAMPLES / "thesis_2link.toml").read_text().replace('robot = "thesis_2link"', 'robot = "arm.urdf"')
    (tmp_path / "c.toml").write_text(text)
    cfg = load_config(tmp_path / "c.toml")
    assert cfg.robot.urdf_path == (tmp_path / "arm.urdf").resolve()


def test_minimum_jerk_from_the_initial_q():
    data = example("ur5")
    q0 = data["trajectory"].pop("q_start")
    with pytest.raises(ConfigurationError, match=r"missing required key 'trajectory.q_start' \(or 'initial.q'\)"):
        build(data)
    data["initial"] = {"q": q0}
    cfg = build(data, t_final=0.1)
    np.testing.assert_allclose(cfg.trajectory(0.0)[0], q0)


def test_outside_initial_estimate_warns_with_the_file():
    with pytest.warns(UserWarning, match=r"cfg.toml: model 1: theta_D\(0\) .* outside its projection box"):
        build(thesis_config())


# ============================================================================ what it refuses
def refuse(data, error=ConfigurationError, *, match):
    with pytest.raises(error) as info:
        build(data)
    message = str(info.value)
    assert message.startswith("cfg.toml: "), message
    assert "\n" not in message
    assert re.search(match, message), message
    return message


@pytest.mark.parametrize("where, key, nearest", [
    ((), "t_finall", "t_final"),
    (("arm",), "robott", "robot"),
    (("trajectory",), "qd", "q_d"),
    (("gains",), "Gama", "Gamma"),
    (("switching",), "T_mn", "T_min"),
    (("bounds", "theta_D"), "lowr", "lower"),
    (("models", 1, "gains"), "K0x", "K0"),
    (("models", 0), "thetaD", "theta_D"),
])
def test_unknown_key_names_its_path_and_the_nearest(where, key, nearest):
    data = thesis_config()
    node = data
    for w in where:
        node = node.setdefault(w, {}) if isinstance(w, str) else node[w]
    node[key] = 1.0
    path = ".".join(f"[{w}]" if isinstance(w, int) else w for w in where).replace(".[", "[")
    full = f"{path}.{key}" if path else key
    msg = refuse(data, match=re.escape(f"unknown key '{full}'"))
    assert f"did you mean '{nearest}'?" in msg


def test_unknown_gain_in_a_model_says_where_lambda_goes():
    data = thesis_config()
    data["models"][1]["gains"] = {"Lambda": 2.0}
    refuse(data, match=r"unknown key 'models\[1\].gains.Lambda' \(did you mean 'Lambda1'\?\); valid keys in "
                        r"models\[1\].gains \(Lambda is shared by every model: set it in \[gains\]\)")


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["trajectory"].update(q_d=[1.0, 2.0, 3.0]), r"trajectory.q_d: expected shape \(2,\), got shape \(3,\)"),
    (lambda d: d["models"][0].update(theta=[1.0, 2.0]),
     r"models\[0\].theta: expected shape \(5,\) \(theta1, theta2, theta3, theta4, theta5\), got shape \(2,\)"),
    (lambda d: d["gains"].update(K0=[1.0, 2.0, 3.0]), r"gains.K0: expected shape \(2, 2\)(.*diagonal.*)?, got shape \(3,\)"),
    (lambda d: d["models"][2].update(gains={"Gamma_D": [[1.0, 0.0], [0.0, 1.0]]}),
     r"models\[2\].gains.Gamma_D: expected shape \(3, 3\).*got shape \(2, 2\)"),
    (lambda d: d["bounds"]["theta_D"].update(upper=[0.55, 0.041]), r"bounds.theta_D.upper: expected shape \(3,\)"),
    (lambda d: d["initial"].update(q=0.5), r"initial.q: expected a list of 2 numbers"),
])
def test_wrong_shapes_are_named(edit, match):
    data = thesis_config()
    edit(data)
    refuse(data, ShapeError, match=match)


@pytest.mark.parametrize("drop, match", [
    (("t_final",), r"missing required key 't_final'"),
    (("models",), r"missing required key 'models': one \[\[models\]\] table per adaptive model"),
    (("arm", "robot"), r"missing required key 'arm.robot'"),
    (("arm",), r"missing required key 'arm'"),
    (("trajectory", "q_d"), r"missing required key 'trajectory.q_d'"),
    (("trajectory", "kind"), r"missing required key 'trajectory.kind'"),
])
def test_missing_required_keys_are_named(drop, match):
    data = thesis_config()
    node = data
    for k in drop[:-1]:
        node = node[k]
    del node[drop[-1]]
    refuse(data, match=match)


@pytest.mark.parametrize("edit, error, match", [
    (lambda d: d["trajectory"].update(kind="sinusiod"), ConfigurationError,
     r"trajectory.kind: unknown value 'sinusiod' \(did you mean 'sinusoid'\?\); valid: set-point, sinusoid, minimum-jerk"),
    (lambda d: d.update(method="rk5"), ConfigurationError, r"method: unknown value 'rk5' \(did you mean 'rk4'\?\)"),
    (lambda d: d["parametrization"].update(preset="thesiss"), ConfigurationError, r"did you mean 'thesis'\?"),
    (lambda d: d["arm"].update(robot="pnda"), UnknownRobotError, r"arm.robot: unknown robot 'pnda' \(did you mean 'panda'\?\)"),
    (lambda d: d["parametrization"].update(known=["link1"]), ConfigurationError, r"the thesis preset declares every block"),
    (lambda d: d["models"][0].update(theta="ture*0.8"), ConfigurationError, r"models\[0\].theta: expected numbers, \"true\""),
    (lambda d: d["models"][0].update(theta_C={"random": {"seed": 1}}), ConfigurationError,
     r"models\[0\].theta_C: random within 'bounds' needs bounds.theta_C"),
    (lambda d: d["models"][0].update(theta={"random": {"seed": -1}}), ConfigurationError,
     r"models\[0\].theta.random.seed: expected a non-negative integer"),
    (lambda d: d["bounds"]["theta_D"].update(lower=[0.6, 0.0125, 0.0085]), ConfigurationError,
     r"bounds.theta_D: lower > upper for theta_D1 \(index 0\)"),
    (lambda d: d["bounds"]["theta_D"].update(relative=0.1), ConfigurationError, r"bounds.theta_D.relative: only with center or hull"),
    (lambda d: d["initial"].update(q=["pi/", 1.0]), ConfigurationError, r"initial.q\[0\]: expected a number or an expression"),
    (lambda d: d["switching"].update(T_min=-1.0), ConfigurationError, r"switching.T_min: expected a number ≥ 0"),
    (lambda d: d.update(t_final="soon"), ConfigurationError, r"t_final: expected a number"),
    # found by the run-config fuzz: accepted, then refused by simulate (without the file's name)
    (lambda d: d.update(dt=1, t_final=0.5), ConfigurationError, r"^cfg.toml: t_final: expected between one and 2\^62 control periods dt=1"),
    (lambda d: d.update(models=[]), ConfigurationError, r"models: expected one or more \[\[models\]\] tables"),
    (lambda d: d["models"][0].update(gains={"K0": -1.0}), ConfigurationError, r"model 1 K0\b.*positive definite"),
    (lambda d: d["plant"].update(scale={"link3": 1.1}) if "plant" in d else d.update(plant={"scale": {"lnk2": 1.1}}),
     ConfigurationError, r"plant.scale: unknown link or link parameter 'lnk2' \(did you mean 'link2'\?\)"),
])
def test_bad_values_are_refused_clearly(edit, error, match):
    data = copy.deepcopy(thesis_config())
    edit(data)
    refuse(data, error, match=match)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigurationError, match=r"no such config file"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(ConfigurationError, match=r"a folder, not a config file \(give the .toml file in it\)"):
        load_config(tmp_path)  # was "no such config file" (a new user's `mmac run /tmp/nu`)
    (tmp_path / "bad.toml").write_text("t_final = [1,\n")
    with pytest.raises(ConfigurationError, match=r"bad.toml: not valid TOML"):
        load_config(tmp_path / "bad.toml")
    (tmp_path / "x.toml").write_text('name = "a b"\n')
    with pytest.raises(MmacError, match=r"x.toml: name: expected letters"):
        load_config(tmp_path / "x.toml")


def test_plant_saturate_clips_the_torque_to_the_urdf_effort_limits(tmp_path, capsys):
    """`saturate = true` was an unknown key: mmac run, compare and sweep could not clip the
    torque to the URDF's effort limits (a new user's report). [plant] saturate = true is
    simulate(saturate=True); a URDF without effort limits is refused naming the joints."""
    from mmac.cli import main
    from mmac.config import parse_config

    data = tomllib.loads((EXAMPLES / "thesis_2link.toml").read_text())
    data["plant"] = {**data.get("plant", {}), "saturate": True}
    cfg = parse_config(data, base_dir=EXAMPLES, source="<t>", t_final=0.05)
    assert cfg.plant_options["saturate"] is True and "torque saturated" in cfg.plant_summary()
    res = cfg.simulate()
    limits = np.asarray(cfg.plant.model.effortLimit)
    assert res.info["saturation"]["limits"] == limits.tolist() and np.all(np.abs(res.u) <= limits + 1e-12)
    for bad, needle in ((1, "expected true or false"), ("yes", "expected true or false")):
        data["plant"]["saturate"] = bad
        with pytest.raises(mmac.ConfigurationError, match=f"<t>: plant.saturate: {needle}"):
            parse_config(data, base_dir=EXAMPLES, source="<t>", t_final=0.05)
    path = tmp_path / "sat.toml"
    path.write_text((EXAMPLES / "thesis_2link.toml").read_text() + "\n[plant]\nsaturate = true\n")
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-progress", "--no-replay", "--t-final", "0.02"]) == 0
    assert "torque saturated at the effort limits" in capsys.readouterr().out


def test_a_hull_box_without_models_is_named():
    """A kind without [[models]] (pd-gravity) with bounds.theta_D.hull = "models" raised
    numpy's "zero-size array to reduction operation minimum" (a new user's config)."""
    data = tomllib.loads((EXAMPLES / "thesis_2link.toml").read_text())
    del data["models"]
    data["controller"] = {"kind": "pd-gravity"}
    data["bounds"] = {"theta_D": {"hull": "models", "relative": 0.1}}
    with pytest.raises(mmac.ConfigurationError, match=r"<t>: bounds.theta_D.hull: a hull of the models needs "
                                                      r"\[\[models\]\] tables, and there are none"):
        parse_config(data, base_dir=EXAMPLES, source="<t>", t_final=0.01)
