"""The thesis's figures (Ch. 3.4, 4.5) from its runs, with their numbers and captions,
and the figures of those runs that the thesis does not have (:data:`THESIS_EXTRAS`).
The drawings themselves are :mod:`mmac.plots`'s."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from .errors import ConfigurationError
from .plots import (
    DPI,
    DRAWINGS,
    inertia_parameter_errors,
    overlay,
    parameter_errors,
    save_figure,
)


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



def _thesis_par():
    from . import thesis
    from .robot import load_robot

    return thesis.parametrization(load_robot("thesis_2link"))


def _thesis_truth():
    par = _thesis_par()
    return par.theta, par.theta_D, par.theta_C


def _figure_entry(number: str) -> ThesisFigure:
    for f in THESIS_FIGURES:
        if f.number == number:
            return f
    from .errors import unknown_name

    raise ConfigurationError(unknown_name("thesis figure", number, [f.number for f in THESIS_FIGURES]))


def thesis_figure(number: str, runs: dict, *, truth=None, par=None) -> Figure:
    """Thesis Figure ``number`` ("3.1" … "4.10") from ``runs = {(case, scheme): result}``
    (:func:`mmac.thesis.reproduce`), titled "Figure <number>: <caption>".
    ``truth`` defaults to the thesis arm's (θ*, θ_D*, θ_C*) (3.50); the legends carry the
    thesis's symbols θ1…θ5 and each one's unit (from ``par``, default the thesis arm's)."""
    f = _figure_entry(number)
    if f.run not in runs:
        raise ConfigurationError(f"Figure {number} shows Case {f.run[0]} {f.run[1]}, which is not among the runs {sorted(runs)}")
    par = _thesis_par() if par is None else par
    truth = (par.theta, par.theta_D, par.theta_C) if truth is None else truth
    res = runs[f.run]
    if f.kind == "theta":
        return parameter_errors(res, truth=truth, title=f.title, par=par, names=False)
    if f.kind == "theta_D_C":
        return inertia_parameter_errors(res, truth=truth, title=f.title, par=par, names=False)
    return DRAWINGS[f.kind](res, truth, f.title, None)


@dataclass(frozen=True)
class ThesisExtra:
    """A figure of the thesis runs that the thesis does not have: ``key`` (its file stem
    in the figures folder), the runs it needs, and how it is drawn from them."""

    key: str
    runs: tuple[tuple[str, str], ...]
    kind: str
    title: str

    @property
    def filename(self) -> str:
        return f"{self.key}.png"


def _extras() -> tuple[ThesisExtra, ...]:
    from .thesis import CASES, RUNS

    out = []
    for case in CASES:
        for scheme in ("single", "multiple"):
            if (case, scheme) not in RUNS:
                continue
            what = f"Case {case}, {scheme}-model scheme"
            out.append(ThesisExtra(f"tracking_{case}_{scheme}", ((case, scheme),), "joints",
                                   f"Joint positions $q(t)$ against $q_d(t)$ ({what})"))
            out.append(ThesisExtra(f"torque_{case}_{scheme}", ((case, scheme),), "torque", f"Torques $u(t)$ ({what})"))
        if (case, "multiple") in RUNS:
            out.append(ThesisExtra(f"costs_{case}", ((case, "multiple"),), "costs",
                                   f"Costs $J_i(t)$, log scale and relative to the cheapest (Case {case})"))
        if (case, "single") in RUNS and (case, "multiple") in RUNS:
            out.append(ThesisExtra(f"overlay_{case}", ((case, "single"), (case, "multiple")), "overlay",
                                   f"Single and multiple models overlaid: $q$ vs $q_d$, $e(t)$, $u(t)$ (Case {case})"))
    return tuple(out)


#: Figures of the thesis runs beside Figures 3.1–4.10 (not in the thesis): per run
#: ``tracking_<case>_<scheme>`` (q against q_d, :func:`joint_tracking`) and
#: ``torque_<case>_<scheme>`` (u(t), :func:`torques`); per multiple-model run
#: ``costs_<case>`` (:func:`costs`); per case with both schemes ``overlay_<case>``
#: (:func:`overlay` of q, e, u).
THESIS_EXTRAS: tuple[ThesisExtra, ...] = _extras()


def _draw_extra(x: ThesisExtra, runs: dict) -> Figure:
    if x.kind == "overlay":
        return overlay({f"{s}-model": runs[(c, s)] for c, s in x.runs}, signals=("q", "e", "u"), title=x.title)
    return DRAWINGS[x.kind](runs[x.runs[0]], None, x.title, None)


def thesis_figure_paths(out_dir, runs) -> dict[str, Path]:
    """{number or key: path} of the thesis figures, then of the :data:`THESIS_EXTRAS`, that
    the runs (keys (case, scheme)) allow."""
    have = {tuple(r) for r in runs}
    out = {f.number: Path(out_dir) / f.filename for f in THESIS_FIGURES if tuple(f.run) in have}
    out.update({x.key: Path(out_dir) / x.filename for x in THESIS_EXTRAS if set(x.runs) <= have})
    return out


def thesis_figures(runs: dict, out_dir, *, dpi: int = DPI) -> dict[str, Path]:
    """Write every thesis figure whose run is in ``runs`` as ``out_dir/figure_3_1.png`` etc.,
    and the :data:`THESIS_EXTRAS` beside them (``out_dir/tracking_I_single.png``,
    ``overlay_I.png``...); returns {number or key: path}. See :data:`THESIS_FIGURES`."""
    par = _thesis_par()
    truth = par.theta, par.theta_D, par.theta_C
    extras = {x.key: x for x in THESIS_EXTRAS}
    out = {}
    for key, path in thesis_figure_paths(out_dir, runs).items():
        fig = _draw_extra(extras[key], runs) if key in extras else thesis_figure(key, runs, truth=truth, par=par)
        out[key] = save_figure(fig, path, dpi=dpi)
    return out


__all__ = ["THESIS_EXTRAS", "THESIS_FIGURES", "ThesisExtra", "ThesisFigure", "thesis_figure", "thesis_figure_paths",
           "thesis_figures"]
