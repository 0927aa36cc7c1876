"""mmac sweep: sweep files, runs on dask.distributed, the Parquet rows, resuming, the report."""

from __future__ import annotations

import copy
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask.distributed")
pytest.importorskip("pyarrow")

from mmac.cli import main
from mmac.config import parse_config
from mmac.errors import ConfigurationError, MmacError
from mmac.sweep_report import compare_pair, report, wilson_interval
from mmac.sweep_spec import parse_sweep
from mmac.sweeps import METRICS, WORKER_CACHE, read_rows, run_metrics, sweep, worker_builds

BASE = {
    "t_final": 0.3,
    "arm": {"robot": "thesis_2link"},
    "parametrization": {"preset": "thesis"},
    "initial": {"q": ["pi/6", "pi/3"], "dq": ["pi/4", "pi/4"]},
    "trajectory": {"kind": "set-point", "q_d": ["pi", "pi/2"]},
    "gains": {"Lambda": 1.0, "K0": 1.0, "Lambda1": 0.8, "Gamma": 10.0, "Gamma_D": 0.1, "Gamma_C": 0.1},
    "switching": {"lam": 0.5, "T_min": 0.1},
    "bounds": {"theta_D": {"lower": [0.28, 0.0125, 0.0085], "upper": [0.55, 0.0410, 0.0125]}},
    "models": [{"theta": "true", "theta_D": "true", "s_hat": [1, 1]}, {"theta": "true"}, {"theta": "true"}],
}
SWEEP = {
    "name": "small",
    "base": BASE,
    "seed": 11,
    "draws": 4,
    "random": {"models[*].theta": {"scale": [0.5, 1.5]},
               "models[*].theta_D": {"scale": [0.5, 1.5], "clip": "bounds"}},
    "schemes": {"single": {"models": [0]}, "multiple": {}},
}
VALUE_COLUMNS = None  # every column but the wall time


def _sweep(**changes) -> dict:
    data = copy.deepcopy(SWEEP)
    data.update(changes)
    return data


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of two in-process workers listening on TCP: its address is passed as
    --scheduler / scheduler= (also from another process)."""
    from dask.distributed import LocalCluster

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://", dashboard_address=":0",
                         silence_logs=40)
    yield c.scheduler_address
    c.close()


def _values(rows: dict) -> dict:
    return {k: v for k, v in rows.items() if k != "elapsed_s"}


def _assert_same_rows(a: dict, b: dict) -> None:
    a, b = _values(a), _values(b)
    assert sorted(a) == sorted(b)
    for k in a:
        if a[k].dtype == object:
            assert list(a[k]) == list(b[k]), k
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def _pairs(rows: dict) -> list:
    return list(zip(rows["sample"].tolist(), rows["scheme"].tolist()))


# ============================================================================ the sweep file
def test_sample_inputs_depend_only_on_seed_and_k():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        four, eight = parse_sweep(_sweep(draws=4)), parse_sweep(_sweep(draws=8))
        other = parse_sweep(_sweep(seed=12))
    for k in range(4):
        assert json.dumps(four.inputs(k)) == json.dumps(eight.inputs(k))
    assert json.dumps(four.inputs(0)) != json.dumps(other.inputs(0))
    # scale: θ* · U(0.5, 1.5) entry by entry; clip: inside the θ_D box
    theta = np.array(four.inputs(1)["models[2].theta"])
    ratio = theta / four.truth["theta"]
    assert np.all((ratio >= 0.5) & (ratio <= 1.5))
    lo, hi = four.truth["bounds"]
    for k in range(4):
        d = np.array(four.inputs(k)["models[1].theta_D"])
        assert np.all((d >= lo) & (d <= hi))
    # a scheme keeps its models; model 0's draw is the same in both schemes (paired)
    single, multiple = (four.config(2, s) for s in four.schemes)
    assert len(single["models"]) == 1 and len(multiple["models"]) == 3
    assert single["models"][0] == multiple["models"][0]


def test_vector_draws_and_payloads():
    data = _sweep(random={"plant.payload.com": {"uniform": [[-0.01, 0.0, 0.0], [0.01, 0.02, 0.05]]},
                          "plant.payload.mass": {"loguniform": [0.1, 2.0]},
                          "controller.kind": {"choice": ["mmac", "nominal"]}})
    spec = parse_sweep(data)
    other = parse_sweep(_sweep(random={**data["random"], "plant.payload.mass": {"loguniform": [0.1, 3.0]}}))
    assert spec.fingerprint != other.fingerprint  # a changed range is another sweep
    for k in range(spec.samples):
        x = spec.inputs(k)
        assert np.all(np.array(x["plant.payload.com"]) >= [-0.01, 0, 0]) and np.all(np.array(x["plant.payload.com"]) <= [0.01, 0.02, 0.05])
        assert 0.1 <= x["plant.payload.mass"] <= 2.0 and x["controller.kind"] in ("mmac", "nominal")
        assert spec.config(k, spec.schemes[0])["plant"]["payload"]["mass"] == x["plant.payload.mass"]


def test_grid_points_vary_last_axis_fastest():
    spec = parse_sweep(_sweep(draws=2, random={}, grid={"switching.T_min": [0.1, 0.2], "switching.lam": [0.5, 1.0, 2.0]}))
    assert spec.samples == 12 and spec.points == 6
    got = [(spec.inputs(k)["switching.T_min"], spec.inputs(k)["switching.lam"]) for k in range(0, 12, 2)]
    assert got == [(t, lam) for t in (0.1, 0.2) for lam in (0.5, 1.0, 2.0)]
    assert spec.inputs(3) == spec.inputs(2)  # two draws of one grid point (no [random]): the same inputs


@pytest.mark.parametrize("change, message", [
    ({"seeds": 1}, "unknown key 'seeds' (did you mean 'seed'?)"),
    ({"random": {"models[0].theta": {"uniforn": [0, 1]}}}, "unknown key 'uniforn' (did you mean 'uniform'?)"),
    ({"random": {"switching.lam": {"scale": [0.5, 1.5]}}}, "applies to a model's initial estimate"),
    ({"random": {"models[0].theta": {"within": "bounds"}}}, "models[i].theta_D only"),
    ({"random": {"models[0].theta": {"uniform": [2, 1]}}}, "low > high"),
    ({"grid": {"models[5].theta": [[1, 1, 1, 1, 1]]}}, "index [5] is beyond the 3 entries"),
    ({"grid": {"switching.lamb": [0.5]}}, "unknown key"),
    ({"schemes": {"one": {"models": [3]}}}, "model indices in [0, 2]"),
    ({"schemes": {"one": {"keep": [0]}}}, "unknown key 'keep'"),
    ({"grid": {"controller.kind": ["mmac", "bogus"]}}, "controller.kind: unknown value 'bogus'"),
    # found by fuzzing: numpy's OverflowError, and a TypeError comparing a name with an array's length
    ({"random": {"switching.T_min": {"uniform": [-1e308, 1e308]}}}, "uniform: high − low is beyond the range of a float"),
    ({"random": {"models[*].theta": {"scale": [-1e308, 1e308]}}}, "scale: high − low is beyond the range of a float"),
    ({"grid": {"models.theta[*]": [1]}}, "grid.models.theta[*]: [*] needs an array in the base configuration at models.theta"),
    ({"random": {"models.theta[*]": {"uniform": [0, 1]}}}, "random.models.theta[*]: [*] needs an array"),
    # a scheme keeping models that a [random] or [grid] entry replaced: TypeError, IndexError
    ({"random": {"models": {"uniform": [0.5, 1.5]}}}, "schemes.single.models: keeps models [0], but sample 0 has no array"),
    ({"grid": {"models": [[]]}, "random": {}}, "schemes.single.models: keeps model 0, beyond the 0 [[models]] of sample 0"),
])
def test_bad_sweeps_are_refused_naming_the_key(change, message):
    with warnings.catch_warnings(), pytest.raises(ConfigurationError) as err:
        warnings.simplefilter("ignore")
        parse_sweep(_sweep(**change), source="s.toml")
    assert message in str(err.value) and str(err.value).startswith("s.toml")


@pytest.mark.parametrize("text, message", [
    ("x = " + "[" * 5000 + "]" * 5000, "nested too deeply"),  # tomllib's RecursionError escaped
    ("seed = " + "9" * 5000, "holds a number of 5000 digits"),  # int's ValueError escaped
])
def test_a_sweep_file_beyond_the_limits_is_refused_naming_it(tmp_path, text, message):
    from mmac.sweep_spec import load_sweep

    path = tmp_path / "s.toml"
    path.write_text(text + "\n")
    with pytest.raises(ConfigurationError, match=re.escape(message)) as err:
        load_sweep(path)
    assert str(err.value).startswith(f"{path}: not valid TOML")


SWEEPS = Path(__file__).resolve().parents[1] / "examples" / "sweeps"


@pytest.mark.parametrize("base, message", [
    ("../nope.toml", "nope.toml: no such config file"),
    ("thesis_case_II_mc.toml", "unknown key 'base'"),  # a sweep file is no run config
    ("", "expected the path of a run config file, got ''"),  # (the folder itself)
    ("a\x00b", "expected the path of a run config file"),  # (pathlib's ValueError 'embedded null byte' escaped)
])
def test_a_bad_base_file_is_refused_naming_the_sweep_and_its_base_key(base, message):
    with pytest.raises(ConfigurationError, match=re.escape(message)) as err:
        parse_sweep(_sweep(base=base), base_dir=SWEEPS, source="s.toml")
    assert str(err.value).startswith("s.toml: base"), str(err.value)


@pytest.mark.parametrize("table", ["grid", "random"])
def test_an_index_into_a_table_names_the_sweep_entry(table):
    value = [0.5] if table == "grid" else {"uniform": [0.5, 1.0]}
    with pytest.raises(ConfigurationError) as err:
        parse_sweep(_sweep(**{table: {"gains[0]": value}}), source="s.toml")
    assert str(err.value).startswith(f"s.toml: {table}.gains[0]: index [0] needs an array at gains, which is a table")


def test_more_draws_than_a_sweep_may_have_are_refused():
    """``mmac sweep --draws 1000000000`` passed the file's limit of samples by: its task list
    was built for a billion samples before any worker started."""
    from mmac.sweep_spec import MAX_SAMPLES, with_draws

    spec = parse_sweep(_sweep(), source="s.toml")
    assert with_draws(spec, MAX_SAMPLES).samples == MAX_SAMPLES
    with pytest.raises(ConfigurationError, match=r"^draws: 1000000000 draws .* more than 1000000"):
        with_draws(spec, 10**9)


def test_validating_a_sweep_builds_and_certifies_its_arm_once():
    """The base and each scheme's first sample share one build (the Panda study took 14-35 s
    to load, certifying the same θ_D box five times)."""
    from mmac import certificate

    certificate.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parse_sweep(_sweep(base="../thesis_2link.toml"), base_dir=SWEEPS, source="s.toml")
    assert certificate.cache_info().misses == 1


def test_wilson_interval_and_pairs():
    lo, hi = wilson_interval(8, 10)
    assert lo < 0.8 < hi and 0 < lo and hi < 1
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo0, hi0 = wilson_interval(0, 20)
    assert lo0 == 0.0 and 0 < hi0 < 0.2  # no win in 20: the interval still allows a small rate
    # the interval narrows with n at the same rate, and the two sides' rates add up with the ties
    assert np.diff(wilson_interval(80, 100)) < np.diff(wilson_interval(8, 10))
    c = compare_pair([1.0, 2.0, np.inf, 3.0], [2.0, 2.0, np.inf, 1.0])
    assert (c["wins"], c["losses"], c["ties"]) == (1, 1, 2)
    assert c["difference"]["n"] == 3 and c["ratio"]["n"] == 3


# ============================================================================ running
def test_small_sweep_on_a_local_cluster(tmp_path):
    """8 runs on a LocalCluster of 2 worker processes: every (sample, scheme) once, the inputs
    of the spec, and each row's metrics those of the same run made here."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_sweep(_sweep())
    seen = []
    out = sweep(spec, out=tmp_path, workers=2, progress=lambda d, f, t: seen.append((d, f, t)))
    assert (out.total, out.computed, out.skipped, out.failed, out.diverged) == (8, 8, 0, 0, 0)
    assert seen[-1] == (8, 0, 8) and [d for d, _, _ in seen] == list(range(9))
    rows = read_rows(tmp_path)
    assert sorted(_pairs(rows)) == sorted((k, s) for k in range(4) for s in ("single", "multiple"))
    assert set(rows["status"]) == {"ok"}
    i = _pairs(rows).index((2, "multiple"))
    assert rows["in.models[1].theta[3]"][i] == spec.inputs(2)["models[1].theta"][3]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        here = run_metrics(parse_config(spec.config(2, spec.schemes[1])).simulate())
    for m in METRICS:
        assert rows[m][i] == here[m], m
    summary = report(tmp_path, spec)
    assert summary["rows"] == 8 and summary["status"] == {"ok": 8}
    c = summary["comparisons"]["single vs multiple"]["overshoot"]
    back = summary["comparisons"]["multiple vs single"]["overshoot"]
    assert c["wins"] == back["losses"] and c["ties"] == back["ties"] and c["n"] == 4
    assert (tmp_path / "summary.md").read_text().startswith("# Sweep small")
    assert (tmp_path / "figures" / "overshoot.png").is_file()
    # the README's pandas reading of the rows, on these
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    (snippet,) = re.findall(r"```py\n(import pandas.*?)```", readme, flags=re.S)
    ns = {}
    exec(compile(snippet.replace("sweep-out/case_I", str(tmp_path)).replace("print(", "rate = ("), "README.md", "exec"), ns)
    by = {(int(k), str(sc)): c for k, sc, c in zip(rows["sample"], rows["scheme"], rows["conv_time_0.05"])}
    expected = np.mean([by[k, "multiple"] < by[k, "single"] for k in range(4)])
    assert float(ns["rate"]) == pytest.approx(expected)


def test_interrupted_sweep_resumes_without_loss_or_repeat(tmp_path, cluster):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_sweep(_sweep())
    whole = tmp_path / "whole"
    sweep(spec, out=whole, scheduler=cluster)

    class Stop(Exception):
        pass

    count = []

    def stop_after_three(row):
        count.append(row)
        if len(count) == 3:
            raise Stop()

    part = tmp_path / "part"
    with pytest.raises(Stop):
        sweep(spec, out=part, scheduler=cluster, on_row=stop_after_three)
    kept = read_rows(part)
    assert len(kept["sample"]) == 3 and len(set(_pairs(kept))) == 3  # every finished row kept
    again = sweep(spec, out=part, scheduler=cluster)
    assert (again.skipped, again.computed) == (3, 5)
    _assert_same_rows(read_rows(part), read_rows(whole))
    assert sweep(spec, out=part, scheduler=cluster).computed == 0  # nothing left to do


def test_same_seed_same_rows(tmp_path, cluster):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_sweep(_sweep(draws=2))
    sweep(spec, out=tmp_path / "a", scheduler=cluster)
    sweep(copy.deepcopy(_sweep(draws=2)), out=tmp_path / "b", scheduler=cluster)
    _assert_same_rows(read_rows(tmp_path / "a"), read_rows(tmp_path / "b"))


def test_a_folder_holds_one_sweep(tmp_path, cluster):
    sweep(_sweep(draws=1), out=tmp_path, scheduler=cluster)
    with pytest.raises(MmacError, match="holds the rows of another sweep"):
        sweep(_sweep(draws=1, seed=99), out=tmp_path, scheduler=cluster)
    out = sweep(_sweep(draws=1, seed=99), out=tmp_path, scheduler=cluster, force=True)
    assert out.computed == 2 and len(read_rows(tmp_path)["sample"]) == 2


def test_the_report_covers_the_samples_asked_for(tmp_path, cluster):
    """After --draws 3, the file's draws = 2 printed "2 sample(s)" and reported on all 3
    samples in the folder (a new user's report): it reports on its own 2 and says the
    folder holds one more."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        three, two = parse_sweep(_sweep(draws=3)), parse_sweep(_sweep(draws=2))
    sweep(three, out=tmp_path, scheduler=cluster)
    assert sweep(two, out=tmp_path, scheduler=cluster).computed == 0  # (no grid: the same sweep, extended)
    summary = report(tmp_path, two, figures=False)
    assert (summary["samples"], summary["rows"], summary["samples_not_reported"]) == (2, 4, 1)
    assert "holds the rows of 1 more sample(s)" in (tmp_path / "summary.md").read_text()
    assert report(tmp_path, three, figures=False)["samples"] == 3


def test_diverging_sample_is_a_row_and_the_sweep_goes_on(tmp_path, cluster):
    data = _sweep(draws=1, random={}, grid={"gains.K0": [1.0, 1e6, 2.0]})
    out = sweep(data, out=tmp_path, scheduler=cluster)
    assert (out.computed, out.diverged, out.failed) == (6, 2, 0)
    rows = read_rows(tmp_path)
    bad = rows["status"] == "diverged"
    assert set(rows["sample"][bad]) == {1} and set(rows["sample"][~bad]) == {0, 2}
    assert all("implausible plant acceleration" in m for m in rows["message"][bad])
    assert np.all(np.isnan(rows["ise"][bad])) and np.all(np.isfinite(rows["ise"][~bad]))
    summary = report(tmp_path, figures=False)
    assert {(r["sample"], r["status"]) for r in summary["not_ok"]} == {(1, "diverged")}
    assert summary["comparisons"]["multiple vs single"]["ise"]["n"] == 2  # pairs with a diverged run left out


def test_cli_sweep_on_a_scheduler(tmp_path, cluster, capsys):
    path = tmp_path / "s.toml"
    path.write_text("""
name = "cli"
seed = 1
draws = 1
t_final = 0.2
base = "base.toml"
[random]
"models[0].theta" = {scale = [0.8, 1.2]}
[schemes.a]
[schemes.b]
set = {"switching.T_min" = 0.05}
""")
    (tmp_path / "base.toml").write_text("""
t_final = 1.0
[arm]
robot = "thesis_2link"
[parametrization]
preset = "thesis"
[trajectory]
kind = "set-point"
q_d = ["pi", "pi/2"]
[initial]
q = [0.5, 1.0]
[[models]]
theta = "true"
[[models]]
theta = "true*1.3"
""")
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--scheduler", cluster, "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr()
    assert "Dask dashboard:" in text.err and "2 run(s) computed" in text.out
    rows = read_rows(out)
    assert sorted(rows["scheme"]) == ["a", "b"] and np.all(rows["t_end"] == pytest.approx(0.2))
    assert main(["sweep", str(path), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err


def test_sensitivity_sweep_reproduces_the_thesis_runs(tmp_path, cluster):
    """At the faithful reading, the claims evaluated on a sensitivity sweep's kept results are
    those of mmac.thesis.run's five runs (same settings, short horizon)."""
    import dataclasses
    from pathlib import Path

    from mmac import thesis
    from mmac.sweep_claims import claims_by_point, claims_markdown
    from mmac.sweep_spec import load_sweep

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = load_sweep(Path(__file__).parent.parent / "examples" / "sweeps" / "sensitivity_model2.toml")
        spec = dataclasses.replace(spec, base=dict(spec.base, t_final=1.0), grid=((*spec.grid[0][:2], spec.grid[0][2][:1]),))
        out = sweep(spec, out=tmp_path, scheduler=cluster, keep_results=True)
        assert (out.computed, out.failed, out.diverged) == (5, 0, 0)
        here = thesis.claims({key: thesis.run(*key, t_final=1.0) for key in thesis.RUNS})
    (point,) = claims_by_point(tmp_path, spec)
    assert [(c.key, c.ours, c.reproduced) for c in point["claims"]] == [(c.key, c.ours, c.reproduced) for c in here]
    assert "ch4_III_model2" in claims_markdown([point], ["ch4_III_model2"])


@pytest.mark.parametrize("name", ["thesis_case_I_mc", "thesis_case_II_mc", "sensitivity_switching", "sensitivity_dt",
                                  "sensitivity_s_hat", "sensitivity_box", "sensitivity_model2",
                                  pytest.param("panda_payload_mc", marks=pytest.mark.slow)])
def test_shipped_sweeps_load(name):
    from pathlib import Path

    from mmac.sweep_spec import load_sweep

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = load_sweep(Path(__file__).parent.parent / "examples" / "sweeps" / f"{name}.toml")
    assert spec.samples >= 1 and spec.name == name and len(spec.fingerprint) == 16
    if name.startswith("thesis_case"):
        assert spec.draws >= 1000 and [s.name for s in spec.schemes] == ["single", "multiple"]


def _finished_runs(dask_scheduler) -> int:
    """Runs of the sweep under test that have finished (reached "memory"), from the scheduler's log."""
    return sum(1 for entry in dask_scheduler.transition_log
               if str(entry[0]).startswith("mmac-sweep-") and entry[2] == "memory")


def test_ctrl_c_keeps_the_rows_and_a_rerun_completes_them(tmp_path, cluster):
    """SIGINT to a `mmac sweep` process after some runs: exit code 130, and running it again
    gives every row exactly once, with the values of an uninterrupted sweep."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path


    path = tmp_path / "s.toml"
    path.write_text(f"""
name = "ctrl_c"
seed = 5
draws = 4
t_final = 0.8
base = {json.dumps(str(Path(__file__).parent.parent / "examples" / "thesis_2link.toml"))}
[random]
"models[*].theta" = {{scale = [0.5, 1.5]}}
[schemes.single]
models = [0]
[schemes.multiple]
""")
    from dask.distributed import Client

    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parent.parent))
    with Client(cluster) as client:
        before = client.run_on_scheduler(_finished_runs)
    args = [sys.executable, "-m", "mmac.cli", "sweep", str(path), "--scheduler", cluster, "--no-progress", "--no-report"]
    proc = subprocess.Popen(args + ["--out", str(tmp_path / "part")], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    with Client(cluster) as client:  # wait until the scheduler has seen 3 runs finish
        deadline = time.monotonic() + 120
        while client.run_on_scheduler(_finished_runs) < before + 3:
            assert time.monotonic() < deadline and proc.poll() is None, "no run finished"
            time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted by Ctrl-C" in err
    kept = read_rows(tmp_path / "part")
    n_kept = len(kept["sample"]) if kept else 0
    assert n_kept < 8 and (not kept or len(set(_pairs(kept))) == n_kept)
    assert subprocess.run(args + ["--out", str(tmp_path / "part")], check=False, env=env, capture_output=True).returncode == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sweep(path, out=tmp_path / "whole", scheduler=cluster)
    _assert_same_rows(read_rows(tmp_path / "part"), read_rows(tmp_path / "whole"))


def test_claims_leave_a_diverged_run_out(tmp_path, cluster):
    """A diverged run's partial result (kept with --keep-results) gives no claim."""
    from mmac.sweep_claims import claims_by_point

    data = _sweep(draws=1, random={}, grid={"gains.K0": [1.0, 1e6]},
                  schemes={"I_single": {"models": [0]}, "I_multiple": {}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_sweep(data)
    sweep(spec, out=tmp_path, scheduler=cluster, keep_results=True)
    ok, bad = claims_by_point(tmp_path, spec)
    assert ok["left_out"] == {} and {c.key for c in ok["claims"]} >= {"ch3_I_convergence", "ch4_I_faster"}
    assert set(bad["left_out"]) == {"I_single", "I_multiple"} and bad["claims"] == []
    assert all(status.startswith("failed") for status in bad["left_out"].values())


def test_writing_the_same_rows_twice_adds_no_duplicate(tmp_path):
    """A part is named by the runs it holds: a flush repeated after an interrupt replaces it."""
    from mmac.sweeps import RunStore, run_task, tasks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_sweep(_sweep(draws=1, t_final=0.05))
        rows = [run_task(t) for t in tasks(spec)]
    store = RunStore(tmp_path, spec)
    for _ in range(2):
        store.buffer = list(rows)
        store.flush()
    assert sorted(_pairs(read_rows(tmp_path))) == [(0, "multiple"), (0, "single")]
    assert store.done() == {(0, "multiple"), (0, "single")}


# ============================================================================ the per-worker cache
def test_reused_build_gives_the_same_rows_as_a_fresh_one():
    """A run whose robot and parametrization come from the process's cache (built for other
    samples, one with other bounds in between) has exactly the row of the same run built afresh."""
    from mmac.sweeps import BuildCache, run_task, tasks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_sweep(_sweep(draws=3))
        wide = parse_sweep(_sweep(base={**BASE, "bounds": {"theta_D": {"lower": [0.27, 0.012, 0.008],
                                                                          "upper": [0.56, 0.042, 0.013]}}}))
    todo = list(tasks(spec))
    fresh = []
    for t in todo:
        WORKER_CACHE.clear()
        fresh.append(run_task(t))
    WORKER_CACHE.clear()
    run_task(next(tasks(wide)))  # another box: another parametrization entry
    built = WORKER_CACHE.builds
    again = [run_task(t) for t in reversed(todo)][::-1]
    assert WORKER_CACHE.builds == built + 1  # the arm was reused, this box's parametrization built once
    for a, b in zip(fresh, again):
        assert {k: v for k, v in a.items() if k != "elapsed_s"} == {k: v for k, v in b.items() if k != "elapsed_s"}
    small = BuildCache(limit=2)
    for k in range(3):
        small[k] = k
    assert small.builds == 3 and len(small) == 1  # full: cleared before the third


def test_reuse_returns_the_built_robot_for_the_same_tables():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reuse = {}
        a = parse_config(copy.deepcopy(BASE), reuse=reuse)
        b = parse_config(copy.deepcopy(BASE), reuse=reuse)
        c = parse_config({**copy.deepcopy(BASE), "bounds": {"theta_D": {"lower": [0.27, 0.012, 0.008],
                                                                         "upper": [0.56, 0.042, 0.013]}}}, reuse=reuse)
        d = parse_config(copy.deepcopy(BASE))
    assert a.robot is b.robot and a.par is b.par and c.robot is a.robot and c.par is not a.par
    assert d.robot is not a.robot and len(reuse) == 3


def test_each_worker_process_builds_the_arm_once(tmp_path):
    """On a cluster of 2 worker processes, 8 runs of one arm: each worker builds the robot and
    the parametrization once (2 builds), inside the worker (the test process builds none)."""
    from dask.distributed import Client, LocalCluster

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_sweep(_sweep())
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40)
    try:
        before = WORKER_CACHE.builds
        sweep(spec, out=tmp_path, scheduler=cluster.scheduler_address)
        with Client(cluster.scheduler_address) as client:
            counts = client.run(worker_builds)
    finally:
        cluster.close()
    assert WORKER_CACHE.builds == before
    assert len(counts) == 2 and all(n <= 2 for n in counts.values()) and sum(counts.values()) >= 2
    assert len(read_rows(tmp_path)["sample"]) == 8


@pytest.mark.slow
def test_panda_study_gives_slotine_li_the_single_models_start():
    """The Panda study's slotine-li scheme starts from the single scheme's model (the random
    one, θ only, without the θ_D box): Slotine–Li (Slotine & Li 1987) with the default K_D = K0
    is the thesis's one-model law (docs/compare.md: equal to every digit), so on a short run of sample 0 its row is the single scheme's; second-level runs
    the three models."""
    from pathlib import Path

    from mmac.sweep_spec import load_sweep
    from mmac.sweeps import run_task, tasks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = load_sweep(Path(__file__).parent.parent / "examples" / "sweeps" / "panda_payload_mc.toml")
    assert [s.name for s in spec.schemes] == ["multiple", "single", "nominal", "slotine-li", "second-level"]
    rows = {}
    for t in tasks(spec):
        if t["sample"] > 0:
            break
        t["config"]["t_final"] = 0.3
        rows[t["scheme"]] = run_task(t)
    assert {r["status"] for r in rows.values()} == {"ok"}, {k: r["message"] for k, r in rows.items()}
    for m in ("ise", "rms_e", "peak_e", "rms_u", "peak_u"):
        np.testing.assert_allclose(rows["slotine-li"][m], rows["single"][m], rtol=1e-9, err_msg=m)
        assert rows["second-level"][m] != rows["single"][m], m
