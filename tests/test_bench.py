"""The benchmark script runs and writes the JSON layout the performance issue asks for
(a smoke test with a few ticks: nothing here is timed or compared with a target)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import bench


def test_bench_writes_the_issue_layout(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--skip-run", "--ticks", "20", "--json", str(out), "--arm", "ur5", "--models", "1", "4",
                       "--slope-models", "1", "4", "8", "--latency-ticks", "300"]) == 0
    data = json.loads(out.read_text())
    assert data["grid27_tick_us"]["panda"] > 0
    slope = data["per_model_slope"]["panda"]
    assert slope["N"] == [1, 4, 8] and len(slope["tick_us"]) == 3 and set(slope) >= {"slope_us_per_model", "intercept_us"}
    layout = {"thesis_2link": {"1", "3"}, "panda": {"1", "3", "8"}, "ur5": {"1", "4"}, "panda_physical": {"8"}}
    for key in ("tick_us", "irreducible_us"):
        assert {arm: set(v) for arm, v in data[key].items()} == layout
        assert all(x > 0 for v in data[key].values() for x in v.values())
    for lat in data["latency"].values():  # each arm's tail beside the machine's floor and the recurring slow ticks
        assert lat["ticks"] == 300 and lat["p99_us"] >= lat["median_us"] > 0 and lat["max_us"] >= lat["p999_us"]
        assert set(lat["floor"]) >= {"median_us", "p99_us", "max_us", "over_3x_median"} and lat["floor"]["median_us"] > 0
        assert set(lat["recurring"]) == {"slow_in_both", "by_chance"}
        assert lat["cpu"]["median_us"] > 0 and lat["cpu"]["max_us"] >= lat["cpu"]["p99_us"]  # the ticks' own CPU time
        assert 0 < lat["replayed"]["median_us"] <= lat["replayed"]["max_us"]  # one evaluation, replayed
        kern = lat["kernel"]  # what the ticks asked of the kernel, from getrusage
        assert set(kern) == {"page_fault_ticks", "waiting_ticks", "preempted_ticks", "slow_ticks_preempted", "slow_ticks_without_any"}
        assert 0 <= kern["slow_ticks_preempted"] <= kern["preempted_ticks"] <= 300
        assert kern["slow_ticks_preempted"] + kern["slow_ticks_without_any"] <= lat["over_3x_median"]
    assert set(data["machine"]) >= {"cpu", "cores", "python", "pin", "numpy"}
    assert "ratio" in capsys.readouterr().out


def test_simulation_floor_runs():
    assert bench.simulation_floor_s(5, 1e-3) > 0


def test_bench_slotine_li_tick_runs():
    tick, calls = bench.slotine_li_figures(20)
    assert tick > 0 and calls > 0
