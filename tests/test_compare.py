"""mmac compare: the per-phase metrics, the scenarios, and the command's artifacts."""

import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import mmac
from mmac import compare
from mmac.cli import main
from mmac.errors import ConfigurationError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENARIOS = Path(__file__).resolve().parents[1] / "examples" / "compare"


def _result(t, e, u=None):
    u = np.ones_like(e) if u is None else u
    return mmac.SimulationResult(t=t, q=np.zeros_like(e), dq=np.zeros_like(e), e=e, u=u, sigma=np.zeros(t.size, int))


def test_phase_metrics_definitions():
    t = np.linspace(0.0, 2.0, 2001)
    e = np.zeros((t.size, 2))
    e[:, 0] = np.where(t < 1.0, 0.5 * np.exp(-5 * t), 0.3 * np.exp(-5 * (t - 1.0)))  # a jump at the event t = 1
    e[:, 1] = 0.01
    u = np.column_stack([np.full(t.size, 3.0), np.full(t.size, 4.0)])
    res = _result(t, e, u)
    rows = compare.phase_metrics(res, events=[{"t": 1.0}], tol=0.05, mass=np.where(t < 1.0, 1.0, 2.5), mass_truth=[0.0, 1.5])
    assert [(r["t0"], r["t1"]) for r in rows] == [(0.0, 1.0), (1.0, 2.0)]
    first = t < 1.0
    assert rows[0]["rms_e"] == pytest.approx(np.sqrt(np.mean(np.sum(e[first] ** 2, axis=1))))
    assert rows[0]["peak_e"] == pytest.approx(np.linalg.norm(e[0]))
    assert rows[1]["peak_e"] == pytest.approx(np.hypot(0.3, 0.01), rel=1e-9)
    # recovery: from the phase start until max |e_j| ≤ tol to its end: 0.3 e^{-5 s} = 0.05 at s = ln(6)/5
    assert rows[1]["recovery_time"] == pytest.approx(np.log(6) / 5, abs=2e-3)
    assert rows[0]["recovery_time"] == pytest.approx(np.log(10) / 5, abs=2e-3)
    assert all(r["rms_u"] == pytest.approx(5.0) for r in rows)
    assert rows[0]["mass_error_end"] == pytest.approx(1.0) and rows[1]["mass_error_end"] == pytest.approx(1.0)
    # without events: one phase; an error never below tol: no recovery within the run
    (only,) = compare.phase_metrics(_result(t, np.ones((t.size, 2))), tol=0.05)
    assert only["recovery_time"] is None and only["mass_error_end"] is None
    # the events the result recorded itself are used when none are given
    res.info["events"] = [{"t": 0.5}, {"t": 1.5}]
    assert len(compare.phase_metrics(res)) == 3
    with pytest.raises(ConfigurationError, match="mass_truth"):
        compare.phase_metrics(res, mass=np.zeros(t.size), mass_truth=[1.0])


def test_period_rms_of_a_sinusoid():
    t = np.arange(0.0, 10.0 + 1e-9, 1e-3)
    e = np.column_stack([0.2 * np.sin(2 * np.pi * t / 5), 0.1 * np.cos(2 * np.pi * t / 5)])
    v = compare.period_rms(_result(t, e), 5.0)
    assert v.shape == (2, 2)
    np.testing.assert_allclose(v, [[0.2 / np.sqrt(2), 0.1 / np.sqrt(2)]] * 2, rtol=1e-3)


def test_a_run_shorter_than_one_period_says_so_instead_of_an_empty_table():
    t = np.arange(0.0, 3.0 + 1e-9, 1e-3)
    e = np.column_stack([np.sin(t), np.cos(t)])
    c = compare.Comparison(name="short", period=2 * np.pi)
    c.metrics["a"] = compare.phase_metrics(_result(t, e))
    c.periods["a"] = compare.period_rms(_result(t, e), c.period)
    assert c.periods["a"].shape == (0, 2)
    text = compare.markdown(c)
    assert "shorter than one period: no per-period errors" in text and "| controller |  |" not in text


def test_a_run_stopped_early_has_dashes_for_the_periods_it_did_not_reach():
    """Ciliz–Narendra stopped at 4 ms in thesis Case II's comparison: its row of the period
    table was "| ciliz-narendra |  |", one empty cell beside three columns."""
    t = np.arange(0.0, 10.0 + 1e-9, 1e-3)
    e = np.column_stack([np.sin(t), np.cos(t)])
    c = compare.Comparison(name="two", period=2.0)
    for n, upto in (("whole", t.size), ("stopped", 2500)):
        c.metrics[n] = compare.phase_metrics(_result(t[:upto], e[:upto]))
        c.periods[n] = compare.period_rms(_result(t[:upto], e[:upto]), c.period)
    assert c.periods["whole"].shape[0] == 5 and c.periods["stopped"].shape[0] == 1
    text = compare.markdown(c)
    periods = [line for line in text.splitlines() if line.startswith("| stopped |") and line.count("|") == 7]
    assert periods and periods[0].endswith("| — | — | — | — |"), text


def test_case_ii_scenario_is_the_thesis_run():
    data = tomllib.loads((SCENARIOS / "thesis_case_ii.toml").read_text())
    c = compare.compare(data, controllers=["multiple", "single"], t_final=0.3)
    for scheme in ("multiple", "single"):
        ref = mmac.thesis.run("II", scheme, t_final=0.3)
        np.testing.assert_allclose(c.results[scheme].q, ref.q, rtol=0, atol=1e-12)
    assert list(c.results) == ["multiple", "single"]


def test_unknown_or_unmet_controller_is_named():
    data = tomllib.loads((SCENARIOS / "thesis_case_i.toml").read_text())
    with pytest.raises(ConfigurationError, match="nominal"):
        compare.compare(data, controllers=["nominall"], t_final=0.01)
    data["models"] = data["models"][:1]
    assert "multiple" not in compare.available_controllers(data)
    with pytest.raises(ConfigurationError, match="two or more"):
        compare.compare(data, controllers=["multiple"], t_final=0.01)


@pytest.mark.parametrize("controllers", [3, "single", [], [None], [["single"]], ("single", "a/b")])
def test_controllers_must_be_a_list_of_known_names(controllers, tmp_path):
    """Not a list (an int raised TypeError, a string was split into letters), empty ("no controller
    could be built: " and nothing), or a name that is no controller (planned_paths planned it)."""
    data = tomllib.loads((SCENARIOS / "thesis_case_i.toml").read_text())
    for call in (lambda: compare.planned_paths(data, tmp_path, controllers),
                 lambda: compare.compare(data, controllers=controllers, t_final=0.01)):
        with pytest.raises(ConfigurationError, match="^controllers: "):
            call()


def test_an_unmet_controller_names_the_scenario():
    data = tomllib.loads((SCENARIOS / "thesis_case_i.toml").read_text())
    data["models"] = 3
    with pytest.raises(ConfigurationError, match=r"^<config>: controller 'single': .*\[\[models\]\]"):
        compare.compare(data, controllers=["single"], t_final=0.01)
    with pytest.raises(ConfigurationError, match="^source: expected the path of a TOML run configuration"):
        compare.compare(3)  # (TypeError from pathlib)


@pytest.mark.parametrize("tol", [float("nan"), 0.0, -1.0, float("inf"), "x"])
def test_a_bad_tolerance_is_refused_before_any_run(tol):
    """(--tol nan was refused by the metrics of the first run, after it had run: minutes of a 20 s scenario.)"""
    data = tomllib.loads((SCENARIOS / "thesis_case_i.toml").read_text())
    ran = []
    with pytest.raises(ConfigurationError, match="^tol: expected a number > 0"):
        compare.compare(data, controllers=["single"], t_final=0.004, tol=tol, progress=lambda *a: ran.append(a))
    assert ran == []


@pytest.mark.parametrize("key, value", [("t_final", -1.0), ("t_final", float("nan")), ("dt", 0.0)])
def test_a_bad_horizon_override_is_one_error(key, value):
    """A bad --t-final or --dt was refused by each controller's build, so the error came once
    per controller (9 times); it is refused once, naming the option, before any build."""
    data = tomllib.loads((SCENARIOS / "thesis_case_i.toml").read_text())
    with pytest.raises(ConfigurationError) as info:
        compare.compare(data, **{key: value})
    assert str(info.value).startswith(f"{key} (--{key.replace('_', '-')}): expected a number > 0")
    assert str(info.value).count("expected") == 1


def test_payload_truth_reads_masses_and_times_written_as_arithmetic():
    """A plant mass or an event time such as "3/2" is valid in a run configuration; the
    payload truth per phase summed the raw strings (TypeError) and float()-ed "1/500" (ValueError)."""
    data = tomllib.loads((SCENARIOS / "ur5_pick_place.toml").read_text())
    data["plant"]["events"][0].update(t="1/500", payload={**data["plant"]["events"][0]["payload"], "mass": "3/2"})
    data["plant"]["events"][1]["t"] = "7/1000"
    data["bounds"] = {}  # (the payload box's certificate is not under test: 5-10 s of the UR5's)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = compare.compare(data, controllers=["single"], t_final=0.01)
    assert c.mass_truth == [0.0, 1.5, 0.0]
    assert [(round(r["t0"], 9), round(r["t1"], 9)) for r in c.metrics["single"]] == [(0.0, 0.002), (0.002, 0.007), (0.007, 0.01)]


def test_the_controllers_of_a_comparison_share_one_certified_build():
    from mmac import certificate

    path = SCENARIOS / "thesis_case_i.toml"
    for source in (tomllib.loads(path.read_text()), path):  # (a file is checked as a whole first: the same build)
        certificate.cache_clear()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (the models' θ_D(0) clipped into the box)
            compare.compare(source, controllers=["single", "multiple"], t_final=0.004)
        assert certificate.cache_info().misses == 1, source


def test_payload_scenario_reports_the_mass_estimate(tmp_path):
    """The UR5 pick-and-place without its events (until plant events exist, the payload is held from 0)."""
    data = tomllib.loads((SCENARIOS / "ur5_pick_place.toml").read_text())
    events = data["plant"].pop("events")
    data["plant"]["payload"] = events[0]["payload"]
    c = compare.compare(data, t_final=0.05)
    assert {"single", "multiple", "nominal"} <= set(c.results)
    assert c.mass_truth == [1.5]
    for n in ("single", "multiple"):
        m = compare.payload_mass_estimate(c.results[n], c.runs[n].par)
        assert m[0] == pytest.approx({"single": 0.0, "multiple": 0.0}[n], abs=1e-9) or c.results[n].sigma[0] == 1
        assert c.metrics[n][0]["mass_error_end"] == pytest.approx(m[-1] - 1.5)
    assert c.metrics["nominal"][0]["mass_error_end"] is None
    written = compare.write_comparison(c, tmp_path, replay=False)
    assert (tmp_path / "compare_payload.png") in written


def test_mmac_compare_writes_every_artifact(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", str(SCENARIOS / "thesis_case_i.toml"), "--t-final", "0.2", "--controllers", "single,multiple,nominal",
                 "--out", str(out), "--no-progress"])
    assert code == 0
    names = ("single", "multiple", "nominal")
    expected = {"compare.json", "compare.md", "compare_e.png", "compare_u.png", "compare_q.png",
                *(f"{n}{ext}" for n in names for ext in (".npz", ".json", ".html"))}
    assert expected <= {p.name for p in out.iterdir()}
    for p in out.iterdir():
        assert p.stat().st_size > 0
    doc = json.loads((out / "compare.json").read_text())
    assert doc["controllers"] == list(names)
    assert all(len(doc["metrics"][n]) == 1 for n in names)
    md = (out / "compare.md").read_text()
    assert all(f"| {n} | 1 |" in md for n in names)
    back = mmac.load_result(out / "multiple")
    assert back.n_models == 3
    # a second run into the same folder is refused without --force, before any run
    capsys.readouterr()
    assert main(["compare", str(SCENARIOS / "thesis_case_i.toml"), "--t-final", "0.2", "--controllers", "single",
                 "--out", str(out), "--no-progress"]) != 0
    captured = capsys.readouterr()
    assert "exists" in captured.err and "| single |" not in captured.out


def test_a_diverging_controller_is_kept_up_to_its_divergence(tmp_path):
    """One controller that diverges does not stop `mmac compare`: its row holds the partial
    run's metrics, and compare.md says where it stopped."""
    import mmac.compare as cmp

    data = {"t_final": 0.3, "arm": {"robot": "thesis_2link"}, "parametrization": {"preset": "thesis"},
            "initial": {"q": ["pi/6", "pi/3"], "dq": ["pi/4", "pi/4"]}, "trajectory": {"kind": "set-point", "q_d": ["pi", "pi/2"]},
            "bounds": {"theta_D": {"lower": [0.28, 0.0125, 0.0085], "upper": [0.55, 0.0410, 0.0125]}},
            "models": [{"theta": [0.3, 0.01, 0.01, 10, 1], "s_hat": [1.0, 1.0]}],
            "gains": {"K0": 1e4}}  # a predictor gain that blows the loop up at its first step
    c = cmp.compare(data, controllers=["single", "nominal"])
    assert "single" in c.failed and "nominal" not in c.failed
    assert c.results["single"].t.size >= 1 and not c.results["single"].complete
    cmp.write_comparison(c, tmp_path, replay=False)
    assert "Stopped" in (tmp_path / "compare.md").read_text()


def test_the_command_line_builds_the_scenario_once(tmp_path, monkeypatch, capsys):
    """mmac compare checked its files on one build of the scenario and ran on another: the
    UR5 pick-and-place loaded its arm and certified its payload box twice, about 5 s more."""
    import mmac.config
    from mmac.cli import main

    loads = []
    real = mmac.config.load_robot
    monkeypatch.setattr(mmac.config, "load_robot", lambda *a, **k: loads.append(a) or real(*a, **k))
    assert main(["compare", str(SCENARIOS / "thesis_case_i.toml"), "--controllers", "single,multiple", "--t-final",
                 "0.01", "--out", str(tmp_path), "--no-replay", "--no-progress"]) == 0
    assert len(loads) == 1, loads
