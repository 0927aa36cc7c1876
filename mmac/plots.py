"""Figures of a run: tracking errors, parameter errors, switching index and costs.

Each drawing function takes a :class:`~mmac.results.SimulationResult` and returns a
:class:`matplotlib.figure.Figure` built with matplotlib's object API on an Agg canvas
(no ``pyplot``: no window, no display needed, no global state). Its axes, lines,
labels and titles are there to inspect, as the tests do.

- :func:`tracking_errors`: e_j(t) = q_j(t) − q_dj(t), one line per joint.
- :func:`parameter_errors`: θ_(i)(t) − θ* (or θ_(i)(t) itself without a truth), one
  panel per model.
- :func:`inertia_parameter_errors`: θ_D(i) − θ_D* (left) and θ_C(i) − θ_C* (right),
  one row per model.
- :func:`switching`: (a) the applied model σ(t), 1-based as in the thesis, and
  (b) the costs J_i(t) (4.16).

:func:`thesis_figures` writes the thesis's Figures 3.1–3.6 and 4.1–4.10 from the runs
of :func:`mmac.thesis.reproduce`, each titled with its number and caption;
:func:`run_figures` writes the same kinds of figure for any run (``mmac run``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .results import SimulationResult

__all__ = [
    "THESIS_FIGURES",
    "ThesisFigure",
    "inertia_parameter_errors",
    "parameter_errors",
    "run_figure_paths",
    "run_figures",
    "save_figure",
    "switching",
    "thesis_figure",
    "thesis_figure_paths",
    "thesis_figures",
    "tracking_errors",
]

_WIDTH = 9.0  # inches
_ROW = 2.4  # inches per row of panels
_MAX_LEGEND = 16  # more lines than this: no legend
DPI = 110


def _figure(rows: int, cols: int = 1, *, title: str | None):
    fig = Figure(figsize=(_WIDTH, 1.0 + _ROW * rows))
    FigureCanvasAgg(fig)  # the Agg canvas: PNGs without a display
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True)
    if title:
        fig.suptitle(title, fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return fig, axes


def _finish(fig: Figure, side_legend: bool = False) -> Figure:
    """Lay the panels out: fixed margins (fast), or matplotlib's constrained layout when a
    legend sits beside its panel."""
    if side_legend:
        fig.set_layout_engine("constrained")
        return fig
    axes = fig.axes
    W, H = fig.get_size_inches()
    rows = len({round(ax.get_position().y0, 6) for ax in axes})
    titled = any(ax.get_title() for ax in axes)
    top = 0.45 + (0.2 if titled else 0.0)
    gap = 0.35 + (0.25 if titled else 0.0)
    height = (H - top - 0.55 - gap * (rows - 1)) / rows
    fig.subplots_adjust(left=0.85 / W, right=1 - 0.2 / W, bottom=0.55 / H, top=1 - top / H,
                        hspace=gap / height, wspace=0.3)
    return fig


def _legend(ax) -> bool:
    """Inside the panel for a few lines, beside it for more (returns True), none past :data:`_MAX_LEGEND`."""
    n = len([ln for ln in ax.get_lines() if not ln.get_label().startswith("_")])
    if n == 0 or n > _MAX_LEGEND:
        return False
    if n <= 5:
        ax.legend(loc="upper right", fontsize=8, ncol=n)
        return False
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7, ncol=1 + (n - 1) // 8,
              handlelength=1.2, borderaxespad=0.0)
    return True


def _models(result: SimulationResult, models) -> list[int]:
    N = result.n_models
    return list(range(N)) if models is None else [int(i) for i in models]


def _panel_title(result: SimulationResult, i: int) -> str:
    labels = result.info.get("models")
    name = f"model {i + 1}" if not labels or i >= len(labels) or labels[i] == f"model {i + 1}" else f"model {i + 1} ({labels[i]})"
    applied = np.flatnonzero(result.sigma == i)
    if result.n_models > 1:
        share = 100.0 * applied.size / max(1, result.sigma.size)
        name += f", applied {share:.0f}% of the time"
    return name


# ============================================================================ drawings
def tracking_errors(result: SimulationResult, *, title: str | None = None) -> Figure:
    """Tracking errors e_j(t) = q_j(t) − q_dj(t), one line per joint, in one panel."""
    fig, axes = _figure(1, title=title)
    ax = axes[0, 0]
    for j in range(result.e.shape[1]):
        ax.plot(result.t, result.e[:, j], label=f"$e_{{{j + 1}}}$", lw=1.2)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("e (rad or m)")
    return _finish(fig, _legend(ax))


def _estimate_panels(ax, t, est, truth, symbol: str, latex: str) -> None:
    """One line per parameter: est[:, k] − truth[k] (or est itself if truth is None)."""
    for k in range(est.shape[1]):
        sub = latex if latex and est.shape[1] == 1 else f"{latex}{k + 1}"  # θ_C alone: no index, as the thesis
        if truth is None:
            ax.plot(t, est[:, k], label=f"$\\{symbol}_{{{sub}}}$", lw=1.0)
        else:
            ax.plot(t, est[:, k] - truth[k], label=f"$\\{symbol}_{{{sub}}} - \\{symbol}_{{{sub}}}^*$", lw=1.0)
    if truth is not None:
        ax.axhline(0.0, color="0.5", lw=0.6)


def parameter_errors(result: SimulationResult, *, truth=None, models=None, title: str | None = None) -> Figure:
    """Parameter errors θ_(i)(t) − θ* of the given models (default all, 0-based), one panel each.

    ``truth`` is θ* (m,) or the triple (θ*, θ_D*, θ_C*) (e.g. ``par.thetas_of(plant.dynamic_parameters())``);
    without it the estimates θ_(i)(t) themselves are drawn.
    """
    theta_true = None if truth is None else np.asarray(truth[0] if isinstance(truth, tuple) else truth, float)
    idx = _models(result, models)
    fig, axes = _figure(len(idx), title=title)
    side = False
    for ax, i in zip(axes[:, 0], idx):
        _estimate_panels(ax, result.t, result.theta[:, i], theta_true, "theta", "")
        ax.set_ylabel(r"$\theta - \theta^*$" if theta_true is not None else r"$\theta$")
        if len(idx) > 1:
            ax.set_title(_panel_title(result, i), fontsize=9)
        side |= _legend(ax)
    return _finish(fig, side)


def inertia_parameter_errors(result: SimulationResult, *, truth=None, models=None, title: str | None = None) -> Figure:
    """Parameter errors θ_D(i)(t) − θ_D* (left panel) and θ_C(i)(t) − θ_C* (right panel), one row per
    model (default all, 0-based). ``truth`` is (θ*, θ_D*, θ_C*), or None to draw the estimates."""
    tD = tC = None
    if truth is not None:
        tD, tC = (np.asarray(x, float) for x in truth[1:3])
    idx = _models(result, models)
    fig, axes = _figure(len(idx), 2, title=title)
    side = False
    for row, i in zip(axes, idx):
        _estimate_panels(row[0], result.t, result.theta_D[:, i], tD, "theta", "D")
        _estimate_panels(row[1], result.t, result.theta_C[:, i], tC, "theta", "C")
        row[0].set_ylabel(r"$\theta_D - \theta_D^*$" if tD is not None else r"$\theta_D$")
        row[1].set_ylabel(r"$\theta_C - \theta_C^*$" if tC is not None else r"$\theta_C$")
        if len(idx) > 1:
            row[0].set_title(_panel_title(result, i), fontsize=9)
        for ax in row:
            side |= _legend(ax)
    return _finish(fig, side)


def switching(result: SimulationResult, *, title: str | None = None, log: bool = False) -> Figure:
    """(a) The switching index σ(t) (the applied model, 1-based as in the thesis) and
    (b) the costs J_i(t) of (4.16), one line per model (``log``: logarithmic J axis)."""
    fig, axes = _figure(2, title=title)
    ax, bx = axes[:, 0]
    N = result.n_models
    ax.step(result.t, result.sigma + 1, where="post", lw=1.4, label=r"$\sigma$")
    ax.set_ylabel("i (applied model)")
    ax.set_yticks(range(1, max(N, 1) + 1))
    ax.set_ylim(0.5, max(N, 1) + 0.5)
    ax.set_title("(a) control switching index i", fontsize=9)
    for i in range(N):
        bx.plot(result.t, result.J[:, i], label=f"$J_{{{i + 1}}}$", lw=1.2)
    if log:
        bx.set_yscale("log")
    bx.set_ylabel("$J_i$")
    bx.set_title("(b) cost functions $J_i(t)$ (4.16)", fontsize=9)
    return _finish(fig, _legend(bx))


def save_figure(fig: Figure, path, *, dpi: int = DPI) -> Path:
    """Write ``fig`` as a PNG at ``path`` (folders created), atomically and never through a
    symlink (:func:`mmac.files.write_atomic`): an interrupted save leaves no truncated PNG."""
    from .errors import MmacError
    from .files import write_atomic

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MmacError(f"{path.parent}: cannot create the figures folder ({exc.strerror or exc})") from exc
    write_atomic({path: lambda f: fig.savefig(f, dpi=dpi, format="png")}, what="figure")
    return path


# ============================================================================ the thesis
@dataclass(frozen=True)
class ThesisFigure:
    """One figure of the thesis: its number, the run it shows (case, scheme), what it
    draws (``kind``: "tracking", "theta", "theta_D_C" or "switching") and its caption."""

    number: str
    run: tuple[str, str]
    kind: str
    caption: str

    @property
    def title(self) -> str:
        return f"Figure {self.number}: {self.caption}"

    @property
    def filename(self) -> str:
        return f"figure_{self.number.replace('.', '_')}.png"


_E = "Tracking errors $e(t) = q(t) - q_d(t)$"
#: Figures 3.1–3.6 (Ch. 3.4) and 4.1–4.10 (Ch. 4.5), captions as in the thesis. Mapping:
#:
#: ======  ==================  ===========  =====================================================
#: figure  run                 kind         drawn
#: ======  ==================  ===========  =====================================================
#: 3.1     Case I, single      tracking     e_1, e_2
#: 3.2     Case I, single      theta        θ_k − θ_k*, k = 1..5
#: 3.3     Case I, single      theta_D_C    θ_Dk − θ_Dk* (k = 1..3) | θ_C − θ_C*
#: 3.4–3.6 Case II, single     as 3.1–3.3
#: 4.1     Case I, multiple    tracking     e_1, e_2
#: 4.2     Case I, multiple    theta        θ_(i) − θ*, one panel per model i = 1..3
#: 4.3     Case I, multiple    theta_D_C    θ_D(i) − θ_D* | θ_C(i) − θ_C*, one row per model
#: 4.4     Case I, multiple    switching    (a) σ(t) (1-based), (b) J_1, J_2, J_3
#: 4.5–4.8 Case II, multiple   as 4.1–4.4
#: 4.9     Case III, multiple  tracking     e_1, e_2
#: 4.10    Case III, multiple  switching    (a) σ(t), (b) J_1, J_2, J_3
#: ======  ==================  ===========  =====================================================
#:
#: The text does not say whether Figs 4.2/4.3 (and 4.6/4.7) show every model's
#: estimates or only the applied one's ("θ_(i)(t)"): we draw every model, one panel
#: each, the applied share of the run in each panel's title. θ* is the thesis arm's
#: (3.50): the plant is the arm itself in every thesis run.
THESIS_FIGURES: tuple[ThesisFigure, ...] = (
    ThesisFigure("3.1", ("I", "single"), "tracking", f"{_E} for the single-model scheme (Case I)."),
    ThesisFigure("3.2", ("I", "single"), "theta", r"Parameter errors of $\theta(t)$ for the single-model scheme (Case I)."),
    ThesisFigure("3.3", ("I", "single"), "theta_D_C",
                 r"Parameter errors of $\theta_D(t)$ and $\theta_C(t)$ for the single-model scheme (Case I)."),
    ThesisFigure("3.4", ("II", "single"), "tracking", f"{_E} for the single-model scheme (Case II)."),
    ThesisFigure("3.5", ("II", "single"), "theta", r"Parameter errors of $\theta(t)$ for the single-model scheme (Case II)."),
    ThesisFigure("3.6", ("II", "single"), "theta_D_C",
                 r"Parameter errors of $\theta_D(t)$ and $\theta_C(t)$ for the single-model scheme (Case II)."),
    ThesisFigure("4.1", ("I", "multiple"), "tracking", f"{_E} for the multiple-model scheme (Case I)."),
    ThesisFigure("4.2", ("I", "multiple"), "theta",
                 r"Parameter errors of $\theta_{(i)}(t)$ for the multiple-model scheme (Case I)."),
    ThesisFigure("4.3", ("I", "multiple"), "theta_D_C",
                 r"Parameter errors of $\theta_{D(i)}(t)$ and $\theta_{C(i)}(t)$ for the multiple-model scheme (Case I)."),
    ThesisFigure("4.4", ("I", "multiple"), "switching",
                 "Control switching index i and cost functions $J_i(t)$ of the multiple-model scheme (Case I)."),
    ThesisFigure("4.5", ("II", "multiple"), "tracking", f"{_E} for the multiple-model scheme (Case II)."),
    ThesisFigure("4.6", ("II", "multiple"), "theta",
                 r"Parameter errors of $\theta_{(i)}(t)$ for the multiple-model scheme (Case II)."),
    ThesisFigure("4.7", ("II", "multiple"), "theta_D_C",
                 r"Parameter errors of $\theta_{D(i)}(t)$ and $\theta_{C(i)}(t)$ for the multiple-model scheme (Case II)."),
    ThesisFigure("4.8", ("II", "multiple"), "switching",
                 "Control switching index i and cost function $J_i(t)$ of the multiple-model scheme (Case II)."),
    ThesisFigure("4.9", ("III", "multiple"), "tracking",
                 "Tracking error $e(t) = q(t) - q_d(t)$ for multiple-model scheme case III."),
    ThesisFigure("4.10", ("III", "multiple"), "switching",
                 "Control switching index i and cost function $J_i(t)$ of multiple-model scheme case III."),
)

_DRAW = {
    "tracking": lambda res, truth, title: tracking_errors(res, title=title),
    "theta": lambda res, truth, title: parameter_errors(res, truth=truth, title=title),
    "theta_D_C": lambda res, truth, title: inertia_parameter_errors(res, truth=truth, title=title),
    "switching": lambda res, truth, title: switching(res, title=title),
}


def _thesis_truth():
    from . import thesis
    from .robot import load_robot

    par = thesis.parametrization(load_robot("thesis_2link"))
    return par.theta, par.theta_D, par.theta_C


def _figure_entry(number: str) -> ThesisFigure:
    for f in THESIS_FIGURES:
        if f.number == number:
            return f
    from .errors import ConfigurationError, unknown_name

    raise ConfigurationError(unknown_name("thesis figure", number, [f.number for f in THESIS_FIGURES]))


def thesis_figure(number: str, runs: dict, *, truth=None) -> Figure:
    """Thesis Figure ``number`` ("3.1" … "4.10") from ``runs = {(case, scheme): result}``
    (:func:`mmac.thesis.reproduce`), titled "Figure <number>: <caption>".
    ``truth`` defaults to the thesis arm's (θ*, θ_D*, θ_C*) (3.50)."""
    f = _figure_entry(number)
    if f.run not in runs:
        from .errors import ConfigurationError

        raise ConfigurationError(f"Figure {number} shows Case {f.run[0]} {f.run[1]}, which is not among the runs {sorted(runs)}")
    return _DRAW[f.kind](runs[f.run], _thesis_truth() if truth is None else truth, f.title)


def thesis_figure_paths(out_dir, runs) -> dict[str, Path]:
    """{number: path} of the thesis figures that the runs (keys (case, scheme)) allow."""
    return {f.number: Path(out_dir) / f.filename for f in THESIS_FIGURES if tuple(f.run) in set(runs)}


def thesis_figures(runs: dict, out_dir, *, dpi: int = DPI) -> dict[str, Path]:
    """Write every thesis figure whose run is in ``runs`` as ``out_dir/figure_3_1.png`` etc.;
    returns {number: path}. See :data:`THESIS_FIGURES` for what each shows."""
    truth = _thesis_truth()
    out = {}
    for number, path in thesis_figure_paths(out_dir, runs).items():
        out[number] = save_figure(thesis_figure(number, runs, truth=truth), path, dpi=dpi)
    return out


# ============================================================================ any run
def _run_kinds(n_models: int) -> tuple[str, ...]:
    if n_models == 0:  # a fixed controller: no estimates
        return ("tracking",)
    return ("tracking", "theta", "theta_D_C") + (("switching",) if n_models > 1 else ())


def run_figure_paths(out_dir, name: str, n_models: int) -> dict[str, Path]:
    """{kind: path} :func:`run_figures` writes for a run of ``n_models`` models."""
    return {k: Path(out_dir) / f"{name}_{k}.png" for k in _run_kinds(n_models)}


def run_figures(result: SimulationResult, out_dir, name: str, truth=None, *, dpi: int = DPI) -> dict[str, Path]:
    """Write the figures of one run as ``out_dir/<name>_<kind>.png``; returns {kind: path}.

    Kinds: ``tracking`` (e(t)), ``theta`` and ``theta_D_C`` (parameter errors against
    ``truth`` = (θ*, θ_D*, θ_C*) of the plant, or the estimates when None), and
    ``switching`` (σ(t) and J_i(t), when there are several models).
    """
    N = result.n_models
    what = {"tracking": "tracking errors $e(t) = q(t) - q_d(t)$",
            "theta": r"parameter errors $\theta_{(i)} - \theta^*$" if truth is not None else r"estimates $\theta_{(i)}$",
            "theta_D_C": (r"parameter errors $\theta_{D(i)} - \theta_D^*$, $\theta_{C(i)} - \theta_C^*$" if truth is not None
                          else r"estimates $\theta_{D(i)}$, $\theta_{C(i)}$"),
            "switching": "switching index i and costs $J_i(t)$"}
    out = {}
    for kind, path in run_figure_paths(out_dir, name, N).items():
        title = f"{name}: {what[kind]}"
        out[kind] = save_figure(_DRAW[kind](result, truth, title), path, dpi=dpi)
    return out
