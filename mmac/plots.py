"""Figures of a run: tracking, torques, parameter errors, switching index and costs.

Each drawing function takes a :class:`~mmac.results.SimulationResult` and returns a
:class:`matplotlib.figure.Figure` built with matplotlib's object API on an Agg canvas
(no ``pyplot``: no window, no display needed, no global state). Its axes, lines,
labels and titles are there to inspect, as the tests do. Legends sit beside their
panel, never over the traces; in :func:`inertia_parameter_errors`, where each column's
panels share their parameters, legends too large to sit beside every panel are drawn
once under their column (up to 60 entries) and the figure grows to hold them.

- :func:`tracking_errors`: e_j(t) = q_j(t) − q_dj(t), one line per joint.
- :func:`joint_tracking`: q_j(t) against q_dj(t) = q_j − e_j, one panel per joint.
- :func:`torques`: the applied torque u_j(t), one line per joint.
- :func:`parameter_errors`: θ_(i)(t) − θ* (or θ_(i)(t) itself without a truth), one
  panel per model.
- :func:`inertia_parameter_errors`: θ_D(i) − θ_D* (left) and θ_C(i) − θ_C* (right),
  one row per model.
- :func:`switching`: (a) the applied model σ(t), 1-based as in the thesis, and
  (b) the costs J_i(t) (4.16).
- :func:`costs`: (a) J_i(t) on a log scale and (b) J_i / min_k J_k − 1, where costs
  a fraction of a percent apart (Case I's J₁ and J₃) are told apart.
- :func:`overlay`: several runs (e.g. single and multiple models) overlaid: e(t),
  u(t) and q against q_d, one panel per joint and signal.

Units come from the arm (``Robot.joints[i].kind``: "rad" for revolute joints, "m" for
prismatic ones, "rad or m" only for a mixed arm), found from ``result.info["robot"]``
or given as ``robot``. Legends name the parameters when a ``par``
(:class:`~mmac.parametrization.Parametrization`) is given (the leading term of a long
combination plus "…", and each entry's unit, :mod:`mmac.parameter_table`); without one
they read θ₁…θₙ.

:func:`mmac.thesis_figures.thesis_figures` writes the thesis's Figures 3.1–3.6 and
4.1–4.10 from the runs of :func:`mmac.thesis.reproduce` with these drawings;
:func:`run_figures` writes the same kinds of figure for any run (``mmac run``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from cycler import cycler
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import ScaledTranslation

from .errors import ConfigurationError, ShapeError
from .labels import (
    FORCE_UNITS,
    POSITION_UNITS,
    common_unit,
    joint_units,
    model_name,
    parameter_labels,
    parameter_unit_label,
    robot_of,
)
from .plot_events import mark_events, plant_events
from .results import SimulationResult

__all__ = [
    "DRAWINGS",
    "costs",
    "inertia_parameter_errors",
    "joint_tracking",
    "mark_events",
    "overlay",
    "parameter_errors",
    "plant_events",
    "run_figure_paths",
    "signals",
    "run_figures",
    "save_figure",
    "switching",
    "torques",
    "tracking_errors",
]

_WIDTH = 9.0  # inches
_ROW = 2.4  # inches per row of panels
_MAX_LEGEND = 16  # more lines than this: no legend beside a panel
_MAX_COLUMN_LEGEND = 60  # entries of a legend under a column of panels; past it the rest are summarized
_AXIS_MARGIN = 1.0  # inches left of a panel for its tick labels and y-label
_XLABEL_DEPTH = 0.5  # inches below a bottom panel for its tick labels and "t (s)"
DPI = 110


def _figure(rows: int, cols: int = 1, *, title: str | None, row: float = _ROW, sharex: bool = True):
    fig = Figure(figsize=(_WIDTH, 1.0 + row * rows))
    FigureCanvasAgg(fig)  # the Agg canvas: PNGs without a display
    axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex)
    if title:
        fig.suptitle(title, fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return fig, axes


def _row_height(n: int) -> float:
    """Inches per panel row: less for many rows (a 7-joint arm stays about 12 inches tall)."""
    return _ROW if n <= 3 else max(1.5, 10.0 / n)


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
    """A legend beside the panel (right of the axes: it never covers a trace); none past
    :data:`_MAX_LEGEND` lines. Returns whether one was placed."""
    n = len([ln for ln in ax.get_lines() if not ln.get_label().startswith("_")])
    if n == 0 or n > _MAX_LEGEND:
        return False
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7 if n > 5 else 8, ncol=1 + (n - 1) // 8,
              handlelength=1.2, borderaxespad=0.0)
    return True


def _inches(fig: Figure, artist) -> tuple[float, float]:
    """Width and height (inches) of ``artist`` as drawn on ``fig``'s canvas."""
    box = artist.get_window_extent(fig.canvas.get_renderer())
    return box.width / fig.dpi, box.height / fig.dpi


def _side_legend_size(fig: Figure, ax) -> tuple[float, float]:
    """Width and height (inches) of the legend :func:`_legend` would put beside ``ax``
    ((0, 0) for no lines, infinite past :data:`_MAX_LEGEND`, which get none beside the
    panel), measured on a legend made and removed again."""
    n = len([ln for ln in ax.get_lines() if not ln.get_label().startswith("_")])
    if n == 0 or n > _MAX_LEGEND:
        return (0.0, 0.0) if n == 0 else (np.inf, np.inf)
    legend = ax.legend(fontsize=7 if n > 5 else 8, ncol=1 + (n - 1) // 8, handlelength=1.2)
    size = _inches(fig, legend)
    legend.remove()
    return size


def _column_legend(fig: Figure, ax, width: float) -> float:
    """One legend of ``ax``'s lines under ``ax`` (a bottom panel: below its "t (s)"), with
    as many columns as fit in ``width`` inches and at most :data:`_MAX_COLUMN_LEGEND`
    entries (the rest summarized in a last one). Returns its height in inches."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return 0.0
    if len(handles) > _MAX_COLUMN_LEGEND:
        rest = len(handles) - (_MAX_COLUMN_LEGEND - 1)
        handles = handles[:_MAX_COLUMN_LEGEND - 1] + [Line2D([], [], lw=0)]
        labels = labels[:_MAX_COLUMN_LEGEND - 1] + [f"… and {rest} more (not listed)"]
    below = ax.transAxes + ScaledTranslation(0.0, -_XLABEL_DEPTH, fig.dpi_scale_trans)
    for ncol in range(min(6, len(handles)), 0, -1):  # the most columns that fit
        legend = ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=below,
                           fontsize=7, ncol=ncol, handlelength=1.6, borderaxespad=0.0, columnspacing=1.0)
        w, h = _inches(fig, legend)
        if w <= width or ncol == 1:
            return h
        legend.remove()
    return 0.0  # not reached


def _fit_title(fig: Figure, ax, text: str, width: float, fontsize: float = 9) -> None:
    """``ax``'s title ``text``, kept within ``width`` inches: a title "model i (label),
    applied …" too wide for one line goes on two, and a label too wide even then is
    shortened with "…"."""
    def too_wide(s: str) -> bool:
        probe = fig.text(0, 0, s, fontsize=fontsize)
        w = _inches(fig, probe)[0]
        probe.remove()
        return w > width

    if too_wide(text):
        text = text.replace(", applied", "\napplied", 1)
    lines = text.split("\n")
    while too_wide(lines[0]) and len(lines[0]) > 12:  # "model i (a very long lab…)"
        head = lines[0].rstrip(")").removesuffix("…")
        lines[0] = head[:-2].rstrip() + "…" + (")" if lines[0].endswith(")") else "")
    ax.set_title("\n".join(lines), fontsize=fontsize)


def _models(result: SimulationResult, models) -> list[int]:
    N = result.n_models
    return list(range(N)) if models is None else [int(i) for i in models]


def _panel_title(result: SimulationResult, i: int) -> str:
    name = model_name(result.info, i)
    applied = np.flatnonzero(result.sigma == i)
    if result.n_models > 1:
        share = 100.0 * applied.size / max(1, result.sigma.size)
        name += f", applied {share:.0f}% of the time"
    return name


# ============================================================================ drawings
def _joint_lines(result: SimulationResult, values: np.ndarray, symbol: str, unit: str, title, lw: float) -> Figure:
    """One line per joint of ``values`` (T, nv) against t, named ``symbol``_j, about zero, in one panel."""
    fig, axes = _figure(1, title=title)
    ax = axes[0, 0]
    for j in range(values.shape[1]):
        ax.plot(result.t, values[:, j], label=f"${symbol}_{{{j + 1}}}$", lw=lw)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel(f"{symbol} ({unit})")
    return _finish(fig, _legend(ax))


def tracking_errors(result: SimulationResult, *, title: str | None = None, robot=None) -> Figure:
    """Tracking errors e_j(t) = q_j(t) − q_dj(t), one line per joint, in one panel; the
    y-unit from the joint types ("rad", "m", or "rad or m" for a mixed or unknown arm)."""
    unit = common_unit(joint_units(result, robot), POSITION_UNITS, "rad or m")
    return _joint_lines(result, result.e, "e", unit, title, 1.2)


def joint_tracking(result: SimulationResult, *, title: str | None = None, robot=None) -> Figure:
    """q_j(t) (solid) against q_dj(t) = q_j(t) − e_j(t) (dashed), one panel per joint,
    each in its joint's unit; panel titles name the joints when the arm is known."""
    n = result.q.shape[1]
    robot = robot_of(result, robot)
    units = joint_units(result, robot)
    fig, axes = _figure(n, title=title, row=_row_height(n))
    qd = result.q - result.e
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(result.t, result.q[:, j], lw=1.2, label="$q$")
        ax.plot(result.t, qd[:, j], "--", lw=1.0, color="k", label="$q_d$")
        ax.set_ylabel(f"$q_{{{j + 1}}}$ ({units[j] or 'rad or m'})")
        if robot is not None:
            ax.set_title(f"joint {j + 1}: {robot.joints[j].name}", fontsize=8)
    _legend(axes[0, 0])
    return _finish(fig, True)


def torques(result: SimulationResult, *, title: str | None = None, robot=None) -> Figure:
    """The applied torques u_j(t), one line per joint ("N·m" for revolute, "N" for prismatic joints)."""
    return _joint_lines(result, result.u, "u", common_unit(joint_units(result, robot), FORCE_UNITS, "N·m or N"), title, 1.0)


#: the signals the model figures (theta, theta_D_C, switching, costs) draw for a result with models
MODEL_SIGNALS = ("J", "theta", "theta_D", "theta_C")


def extra_signals(names, n_models: int) -> list[str]:
    """The recorded signals that :func:`signals` draws: all of them for a law without
    models, else those the model figures do not (the thesis scheme's s_hat, s_tilde and V
    are the thesis's internals and are drawn only on request)."""
    from .results import LEGACY_SIGNALS

    return [n for n in names if n_models == 0 or n not in LEGACY_SIGNALS]


def signals(result: SimulationResult, names=None, *, title: str | None = None) -> Figure:
    """One panel per recorded signal (``names``, default :func:`extra_signals`), drawn as its
    :class:`~mmac.Signal` spec says: "cost" on a log scale, "index" as steps, per-model
    signals one colour per model; each component a line, labelled from the spec's label."""
    names = extra_signals(result.signals, result.n_models) if names is None else list(names)
    if not names:
        raise ConfigurationError("signals: this result records no signal to draw")
    fig, axes = _figure(len(names), title=title)
    side = False
    for ax, name in zip(axes[:, 0], names):
        if name not in result.signals:
            raise ConfigurationError(f"signals: the result records no signal {name!r} (it has {sorted(result.signals)})")
        spec = result.specs.get(name, {})
        a = np.asarray(result.signals[name], float).reshape(result.t.size, -1)
        label, kind = spec.get("label", name), spec.get("kind", "state")
        per_model = spec.get("per_model", False) and result.n_models > 0
        width = a.shape[1] // result.n_models if per_model else a.shape[1]
        for c in range(a.shape[1]):
            style = {"where": "post"} if kind == "index" else {}
            if per_model:  # one colour per model, its components in shades of it
                i, k = divmod(c, width)
                tag = f"{i + 1}" + (f",{k + 1}" if width > 1 else "")
                style["color"] = colormaps["tab10"].colors[i % 10]
                style["alpha"] = 1.0 - 0.6 * k / max(1, width - 1)
            else:
                tag = f"{c + 1}"
            draw = ax.step if kind == "index" else ax.plot
            draw(result.t, a[:, c], lw=1.0, label=f"{label} [{tag}]" if a.shape[1] > 1 else label, **style)
        finite = a[np.isfinite(a)]
        if kind == "cost" and finite.size and finite.min() >= 0 and finite.max() > 0:
            ax.set_yscale("log", nonpositive="mask")  # a cost starts at J(0) = 0: masked
        unit = spec.get("unit", "")
        ax.set_ylabel(f"{name} ({unit})" if unit else name)
        side = _legend(ax) or side
    axes[-1, 0].set_xlabel("t (s)")
    return _finish(fig, side)


def _estimate_panels(ax, t, est, truth, symbol: str, latex: str, labels=None) -> None:
    """One line per parameter: est[:, k] − truth[k] (or est itself if truth is None);
    ``labels`` (from :func:`parameter_labels`) replace the θ_k symbols. Past 10 lines the
    colours come from the 20 of tab20 (matplotlib's default cycle has 10), past 20 each
    colour again dashed, then dotted: 60 lines told apart."""
    if est.shape[1] > 20:
        ax.set_prop_cycle(cycler(linestyle=["-", "--", ":"]) * cycler(color=colormaps["tab20"].colors))
    elif est.shape[1] > 10:
        ax.set_prop_cycle(color=colormaps["tab20"].colors)
    for k in range(est.shape[1]):
        sub = latex if latex and est.shape[1] == 1 else f"{latex}{k + 1}"  # θ_C alone: no index, as the thesis
        if labels is not None:
            label = labels[k]
        elif truth is None:
            label = f"$\\{symbol}_{{{sub}}}$"
        else:
            label = f"$\\{symbol}_{{{sub}}} - \\{symbol}_{{{sub}}}^*$"
        ax.plot(t, est[:, k] if truth is None else est[:, k] - truth[k], label=label, lw=1.0)
    if truth is not None:
        ax.axhline(0.0, color="0.5", lw=0.6)


def _check_par(par, result: SimulationResult, vectors) -> None:
    """ShapeError when ``par``'s θ, θ_D or θ_C has another size than the result's estimates."""
    if par is None:
        return
    for v in vectors:
        m, have = getattr(par, v).size, getattr(result, v).shape[2]
        if m != have:
            raise ShapeError(f"par: its {v} has {m} entries, the result's {v} estimates have {have} "
                             f"(par is {par!r}: pass the parametrization the run used)")


def parameter_errors(result: SimulationResult, *, truth=None, models=None, title: str | None = None,
                     par=None, names: bool = True) -> Figure:
    """Parameter errors θ_(i)(t) − θ* of the given models (default all, 0-based), one panel each.

    ``truth`` is θ* (m,) or the triple (θ*, θ_D*, θ_C*) (e.g. ``par.thetas_of(plant.dynamic_parameters())``);
    without it the estimates θ_(i)(t) themselves are drawn. ``par``: the parametrization,
    for the parameters' names and units in the legend (:func:`parameter_labels`;
    ``names=False``: symbols and units only); without it the legend reads θ₁…θₙ.
    """
    theta_true = None if truth is None else np.asarray(truth[0] if isinstance(truth, tuple) else truth, float)
    _check_par(par, result, ("theta",))
    labels = None if par is None else parameter_labels(par, "theta", names=names)
    idx = _models(result, models)
    fig, axes = _figure(len(idx), title=title)
    side = False
    unit = parameter_unit_label(par, "theta")
    for ax, i in zip(axes[:, 0], idx):
        _estimate_panels(ax, result.t, result.theta[:, i], theta_true, "theta", "", labels)
        ax.set_ylabel((r"$\theta - \theta^*$" if theta_true is not None else r"$\theta$") + unit)
        if len(idx) > 1:
            ax.set_title(_panel_title(result, i), fontsize=9)
        side |= _legend(ax)
    return _finish(fig, side)


def inertia_parameter_errors(result: SimulationResult, *, truth=None, models=None, title: str | None = None,
                             par=None, names: bool = True) -> Figure:
    """Parameter errors θ_D(i)(t) − θ_D* (left panel) and θ_C(i)(t) − θ_C* (right panel), one row per
    model (default all, 0-based). ``truth`` is (θ*, θ_D*, θ_C*), or None to draw the estimates;
    ``par``, ``names``: as in :func:`parameter_errors`. Small legends sit beside each panel;
    larger ones (many parameters, long names) once under their column
    (:func:`_column_legends`); a model's title too wide for its panel goes on two lines."""
    tD = tC = None
    if truth is not None:
        tD, tC = (np.asarray(x, float) for x in truth[1:3])
    lD = lC = None
    _check_par(par, result, ("theta_D", "theta_C"))
    if par is not None:
        lD, lC = parameter_labels(par, "theta_D", names=names), parameter_labels(par, "theta_C", names=names)
    idx = _models(result, models)
    fig, axes = _figure(len(idx), 2, title=title, row=_row_height(len(idx)))
    uD, uC = parameter_unit_label(par, "theta_D"), parameter_unit_label(par, "theta_C")
    for row, i in zip(axes, idx):
        _estimate_panels(row[0], result.t, result.theta_D[:, i], tD, "theta", "D", lD)
        _estimate_panels(row[1], result.t, result.theta_C[:, i], tC, "theta", "C", lC)
        row[0].set_ylabel((r"$\theta_D - \theta_D^*$" if tD is not None else r"$\theta_D$") + uD)
        row[1].set_ylabel((r"$\theta_C - \theta_C^*$" if tC is not None else r"$\theta_C$") + uC)
    panel = _column_legends(fig, axes)
    if len(idx) > 1:
        for row, i in zip(axes, idx):
            _fit_title(fig, row[0], _panel_title(result, i), panel + _AXIS_MARGIN)
    return _finish(fig, True)


def _column_legends(fig: Figure, axes) -> float:
    """The legends of a grid whose panels in a column draw the same parameters (one row per
    model): beside each panel, as :func:`_legend`, when they are small (together at most
    30 % of the width, each no taller than its row); else one legend per column under the
    grid, the figure made taller to hold it. Returns the width (inches) left to a panel."""
    W, H = fig.get_size_inches()
    rows, cols = axes.shape
    row = (H - 1.0) / rows
    sizes = [_side_legend_size(fig, ax) for ax in axes[0]]
    column = W / cols
    if sum(w for w, _ in sizes) <= 0.3 * W and all(h <= row - 0.2 for _, h in sizes):
        for ax in axes.flat:
            _legend(ax)
        return column - _AXIS_MARGIN - max(w for w, _ in sizes)
    depth = max(_column_legend(fig, ax, column - 0.3) for ax in axes[-1])
    fig.set_size_inches(W, H + depth + 0.2)
    return column - _AXIS_MARGIN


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


#: linear range of the relative-cost axis of :func:`costs` (0.01 %): costs closer than this read as equal
RELATIVE_LINTHRESH = 1e-4


def costs(result: SimulationResult, *, title: str | None = None) -> Figure:
    """(a) The costs J_i(t) (4.16) on a log scale, the applied model's J_σ(t) dotted over
    them, and (b) J_i(t) / min_k J_k(t) − 1 on a symmetric-log scale (linear below
    :data:`RELATIVE_LINTHRESH`): 0 for the cheapest model, so costs 0.41 % apart (Case I's
    J₁ and J₃) are as far apart as costs 400 % apart are from them, a decade per factor 10."""
    N = result.J.shape[1]
    if N == 0:
        raise ConfigurationError("costs: the result has no models (a fixed controller): no costs J_i to draw")
    fig, axes = _figure(2, title=title)
    ax, bx = axes[:, 0]
    J = np.asarray(result.J, float)
    for i in range(N):
        ax.plot(result.t, J[:, i], label=f"$J_{{{i + 1}}}$", lw=1.2)
    applied = J[np.arange(J.shape[0]), np.clip(result.sigma, 0, N - 1)]
    ax.plot(result.t, applied, ":", color="k", lw=1.0, label=r"$J_\sigma$ (applied)")
    ax.set_yscale("log")
    ax.set_ylabel("$J_i$ (log)")
    ax.set_title("(a) cost functions $J_i(t)$ (4.16)", fontsize=9)
    with np.errstate(divide="ignore", invalid="ignore"):
        low = J.min(axis=1, keepdims=True)
        rel = np.where(low > 0, J / low - 1.0, np.nan)
    for i in range(N):
        bx.plot(result.t, rel[:, i], label=f"$J_{{{i + 1}}}$", lw=1.2)
    bx.set_yscale("symlog", linthresh=RELATIVE_LINTHRESH)
    bx.set_ylabel(r"$J_i / \min_k J_k - 1$")
    bx.set_title(r"(b) relative to the cheapest model (0: the cheapest; $10^{-2}$: 1 % more)", fontsize=9)
    _legend(ax)
    _legend(bx)
    return _finish(fig, True)


_SIGNALS = {"e": ("e", "tracking error"), "u": ("u", "torque"), "q": ("q", "position")}


def overlay(results: dict, *, signals=("e",), title: str | None = None, robot=None) -> Figure:
    """Several runs overlaid, one line per run (labelled by its key, e.g. ``{"single": r1,
    "multiple (N = 3)": r2}``): a grid of one row per joint and one column per signal of
    ``signals`` ("e": e_j(t), "u": u_j(t), "q": q_j(t), with q_dj(t) of the first run
    dashed in black). The runs need the same number of joints, not the same time grid.

    Raises:
        ConfigurationError: no runs, a run that is not a SimulationResult, an unknown signal.
        ShapeError: runs with different numbers of joints.
    """
    if not isinstance(results, dict) or not results:
        raise ConfigurationError("overlay: results must be a non-empty dict {label: SimulationResult}")
    for label, res in results.items():
        if not isinstance(res, SimulationResult):
            raise ConfigurationError(f"overlay: results[{label!r}] is a {type(res).__name__}, not a SimulationResult")
    signals = (signals,) if isinstance(signals, str) else tuple(signals)
    for s in signals:
        if s not in _SIGNALS:
            from .errors import unknown_name

            raise ConfigurationError("overlay: " + unknown_name("signal", s, list(_SIGNALS)))
    first_label, first = next(iter(results.items()))
    n = first.q.shape[1]
    for label, res in results.items():
        if res.q.shape[1] != n:
            raise ShapeError(f"overlay: results[{label!r}] has {res.q.shape[1]} joints, results[{first_label!r}] has {n}")
    units = joint_units(first, robot)
    fig, axes = _figure(n, len(signals), title=title, row=_row_height(n))
    for c, s in enumerate(signals):
        for j in range(n):
            ax = axes[j, c]
            if s == "q":
                ax.plot(first.t, first.q[:, j] - first.e[:, j], "--", color="k", lw=1.0, label="$q_d$")
            for label, res in results.items():
                ax.plot(res.t, getattr(res, s)[:, j], lw=1.1, label=str(label))
            if s != "q":
                ax.axhline(0.0, color="0.5", lw=0.6)
            unit = (units[j] or "rad or m") if s != "u" else (FORCE_UNITS.get(units[j]) or "N·m or N")
            ax.set_ylabel(f"${s}_{{{j + 1}}}$ ({unit})")
            if j == 0:
                ax.set_title(_SIGNALS[s][1], fontsize=9)
    handles = {}
    for ax in axes[0]:  # one legend for the figure (q_d and the runs), beside the top-right panel
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    axes[0, -1].legend(list(handles.values()), list(handles), loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8,
                       handlelength=1.2, borderaxespad=0.0)
    return mark_events(_finish(fig, True), list(results.values()))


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


#: How each figure kind is drawn from one result: kind -> (result, truth, title, par) -> Figure.
DRAWINGS = {
    "tracking": lambda res, truth, title, par: tracking_errors(res, title=title),
    "joints": lambda res, truth, title, par: joint_tracking(res, title=title),
    "torque": lambda res, truth, title, par: torques(res, title=title),
    "theta": lambda res, truth, title, par: parameter_errors(res, truth=truth, title=title, par=par),
    "theta_D_C": lambda res, truth, title, par: inertia_parameter_errors(res, truth=truth, title=title, par=par),
    "switching": lambda res, truth, title, par: switching(res, title=title),
    "costs": lambda res, truth, title, par: costs(res, title=title),
    "signals": lambda res, truth, title, par: signals(res, title=title),
}


# ============================================================================ any run
#: the signals each estimate figure draws (a law that records fewer has not the figure)
_NEEDS = {"theta": ("theta",), "theta_D_C": ("theta_D", "theta_C"), "switching": ("J",), "costs": ("J",)}


def _run_kinds(n_models: int, signal_names=None) -> tuple[str, ...]:
    names = () if signal_names is None else tuple(signal_names)
    extra = ("signals",) if extra_signals(names, n_models) else ()
    if n_models == 0:  # a law without models: no model estimates
        return ("tracking", "joints", "torque") + extra
    kinds = ("tracking", "joints", "torque", "theta", "theta_D_C") + (("switching", "costs") if n_models > 1 else ())
    if signal_names is not None:  # only the figures the recorded signals allow (no θ_D, θ_C: no theta_D_C)
        kinds = tuple(k for k in kinds if all(s in names for s in _NEEDS.get(k, ())))
    return kinds + extra


def run_figure_paths(out_dir, name: str, n_models: int, signal_names=None) -> dict[str, Path]:
    """{kind: path} :func:`run_figures` writes for a run of ``n_models`` models whose
    controller records the signals ``signal_names`` (None: those of the thesis scheme)."""
    return {k: Path(out_dir) / f"{name}_{k}.png" for k in _run_kinds(n_models, signal_names)}


def run_figures(result: SimulationResult, out_dir, name: str, truth=None, *, par=None, dpi: int = DPI) -> dict[str, Path]:
    """Write the figures of one run as ``out_dir/<name>_<kind>.png``; returns {kind: path}.

    Kinds: ``tracking`` (e(t)), ``joints`` (q against q_d), ``torque`` (u(t)), ``theta``
    and ``theta_D_C`` (parameter errors against ``truth`` = (θ*, θ_D*, θ_C*) of the plant,
    or the estimates when None; legends with the parameter names when ``par`` is given),
    and ``switching`` (σ(t) and J_i(t)) and ``costs`` (:func:`costs`) when there are
    several models; ``signals`` (:func:`signals`) for what else the controller records.
    Plant events (``result.info["events"]``) are dotted vertical lines in every panel
    (:func:`mark_events`).
    """
    N = result.n_models
    what = {"tracking": "tracking errors $e(t) = q(t) - q_d(t)$",
            "joints": "joint positions $q(t)$ against $q_d(t)$",
            "torque": "torques $u(t)$",
            "theta": r"parameter errors $\theta_{(i)} - \theta^*$" if truth is not None else r"estimates $\theta_{(i)}$",
            "theta_D_C": (r"parameter errors $\theta_{D(i)} - \theta_D^*$, $\theta_{C(i)} - \theta_C^*$" if truth is not None
                          else r"estimates $\theta_{D(i)}$, $\theta_{C(i)}$"),
            "switching": "switching index i and costs $J_i(t)$",
            "costs": "costs $J_i(t)$, log scale and relative to the cheapest",
            "signals": "the controller's recorded signals"}
    out = {}
    for kind, path in run_figure_paths(out_dir, name, N, tuple(result.signals)).items():
        title = f"{name}: {what[kind]}"
        out[kind] = save_figure(mark_events(DRAWINGS[kind](result, truth, title, par), result), path, dpi=dpi)
    return out
