"""The ``mmac`` command line: ``main([...])`` as the console script calls it.

Every subcommand is run on short horizons (≤ 0.6 s): what it prints, the files it
writes (and that they reload), its refusals (bad configurations, unknown names,
existing results without ``--force``), each a one-line ``mmac: error: ...``.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import sysconfig
from pathlib import Path

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac.cli import COMMANDS, ProgressBar, main
from mmac.thesis_figures import THESIS_FIGURES
from mmac.results import CORE, LEGACY_SIGNALS
from mmac.robot import bundled_robot_path
from messages import one_line_error

ARRAYS = CORE + LEGACY_SIGNALS  # the arrays of a thesis-scheme result

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PNG = b"\x89PNG\r\n\x1a\n"
pytestmark = pytest.mark.filterwarnings("ignore:.*outside its projection box")


def test_demo_prints_thesis_parameters_and_robot_sizes(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "theta (5):" in out and "theta_D (3):" in out and "theta_C (1):" in out
    # θ* of (3.50) on the shipped URDF
    for value in ("0.335295", "0.0126728", "0.0121807", "11.5078", "0.459587"):
        assert value in out
    assert "theta* = [" in out
    assert "Robot 'thesis_2link'" in out
    assert "nv = 2" in out
    assert "joints: joint1, joint2" in out
    par = mmac.parametrize(mmac.load_robot("thesis_2link"))
    assert f"m = {par.m}, m_D = {par.m_D}, m_C = {par.m_C}" in out


def test_demo_other_robot_with_locked_joints(capsys):
    lock = ["panda_finger_joint1", "panda_finger_joint2"]
    assert main(["demo", "--robot", "panda", "--lock", *lock]) == 0
    out = capsys.readouterr().out
    robot = mmac.load_robot("panda", locked_joints=lock)
    par = mmac.parametrize(robot)
    assert "Robot 'panda' (locked: panda_finger_joint1, panda_finger_joint2)" in out
    assert "nv = 7" in out
    assert "joints: " + ", ".join(robot.joint_names) in out
    assert f"m = {par.m}, m_D = {par.m_D}, m_C = {par.m_C}" in out
    # the robot's own parameter table, not the thesis arm's (a new user's report)
    assert f"theta ({par.m}):" in out and "Thesis parametrization" not in out
    assert "theta* = [" + np.array2string(par.theta, precision=6, suppress_small=True, separator=", ")[1:] in out


def test_demo_accepts_a_urdf_path(capsys):
    assert main(["demo", "--robot", str(bundled_robot_path("thesis_2link"))]) == 0
    assert "nv = 2" in capsys.readouterr().out


def test_robots_lists_every_name(capsys):
    assert main(["robots"]) == 0
    assert capsys.readouterr().out.split() == mmac.available_robots()


def test_unknown_robot_is_one_line_error_listing_names(capsys):
    assert main(["demo", "--robot", "no_such_arm"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing printed before the error
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("mmac: error: unknown robot 'no_such_arm'")
    assert "Traceback" not in captured.err
    for name in mmac.available_robots():
        assert name in lines[0]


def test_locking_an_unknown_joint_is_an_mmac_error(capsys):
    assert main(["demo", "--lock", "no_such_joint"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mmac: error: ") and "no_such_joint" in err


def test_missing_urdf_file_is_an_mmac_error(tmp_path, capsys):
    assert main(["demo", "--robot", str(tmp_path / "missing.urdf")]) == 2
    assert "no such URDF file" in capsys.readouterr().err


def test_usage_errors_exit_2():
    with pytest.raises(SystemExit) as info:
        main([])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main(["no-such-command"])
    assert info.value.code == 2


def test_every_command_has_help(capsys):
    assert set(COMMANDS) >= {"thesis", "run", "replay", "check-bounds", "demo", "robots"}
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_bundled_urdf_ships_with_the_package():
    path = bundled_robot_path("thesis_2link")
    assert path.is_file()
    if os.environ.get("MMAC_EXPECT_INSTALLED") == "1":  # set by .ci/run
        site = Path(sysconfig.get_paths()["purelib"]).resolve()
        assert site in Path(mmac.__file__).resolve().parents, mmac.__file__
        assert site in path.resolve().parents, path


# ====================================================================== mmac thesis
def test_thesis_writes_every_artifact(tmp_path, capsys):
    """The main job, short: claims table printed and saved, Figs 3.1-4.10, results, replay pages."""
    out = tmp_path / "out"
    assert main(["thesis", "--t-final", "0.6", "--dt", "0.005", "--jobs", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "claims reproduced" in printed and "Case III settles on controller 2" in printed
    assert "verdict" in printed and "NOT reproduced" in printed
    saved = json.loads((out / "claims.json").read_text())
    assert saved["total"] == 19 and saved["settings"]["t_final"] == 0.6
    assert [c["key"] for c in saved["claims"]] == [c.key for c in th.claims(
        {k: mmac.load_result(out / f"case_{k[0]}_{k[1]}") for k in th.RUNS})]
    assert f"{saved['reproduced']} of 19 claims reproduced" in printed
    md = (out / "claims.md").read_text()
    assert "| claim | source | thesis | ours | criterion | verdict |" in md
    for c in saved["claims"]:
        assert c["claim"] in md and c["claim"] in printed
    for case, scheme in th.RUNS:
        res = mmac.load_result(out / f"case_{case}_{scheme}")
        assert res.complete and res.info["case"] == case and res.info["scheme"] == scheme
        assert res.t[-1] == pytest.approx(0.6)
        assert (out / f"case_{case}_{scheme}.html").read_text().lstrip().lower().startswith("<!doctype html")
    for f in THESIS_FIGURES:
        assert (out / "figures" / f.filename).read_bytes()[:8] == PNG


def test_thesis_single_case(tmp_path, capsys):
    assert main(["thesis", "--case", "I", "--t-final", "0.6", "--dt", "0.005", "--out", str(tmp_path), "--no-replay"]) == 0
    printed = capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == ["case_I_multiple.npz", "case_I_single.npz"]
    figures = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert figures == sorted([f"figure_{n}.png" for n in ("3_1", "3_2", "3_3", "4_1", "4_2", "4_3", "4_4")] + [
        f"{k}.png" for k in ("tracking_I_single", "torque_I_single", "tracking_I_multiple", "torque_I_multiple",
                             "costs_I", "overlay_I")])
    keys = [c["key"] for c in json.loads((tmp_path / "claims.json").read_text())["claims"]]
    assert "ch4_I_switch" in keys and "ch3_I_convergence" in keys
    assert not [k for k in keys if "II" in k]  # no claim needs a run that was not made
    assert "Case II" not in printed.split("\n\n", 1)[1].split("claims reproduced")[0]
    assert not list(tmp_path.glob("*.html"))


def test_thesis_scheme_filter(tmp_path, capsys):
    assert main(["thesis", "--case", "III", "II", "--scheme", "multiple", "--t-final", "0.6", "--dt", "0.005",
                 "--out", str(tmp_path), "--no-replay", "--jobs", "2"]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == ["case_III_multiple.npz", "case_II_multiple.npz"]
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(
        [f"figure_4_{k}.png" for k in (10, 5, 6, 7, 8, 9)]
        + [f"{kind}_{case}{scheme}.png" for case in ("II", "III")
           for kind, scheme in (("tracking", "_multiple"), ("torque", "_multiple"), ("costs", ""))])


@pytest.mark.parametrize("argv, needles", [
    (["--case", "IV"], ["unknown case 'IV'", "did you mean", "valid: I, II, III, all"]),
    (["--case", "i"], ["unknown case 'i' (did you mean 'I'?)"]),
    (["--scheme", "multi"], ["unknown scheme 'multi' (did you mean 'multiple'?)"]),
    (["--case", "I", "--scheme", "single", "multiple", "sngle"], ["did you mean 'single'?"]),
    # found by the command-line fuzz: these were a ZeroDivisionError and a ValueError
    (["--case", "I", "--scheme", "single", "--dt", "0"], ["dt: expected a number > 0, got 0.0"]),
    (["--case", "I", "--scheme", "single", "--dt", "nan"], ["dt: expected a number > 0, got the non-finite value nan"]),
    (["--case", "I", "--scheme", "single", "--t-final", "1e-9"], ["t_final: expected between one and 2^62 control periods"]),
])
def test_thesis_unknown_names(tmp_path, capsys, argv, needles):
    assert main(["thesis", *argv, "--out", str(tmp_path)]) == 2
    one_line_error(capsys, *needles)
    assert not any(tmp_path.iterdir())


def test_thesis_never_overwrites_without_force(tmp_path, capsys):
    args = ["thesis", "--case", "III", "--t-final", "0.55", "--dt", "0.005", "--out", str(tmp_path), "--no-replay"]
    assert main(args) == 0
    stamp = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(args) == 2
    line = one_line_error(capsys, "exists", "refusing to overwrite", "--force")
    assert str(tmp_path / "claims.json") in line
    assert {p: p.stat().st_mtime_ns for p in stamp} == stamp  # nothing touched
    assert main([*args, "--force"]) == 0


def test_thesis_refuses_before_simulating(tmp_path, capsys, monkeypatch):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "figure_4_9.png").write_bytes(b"mine")
    monkeypatch.setattr(th, "reproduce", lambda **kw: pytest.fail("simulated before checking the outputs"))
    assert main(["thesis", "--case", "III", "--out", str(tmp_path)]) == 2
    one_line_error(capsys, str(tmp_path / "figures" / "figure_4_9.png"))
    assert (tmp_path / "figures" / "figure_4_9.png").read_bytes() == b"mine"


@pytest.mark.parametrize("jobs", [1, 2])
def test_reproduce_progress_hook(jobs):
    seen = []
    _, runs = th.reproduce(t_final=0.1, dt=0.01, jobs=jobs, cases=("I",), progress=lambda d, t: seen.append((d, t)))
    assert set(runs) == {("I", "single"), ("I", "multiple")}
    assert seen and all(t == pytest.approx(0.2) for _, t in seen)
    assert seen[-1][0] == pytest.approx(0.2)
    assert all(b >= a - 1e-12 for (a, _), (b, _) in itertools.pairwise(seen))


def test_simulate_progress_hook():
    calls = []
    th.run("I", "single", t_final=0.5, dt=0.001, progress=lambda t, T: calls.append((t, T)))
    assert 95 <= len(calls) <= 110 and calls[0][0] == 0.0 and calls[-1] == (pytest.approx(0.5), pytest.approx(0.5))


def test_progress_bar_lines_and_terminal():
    log = io.StringIO()
    bar = ProgressBar("simulating", stream=log, delay=0.0)
    for k in range(101):
        bar(0.2 * k, 20.0)
    bar.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 11 and lines[0].startswith("simulating [") and "100%" in lines[-1] and "20/20 s simulated" in lines[-1]

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    bar = ProgressBar("x", stream=tty, delay=0.0, min_interval=0.0)
    bar(1.0, 2.0)
    bar(2.0, 2.0)
    bar.close()
    assert tty.getvalue().count("\r") == 2 and tty.getvalue().endswith("100%  2/2 s simulated, 0 s\n")
    counts = io.StringIO()  # a sweep's runs: 1000 runs in full, not 1e+03
    bar = ProgressBar("sweep", unit="runs", stream=counts, delay=0.0)
    bar(1000, 1000)
    assert "1000/1000 runs" in counts.getvalue()
    assert "3600/3600 s simulated" in ProgressBar("x")._line(1.0, 3600.0, 3600.0, 0.0)
    assert "0.125/2.5 s simulated" in ProgressBar("x")._line(0.05, 0.125, 2.5, 0.0)
    quiet = io.StringIO()
    bar = ProgressBar("x", stream=quiet, delay=60.0)
    bar(1.0, 1.0)
    assert quiet.getvalue() == ""  # a short job stays quiet


# ====================================================================== mmac run
def test_run_thesis_config_round_trip(tmp_path, capsys):
    """`mmac run` writes the result, figures and replay; the result reloads into equal arrays."""
    from mmac.config import load_config

    assert main(["run", str(EXAMPLES / "thesis_2link.toml"), "--t-final", "0.6", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "N = 3 model(s)" in printed and "switches: 1 → 3 at 0.500 s" in printed
    name = "thesis_case_I"
    back = mmac.load_result(tmp_path / f"{name}.npz")
    ref = load_config(EXAMPLES / "thesis_2link.toml", t_final=0.6).simulate()
    for key in ARRAYS:
        a, b = getattr(back, key), getattr(ref, key)
        assert a.shape == b.shape and a.dtype == b.dtype, key
        np.testing.assert_array_equal(a, b, err_msg=key)
    assert back.switches == ref.switches
    assert back.info["name"] == name and back.info["models"] == ["model 1", "model 2", "model 3"]
    for kind in ("tracking", "theta", "theta_D_C", "switching"):
        assert (tmp_path / f"{name}_{kind}.png").read_bytes()[:8] == PNG
    assert (tmp_path / f"{name}.html").stat().st_size > 1000


@pytest.mark.parametrize("config, nv", [("panda", 7), ("ur5", 6)])
def test_run_arm_configs(tmp_path, capsys, config, nv):
    assert main(["run", str(EXAMPLES / f"{config}.toml"), "--t-final", "0.2", "--dt", "0.002", "--out", str(tmp_path),
                 "--no-replay", "--no-progress"]) == 0
    (npz,) = tmp_path.glob("*.npz")
    res = mmac.load_result(npz)
    assert res.complete and res.q.shape == (101, nv) and res.J.shape == (101, 3)
    assert np.all(np.isfinite(res.V)) and np.max(np.diff(res.V, axis=0)) <= 1e-9 * np.abs(res.V).max()  # Lemma 4.1
    assert len(list(tmp_path.glob("*.png"))) == 7  # tracking, joints, torque, theta, theta_D_C, switching, costs
    assert "switches:" in capsys.readouterr().out


BAD = {
    "unknown key": ('[[models]]\nthetaa = 1\n', ["unknown key 'models[0].thetaa'", "did you mean 'theta'?"]),
    "unknown model gain": ('[[models]]\ngains = {K0x = 2.0}\n', ["unknown key 'models[0].gains.K0x'", "did you mean 'K0'?"]),
    "wrong shape": ('[trajectory]\nkind = "set-point"\nq_d = [1.0, 2.0, 3.0]\n',
                    ["trajectory.q_d: expected shape (2,), got shape (3,)"]),
    "missing key": ('[trajectory]\nkind = "set-point"\n', ["missing required key 'trajectory.q_d'"]),
    "unknown kind": ('[trajectory]\nkind = "setpoint"\nq_d = [1.0, 2.0]\n', ["did you mean 'set-point'?"]),
    "unknown robot": ('[arm]\nrobot = "ur6"\n', ["arm.robot: unknown robot 'ur6'", "did you mean"]),
    "not toml": ("t_final = \n", ["not valid TOML"]),
}
BASE = """t_final = 0.2
[arm]
robot = "thesis_2link"
[parametrization]
preset = "thesis"
[trajectory]
kind = "set-point"
q_d = ["pi", "pi/2"]
[[models]]
"""


def _bad_config(tmp_path, what: str) -> Path:
    """BASE with one mistake: the snippet's tables replace BASE's."""
    from mmac.config_values import tomllib

    snippet = BAD[what][0]
    path = tmp_path / "bad.toml"
    if what == "not toml":
        path.write_text(snippet)
        return path
    base = tomllib.loads(BASE)
    base["models"] = [{}]
    extra = tomllib.loads(snippet)
    base.update(extra)
    path.write_text(_dump(base))
    return path


def _dump(data: dict) -> str:
    """A minimal TOML writer for the test configs (tables, arrays of tables, scalars, lists)."""
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, (dict, list)) or
             (isinstance(v, list) and not all(isinstance(x, dict) for x in v))]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += [f"[{k}]"] + [f"{a} = {value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                lines += [f"[[{k}]]"] + [f"{a} = {value(b)}" for a, b in x.items()]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("what", sorted(BAD))
def test_run_rejects_bad_configs_clearly(tmp_path, capsys, what):
    path = _bad_config(tmp_path, what)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    one_line_error(capsys, str(path), *BAD[what][1])
    assert not out.exists()


def test_run_base_config_is_valid(tmp_path, capsys):
    (tmp_path / "ok.toml").write_text(BASE)
    assert main(["run", str(tmp_path / "ok.toml"), "--out", str(tmp_path), "--no-replay"]) == 0
    assert (tmp_path / "ok.npz").is_file() and (tmp_path / "ok_tracking.png").is_file()
    assert not (tmp_path / "ok_switching.png").exists()  # one model


def test_run_missing_config(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    one_line_error(capsys, "nope.toml: no such config file")


def test_run_never_overwrites_without_force(tmp_path, capsys):
    (tmp_path / "ok.toml").write_text(BASE)
    args = ["run", str(tmp_path / "ok.toml"), "--out", str(tmp_path), "--no-replay"]
    assert main(args) == 0
    before = (tmp_path / "ok.npz").read_bytes()
    capsys.readouterr()
    assert main([*args, "--t-final", "0.1"]) == 2
    one_line_error(capsys, f"{tmp_path / 'ok.npz'} exists", "--force")
    assert (tmp_path / "ok.npz").read_bytes() == before
    assert main([*args, "--t-final", "0.1", "--force"]) == 0
    assert mmac.load_result(tmp_path / "ok").t[-1] == pytest.approx(0.1)


# ====================================================================== mmac check-bounds
@pytest.mark.parametrize("config", ["thesis_2link", "panda", "ur5"])
def test_check_bounds_of_the_example_configs(capsys, config):
    assert main(["check-bounds", str(EXAMPLES / f"{config}.toml"), "--samples", "200"]) == 0
    assert "CERTIFIED" in capsys.readouterr().out


def test_check_bounds_for_a_robot(capsys):
    lo, hi = th.THETA_D_BOUNDS
    assert main(["check-bounds", "--robot", "thesis_2link", "--lo", *map(str, lo), "--hi", *map(str, hi),
                 "--samples", "300"]) == 0
    out = capsys.readouterr().out
    assert "theta_D1 ∈ [0.28, 0.55]" in out and "CERTIFIED" in out
    # θ_D = (0.01, 0.01, 0.0125): D̂ = [[θ1 + 2θ3 c, θ2 + θ3 c], [θ2 + θ3 c, θ2]] is singular at some q
    assert main(["check-bounds", "--robot", "thesis_2link", "--lo", "0.01", "0.01", "0.0085",
                 "--hi", "0.55", "0.041", "0.0125", "--samples", "300"]) == 1
    assert "VIOLATED" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needles", [
    (["--robot", "thesis_2link", "--lo", "0.1", "0.2", "--hi", "1", "1", "1"],
     ["--lo (θ_D: theta_D1, theta_D2, theta_D3): expected shape (3,)"]),
    (["--robot", "thesis_2link"], ["give a CONFIG.toml, or --robot NAME with --lo and --hi"]),
    ([], ["give a CONFIG.toml"]),
    ([str(EXAMPLES / "panda.toml"), "--robot", "panda"], ["not both"]),
    (["--robot", "pandaa", "--lo", "1", "--hi", "2"], ["unknown robot 'pandaa'", "did you mean 'panda'?"]),
    (["--robot", "thesis_2link", "--relative", "0.1", "--lo", "1"], ["give --relative or --lo and --hi, not both"]),
    (["--robot", "thesis_2link", "--relative", "-0.1"], ["--relative"]),
])
def test_check_bounds_errors(capsys, argv, needles):
    assert main(["check-bounds", *argv]) == 2
    one_line_error(capsys, *needles)


def test_check_bounds_relative_to_the_urdf(capsys):
    """--relative R checks θ_D* ± R|θ_D*| (a UR10's 34 numbers each for --lo and --hi were
    what a new user had to type), and says what it checks before the seconds it takes."""
    par = th.parametrization(mmac.load_robot("thesis_2link"))
    assert main(["check-bounds", "--robot", "thesis_2link", "--relative", "0.1", "--samples", "200"]) == 0
    out = capsys.readouterr().out
    lo, hi = 0.9 * par.theta_D[0], 1.1 * par.theta_D[0]
    assert f"theta_D1 ∈ [{lo:.6g}, {hi:.6g}]" in out and "checking D̂(q, θ_D) ≻ 0 over the box (3 interval(s))" in out
    assert "CERTIFIED" in out


def test_check_bounds_reports_on_a_config_whose_box_fails(tmp_path, capsys):
    """`mmac check-bounds CONFIG.toml` with a failing box stopped while building the
    controller (exit 2), telling the user to run mmac check-bounds; it reports VIOLATED
    with the worst q and vertex (exit 1), and mmac run's refusal names the TOML keys."""
    text = (EXAMPLES / "thesis_2link.toml").read_text()
    start = text.index("[bounds.theta_D]")
    end = text.index("\n[", start + 1)
    bad = text[:start] + "[bounds.theta_D]\nlower = [0.1, 0.0, 0.0]\nupper = [0.6, 0.05, 0.05]\n" + text[end:]
    (tmp_path / "bad.toml").write_text(bad)
    assert main(["check-bounds", str(tmp_path / "bad.toml"), "--samples", "200"]) == 1
    out = capsys.readouterr().out
    assert "VIOLATED" in out and "min λ_min(D̂) = -0.05" in out
    assert main(["run", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o"), "--no-progress", "--no-replay"]) == 2
    one_line_error(capsys, "fail Assumption 3.1", "[controller] certify = false", "[bounds.theta_D] physical = true")


def test_check_bounds_config_without_box(tmp_path, capsys):
    (tmp_path / "ok.toml").write_text(BASE)
    assert main(["check-bounds", str(tmp_path / "ok.toml")]) == 2
    one_line_error(capsys, "no bounds.theta_D to check")


# ====================================================================== mmac replay
@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "case_I_single"
    th.run("I", "single", t_final=0.3, dt=0.01, save_path=path)
    return path


def test_replay_html(saved_run, tmp_path, capsys):
    page = tmp_path / "page.html"
    assert main(["replay", str(saved_run.with_suffix(".npz")), "--html", str(page)]) == 0
    assert f"wrote {page}" in capsys.readouterr().out
    assert page.read_text().lstrip().lower().startswith("<!doctype html")
    assert main(["replay", str(saved_run.with_suffix(".npz")), "--html", str(page)]) == 2
    one_line_error(capsys, f"{page} exists", "--force", "or choose another --html file")  # (not "output folder")
    assert main(["replay", str(saved_run.with_suffix(".npz")), "--html", str(page), "--force"]) == 0


def test_replay_default_page_next_to_the_result(saved_run, capsys):
    default = saved_run.with_name(saved_run.name + ".html")
    default.unlink(missing_ok=True)
    assert main(["replay", str(saved_run.with_suffix(".json"))]) == 0
    assert default.is_file()


def test_replay_live_serves(saved_run, capsys, monkeypatch):
    import mmac.replay

    calls = []
    monkeypatch.setattr(mmac.replay, "serve", lambda res, **kw: calls.append((res, kw)) or "http://127.0.0.1:7000/static/")
    assert main(["replay", str(saved_run), "--live", "--loop", "--fps", "20"]) == 0
    (res, kw), = calls
    assert res.t[-1] == pytest.approx(0.3)
    assert kw == {"fps": 20, "loop": True, "open_browser": False, "host": "127.0.0.1", "allow_outside_meshes": False}
    calls.clear()
    assert main(["replay", str(saved_run), "--live", "--host", "0.0.0.0", "--allow-outside-meshes"]) == 0
    assert calls[0][1]["host"] == "0.0.0.0" and calls[0][1]["allow_outside_meshes"] is True


def test_replay_missing_result(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nothing.npz")]) == 2
    one_line_error(capsys, "no such result file")
    with pytest.raises(SystemExit):
        main(["replay", str(tmp_path / "x.npz"), "--html", "a.html", "--live"])  # one or the other


def test_bundled_configs_use_only_valid_keys():
    """Every example config loads (its keys, shapes and names are all valid)."""
    from mmac.config import load_config

    for path in sorted(EXAMPLES.glob("*.toml")):
        load_config(path, t_final=0.01)


def test_a_reader_that_closes_the_pipe_ends_the_command_quietly():
    """`mmac robots | head -1` printed a BrokenPipeError traceback (a new user's report):
    the reader is gone before the command writes (its end of the pipe closed at once), and
    the command ends with 141, as a shell reports SIGPIPE, and nothing on stderr."""
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "mmac.cli", "robots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141
    assert err == "", err


def test_run_header_of_a_law_without_models(tmp_path, capsys):
    """`mmac run` of a pd-gravity config printed "N = 0 model(s) (model 1)"."""
    cfg = tmp_path / "pd.toml"
    cfg.write_text('name = "pd"\nt_final = 0.01\n[arm]\nrobot = "thesis_2link"\n[parametrization]\npreset = "thesis"\n'
                   '[trajectory]\nkind = "set-point"\nq_d = [0.5, 0.5]\n[controller]\nkind = "pd-gravity"\nKp = 80.0\nKd = 10.0\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "out"), "--no-progress", "--no-replay"]) == 0
    out = capsys.readouterr().out
    assert "PDPlusGravity, no adaptive model" in out and "N = 0" not in out


def test_robots_lists_every_example_robot_data_urdf_and_whether_it_loads(capsys):
    """A new user could not find example-robot-data's other URDFs (loadable by path only):
    `mmac robots --urdfs` lists them under their folder, `--check` says which load."""
    assert main(["robots", "--urdfs", "--check"]) == 0
    out = capsys.readouterr().out
    assert "ur_description/urdf/ur5_robot.urdf: loads, nv = 6" in out
    assert "tiago_description/robots/tiago_dual.urdf: refused: 101 moving joints" in out
    assert main(["robots", "--check"]) == 2
    one_line_error(capsys, "--check checks the files of --urdfs")
