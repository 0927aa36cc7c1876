"""Figures are checked from the matplotlib objects (axes, lines, their data, labels,
titles), not by comparing pixels.

The thesis figures are drawn from short thesis runs (0.6 s at dt = 5 ms: enough for
the switch at T_min = 0.5 s); their mapping to runs and signals is
``mmac.thesis_figures.THESIS_FIGURES``, and their captions are checked against the thesis's
captions, shipped verbatim in ``tests/data/thesis_captions.txt`` (with their sections).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import mmac.thesis as th
from mmac import plots, thesis_figures
from mmac.thesis_figures import THESIS_FIGURES

THESIS_CAPTIONS = Path(__file__).resolve().parent / "data" / "thesis_captions.txt"
T_FINAL, DT = 0.6, 5e-3
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs():
    _, runs = th.reproduce(t_final=T_FINAL, dt=DT, jobs=1)
    return runs


@pytest.fixture(scope="module")
def truth():
    par = th.parametrization(th.load_robot("thesis_2link"))
    return par.theta, par.theta_D, par.theta_C


def data_lines(ax):
    """The plotted series (not the zero reference line drawn with axhline)."""
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def test_tracking_errors_one_line_per_joint(runs):
    res = runs[("I", "single")]
    fig = plots.tracking_errors(res, title="my title")
    assert fig._suptitle.get_text() == "my title"
    (ax,) = fig.axes
    lines = data_lines(ax)
    assert [ln.get_label() for ln in lines] == ["$e_{1}$", "$e_{2}$"]
    for j, ln in enumerate(lines):
        x, y = ln.get_data()
        assert len(x) == len(y) == res.t.size
        np.testing.assert_array_equal(y, res.e[:, j])
    assert ax.get_xlabel() == "t (s)"


def test_parameter_errors_are_estimate_minus_truth_per_model(runs, truth):
    res = runs[("I", "multiple")]
    fig = plots.parameter_errors(res, truth=truth)
    assert len(fig.axes) == 3  # one panel per model
    for i, ax in enumerate(fig.axes):
        lines = data_lines(ax)
        assert len(lines) == 5  # θ1..θ5
        assert lines[0].get_label() == r"$\theta_{1} - \theta_{1}^*$"
        for k, ln in enumerate(lines):
            np.testing.assert_allclose(ln.get_ydata(), res.theta[:, i, k] - truth[0][k])
            assert len(ln.get_xdata()) == res.t.size
        assert ax.get_title().startswith(f"model {i + 1}, applied")
    # without a truth: the estimates themselves
    fig = plots.parameter_errors(res, models=[2])
    (ax,) = fig.axes
    np.testing.assert_array_equal(data_lines(ax)[3].get_ydata(), res.theta[:, 2, 3])
    assert data_lines(ax)[0].get_label() == r"$\theta_{1}$"


def test_inertia_parameter_errors_two_panels_per_model(runs, truth):
    res = runs[("II", "multiple")]
    fig = plots.inertia_parameter_errors(res, truth=truth)
    assert len(fig.axes) == 6  # 3 models x (θ_D, θ_C)
    for i in range(3):
        left, right = fig.axes[2 * i], fig.axes[2 * i + 1]
        assert [ln.get_label() for ln in data_lines(left)] == [
            rf"$\theta_{{D{k}}} - \theta_{{D{k}}}^*$" for k in (1, 2, 3)]
        assert [ln.get_label() for ln in data_lines(right)] == [r"$\theta_{C} - \theta_{C}^*$"]  # one θ_C: no index
        np.testing.assert_allclose(data_lines(left)[1].get_ydata(), res.theta_D[:, i, 1] - truth[1][1])
        np.testing.assert_allclose(data_lines(right)[0].get_ydata(), res.theta_C[:, i, 0] - truth[2][0])
        assert "theta_D" in left.get_ylabel() and "theta_C" in right.get_ylabel()


def test_switching_index_is_one_based_and_costs_one_line_per_model(runs):
    res = runs[("I", "multiple")]
    fig = plots.switching(res)
    sig_ax, J_ax = fig.axes
    (sig,) = data_lines(sig_ax)
    np.testing.assert_array_equal(sig.get_ydata(), res.sigma + 1)  # 1-based, as the thesis
    assert set(sig.get_ydata()) == {1, 3}  # the switch 1 -> 3 at T_min
    assert list(sig_ax.get_yticks()) == [1, 2, 3]
    J_lines = data_lines(J_ax)
    assert [ln.get_label() for ln in J_lines] == ["$J_{1}$", "$J_{2}$", "$J_{3}$"]
    for i, ln in enumerate(J_lines):
        np.testing.assert_array_equal(ln.get_ydata(), res.J[:, i])
        np.testing.assert_array_equal(ln.get_xdata(), res.t)
    assert sig_ax.get_title().startswith("(a)") and J_ax.get_title().startswith("(b)")


#: kind -> (number of axes for a single-model run, for a 3-model run)
AXES = {"tracking": (1, 1), "theta": (1, 3), "theta_D_C": (2, 6), "switching": (2, 2)}


@pytest.mark.parametrize("fig_def", THESIS_FIGURES, ids=lambda f: f.number)
def test_each_thesis_figure(runs, fig_def):
    fig = thesis_figures.thesis_figure(fig_def.number, runs)
    title = fig._suptitle.get_text()
    assert title.startswith(f"Figure {fig_def.number}: ")
    res = runs[fig_def.run]
    n_axes = AXES[fig_def.kind][0 if fig_def.run[1] == "single" else 1]
    assert len(fig.axes) == n_axes
    # lines per panel, in order: e1, e2 | θ1..θ5 per model | θ_D1..3, θ_C per model | σ, J_1..J_3
    expected = {"tracking": [2], "theta": [5] * n_axes, "theta_D_C": [3, 1] * (n_axes // 2), "switching": [1, 3]}
    assert [len(data_lines(ax)) for ax in fig.axes] == expected[fig_def.kind]
    for ax in fig.axes:
        for ln in data_lines(ax):
            assert len(ln.get_xdata()) == res.t.size


def test_thesis_figure_table_covers_the_thesis():
    numbers = [f.number for f in THESIS_FIGURES]
    assert numbers == [f"3.{k}" for k in range(1, 7)] + [f"4.{k}" for k in range(1, 11)]
    assert {f.run for f in THESIS_FIGURES} == set(th.RUNS)
    kinds = {f.number: f.kind for f in THESIS_FIGURES}
    assert [kinds[n] for n in ("4.4", "4.8", "4.10")] == ["switching"] * 3
    assert kinds["4.9"] == "tracking"


def test_captions_are_the_thesis_captions():
    captions = dict(re.findall(r"^Figure (\d\.\d+): (.*)$", THESIS_CAPTIONS.read_text(encoding="utf-8"), flags=re.MULTILINE))
    assert sorted(captions) == sorted(f.number for f in THESIS_FIGURES)
    for f in THESIS_FIGURES:
        assert f.caption == captions[f.number].strip(), f.number


EXTRAS_I = ["tracking_I_single", "torque_I_single", "tracking_I_multiple", "torque_I_multiple", "costs_I", "overlay_I"]


def test_thesis_figures_written_as_png(runs, tmp_path):
    paths = thesis_figures.thesis_figures(runs, tmp_path)
    extras = [x.key for x in thesis_figures.THESIS_EXTRAS]
    assert list(paths) == [f.number for f in THESIS_FIGURES] + extras
    assert extras == EXTRAS_I + [k.replace("_I", "_II") for k in EXTRAS_I] + [
        "tracking_III_multiple", "torque_III_multiple", "costs_III"]
    for key, path in paths.items():
        name = f"figure_{key.replace('.', '_')}.png" if key[0].isdigit() else f"{key}.png"
        assert path == tmp_path / name
        assert path.read_bytes()[:8] == PNG
    # a subset of the runs: only their figures
    subset = {k: v for k, v in runs.items() if k[0] == "III"}
    assert list(thesis_figures.thesis_figures(subset, tmp_path / "III")) == [
        "4.9", "4.10", "tracking_III_multiple", "torque_III_multiple", "costs_III"]
    assert list(thesis_figures.thesis_figure_paths(tmp_path, [("I", "single"), ("I", "multiple")])) == [
        "3.1", "3.2", "3.3", "4.1", "4.2", "4.3", "4.4"] + EXTRAS_I
    # an overlay needs both schemes of its case
    assert "overlay_I" not in thesis_figures.thesis_figure_paths(tmp_path, [("I", "multiple")])


def test_thesis_figure_needs_its_run(runs):
    with pytest.raises(th.ConfigurationError, match="Figure 4.9 shows Case III multiple"):
        thesis_figures.thesis_figure("4.9", {k: v for k, v in runs.items() if k[0] != "III"})
    with pytest.raises(th.ConfigurationError, match="did you mean '4.1'"):
        thesis_figures.thesis_figure("4.11", runs)


def test_run_figures(runs, truth, tmp_path):
    multi = plots.run_figures(runs[("II", "multiple")], tmp_path, "m", truth=truth)
    assert list(multi) == ["tracking", "joints", "torque", "theta", "theta_D_C", "switching", "costs"]
    assert all(p.read_bytes()[:8] == PNG and p.name.startswith("m_") for p in multi.values())
    single = plots.run_figures(runs[("II", "single")], tmp_path, "s")
    assert list(single) == ["tracking", "joints", "torque", "theta", "theta_D_C"]  # one model: no switching, no costs
    assert plots.run_figure_paths(tmp_path, "s", 1) == single


def test_many_parameters_get_a_side_legend_and_no_window():
    """A 14-parameter Panda panel: legend beside the axes; the figure needs no display."""
    t = np.linspace(0, 1, 11)
    K, N, m = t.size, 2, 14
    res = mmac_result(t, N, m)
    fig = plots.parameter_errors(res)
    assert len(fig.axes) == 2 and len(data_lines(fig.axes[0])) == m
    legend = fig.axes[0].get_legend()
    assert legend is not None and legend._loc != 1  # not "upper right" inside the panel
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    assert isinstance(fig.canvas, FigureCanvasAgg)
    assert K == len(data_lines(fig.axes[1])[0].get_xdata())


def mmac_result(t, N, m):
    from mmac import SimulationResult

    K, nv = t.size, 2
    z = np.zeros
    return SimulationResult(t=t, q=z((K, nv)), dq=z((K, nv)), e=z((K, nv)), u=z((K, nv)), sigma=np.zeros(K, int),
                            signals=dict(J=z((K, N)), theta=np.ones((K, N, m)), theta_D=z((K, N, 3)), theta_C=z((K, N, 1)),
                                         s_hat=z((K, N, nv)), s_tilde=z((K, N, nv)), V=z((K, N))), info={"N": N})
