"""The figures a control engineer looks for (issue 19, items 5–6): q against q_d, u(t),
the costs on log scales, runs overlaid, legends beside the traces, units from the joint
types and the parameters' names and units in the legends.

Checked on the matplotlib objects (lines, their data, scales, labels) and, for the legend
placement, in display coordinates after drawing.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac import plots, thesis_figures
from mmac.errors import ConfigurationError, ShapeError

T_FINAL, DT = 0.6, 5e-3


@pytest.fixture(scope="module")
def runs():
    _, runs = th.reproduce(t_final=T_FINAL, dt=DT, jobs=1, cases=["I"])
    return runs


@pytest.fixture(scope="module")
def thesis_par():
    return th.parametrization(mmac.load_robot("thesis_2link"))


def data_lines(ax):
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def fake_result(t, nv, N, m, *, m_D=3, m_C=1, info=None, rng=None):
    """A SimulationResult with random signals of the given sizes (no simulation)."""
    rng = np.random.default_rng(0) if rng is None else rng
    K = t.size
    r = rng.standard_normal
    return mmac.SimulationResult(
        t=t, q=r((K, nv)), dq=r((K, nv)), e=r((K, nv)), u=r((K, nv)), sigma=np.zeros(K, int),
        signals=dict(J=np.abs(r((K, N))) + 1, theta=r((K, N, m)), theta_D=r((K, N, m_D)), theta_C=r((K, N, m_C)),
                     s_hat=r((K, N, nv)), s_tilde=r((K, N, nv)), V=r((K, N))), info=info or {"N": N})


URDF_LINK = """  <link name="{name}"><inertial><mass value="1.0"/><origin xyz="0.05 0 0"/>
    <inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
"""
URDF_JOINT = """  <joint name="j{k}" type="{kind}"><parent link="{parent}"/><child link="l{k}"/>
    <origin xyz="0.2 0 0"/><axis xyz="{axis}"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
"""


def arm(tmp_path, kinds) -> mmac.Robot:
    """A small arm with joints of the given kinds (revolute about z, prismatic along x)."""
    parts = ['<robot name="arm">\n  <link name="base"/>\n']
    for k, kind in enumerate(kinds, 1):
        parts.append(URDF_LINK.format(name=f"l{k}"))
        parts.append(URDF_JOINT.format(k=k, kind=kind, parent="base" if k == 1 else f"l{k - 1}",
                                       axis="1 0 0" if kind == "prismatic" else "0 0 1"))
    path = tmp_path / f"arm_{'_'.join(kinds)}.urdf"
    path.write_text("".join(parts) + "</robot>\n")
    return mmac.load_robot(path)


# ============================================================================ units
def test_thesis_arm_errors_and_torques_in_rad_and_newton_metres(runs):
    res = runs[("I", "multiple")]
    assert plots.tracking_errors(res).axes[0].get_ylabel() == "e (rad)"
    assert plots.torques(res).axes[0].get_ylabel() == "u (N·m)"
    fig = plots.joint_tracking(res)
    assert [ax.get_ylabel() for ax in fig.axes] == ["$q_{1}$ (rad)", "$q_{2}$ (rad)"]


@pytest.mark.parametrize("kinds, e_unit, u_unit", [
    (("prismatic", "prismatic"), "m", "N"),
    (("revolute", "prismatic"), "rad or m", "N·m or N"),
    (("continuous", "revolute"), "rad", "N·m"),
])
def test_units_follow_the_joint_kinds(tmp_path, kinds, e_unit, u_unit):
    robot = arm(tmp_path, kinds)
    assert [j.kind for j in robot.joints] == list(kinds)
    res = fake_result(np.linspace(0, 1, 5), 2, 1, 4, info={"robot": {"name": "arm", "urdf": str(robot.urdf_path)}})
    assert plots.tracking_errors(res).axes[0].get_ylabel() == f"e ({e_unit})"  # the arm found from result.info
    assert plots.torques(res, robot=robot).axes[0].get_ylabel() == f"u ({u_unit})"
    per_joint = ["m" if k == "prismatic" else "rad" for k in kinds]
    assert [ax.get_ylabel() for ax in plots.joint_tracking(res).axes] == [
        f"$q_{{{j + 1}}}$ ({u})" for j, u in enumerate(per_joint)]


def test_unknown_arm_says_rad_or_m():
    res = fake_result(np.linspace(0, 1, 5), 2, 1, 4)  # no info["robot"]
    assert plots.tracking_errors(res).axes[0].get_ylabel() == "e (rad or m)"
    assert plots.torques(res).axes[0].get_ylabel() == "u (N·m or N)"


# ============================================================================ new figures
def test_joint_tracking_draws_q_against_q_d_per_joint(runs):
    res = runs[("I", "single")]
    fig = plots.joint_tracking(res, title="q vs q_d")
    assert fig._suptitle.get_text() == "q vs q_d" and len(fig.axes) == 2
    for j, ax in enumerate(fig.axes):
        q, qd = data_lines(ax)
        np.testing.assert_array_equal(q.get_ydata(), res.q[:, j])
        np.testing.assert_array_equal(qd.get_ydata(), res.q[:, j] - res.e[:, j])
        assert q.get_label() == "$q$" and qd.get_label() == "$q_d$" and qd.get_linestyle() == "--"
        assert ax.get_title() == f"joint {j + 1}: {mmac.load_robot('thesis_2link').joints[j].name}"
    # q_d(t) is the thesis's desired trajectory (Case I: constant [π, π/2])
    np.testing.assert_allclose(data_lines(fig.axes[0])[1].get_ydata(), np.pi, atol=1e-12)


def test_torques_one_line_per_joint(runs):
    res = runs[("I", "multiple")]
    (ax,) = plots.torques(res).axes
    lines = data_lines(ax)
    assert [ln.get_label() for ln in lines] == ["$u_{1}$", "$u_{2}$"]
    for j, ln in enumerate(lines):
        np.testing.assert_array_equal(ln.get_ydata(), res.u[:, j])


def test_costs_log_scales_tell_j1_from_j3(runs):
    """Case I: J₁ and J₃ end a fraction of a percent to tens of percent apart; on the linear J
    axis of Fig. 4.4 they are a few pixels apart, on the relative panel a decade or more."""
    res = runs[("I", "multiple")]
    fig = plots.costs(res)
    ax, bx = fig.axes
    assert ax.get_yscale() == "log" and bx.get_yscale() == "symlog"
    J = data_lines(ax)
    assert [ln.get_label() for ln in J] == ["$J_{1}$", "$J_{2}$", "$J_{3}$", r"$J_\sigma$ (applied)"]
    np.testing.assert_array_equal(J[3].get_ydata(), res.J[np.arange(res.t.size), res.sigma])
    rel = data_lines(bx)
    low = res.J.min(axis=1)
    k = res.t.size - 1
    for i, ln in enumerate(rel):
        np.testing.assert_allclose(ln.get_ydata()[k], res.J[k, i] / low[k] - 1)
    fig.canvas.draw()
    y = lambda axis, line: axis.transData.transform((res.t[k], line.get_ydata()[k]))[1]  # noqa: E731
    apart_rel = abs(y(bx, rel[0]) - y(bx, rel[2]))
    sw = plots.switching(res)
    sw.canvas.draw()
    lin = data_lines(sw.axes[1])
    apart_lin = abs(y(sw.axes[1], lin[0]) - y(sw.axes[1], lin[2]))
    assert apart_rel > 40 and apart_rel > 2 * apart_lin  # pixels


def test_costs_need_models():
    res = fake_result(np.linspace(0, 1, 5), 2, 0, 4)
    with pytest.raises(ConfigurationError, match="no models"):
        plots.costs(res)


def test_overlay_runs_per_joint_and_signal(runs):
    both = {"single": runs[("I", "single")], "multiple (N = 3)": runs[("I", "multiple")]}
    fig = plots.overlay(both, signals=("q", "e", "u"), title="overlaid")
    assert len(fig.axes) == 6  # 2 joints x 3 signals
    grid = np.array(fig.axes).reshape(2, 3)
    for j in range(2):
        q_ax, e_ax, u_ax = grid[j]
        assert [ln.get_label() for ln in data_lines(q_ax)] == ["$q_d$", "single", "multiple (N = 3)"]
        for ln, res in zip(data_lines(e_ax), both.values()):
            np.testing.assert_array_equal(ln.get_ydata(), res.e[:, j])
        for ln, res in zip(data_lines(u_ax), both.values()):
            np.testing.assert_array_equal(ln.get_ydata(), res.u[:, j])
        assert q_ax.get_ylabel() == f"$q_{{{j + 1}}}$ (rad)" and u_ax.get_ylabel() == f"$u_{{{j + 1}}}$ (N·m)"
    legend = grid[0, 2].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["$q_d$", "single", "multiple (N = 3)"]
    (e_only,) = plots.overlay(both, signals="e", title=None).axes[:1]
    assert e_only.get_ylabel() == "$e_{1}$ (rad)"


def test_overlay_rejects_bad_input(runs):
    res = runs[("I", "single")]
    with pytest.raises(ConfigurationError, match="non-empty dict"):
        plots.overlay({})
    with pytest.raises(ConfigurationError, match=r"results\['x'\] is a str"):
        plots.overlay({"x": "not a result"})
    with pytest.raises(ConfigurationError, match="unknown signal 'v'"):
        plots.overlay({"a": res}, signals=("v",))
    other = fake_result(np.linspace(0, 1, 5), 3, 1, 4)
    with pytest.raises(ShapeError, match=r"results\['b'\] has 3 joints, results\['a'\] has 2"):
        plots.overlay({"a": res, "b": other})


# ============================================================================ legends
def _legend_covers_data(fig) -> list[str]:
    """Legends whose box (display coordinates) holds a plotted point of any panel, or
    overlaps its own panel."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    bad = []
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        if box.overlaps(ax.get_window_extent(renderer)):
            bad.append(f"{ax.get_title()}: legend overlaps its panel")
        for other in fig.axes:
            for ln in other.get_lines():
                xy = other.transData.transform(np.column_stack([ln.get_xdata(), ln.get_ydata()]))
                xy = xy[np.all(np.isfinite(xy), axis=1)]
                inside = ((xy[:, 0] >= box.x0) & (xy[:, 0] <= box.x1) & (xy[:, 1] >= box.y0) & (xy[:, 1] <= box.y1))
                if inside.any():
                    bad.append(f"{ax.get_title()}: legend covers {ln.get_label()} of {other.get_title()}")
    return bad


@pytest.mark.parametrize("number", ["4.2", "4.3", "4.4", "3.1"])
def test_thesis_legends_do_not_cover_traces(runs, number):
    fig = thesis_figures.thesis_figure(number, runs)
    assert any(ax.get_legend() is not None for ax in fig.axes)
    assert _legend_covers_data(fig) == []


def test_new_figures_legends_do_not_cover_traces(runs):
    both = {"single": runs[("I", "single")], "multiple": runs[("I", "multiple")]}
    for fig in (plots.costs(both["multiple"]), plots.joint_tracking(both["single"]), plots.torques(both["multiple"]),
                plots.overlay(both, signals=("q", "e", "u"))):
        assert _legend_covers_data(fig) == []


def _layout_problems(fig) -> list[str]:
    """What makes a figure unreadable: a warning while laying it out ("axes sizes collapsed
    to zero"), a panel under 2 × 1 inches or under a quarter of the figure's width, a
    panel's title, labels, ticks or legend outside the figure."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fig.canvas.draw()
    bad = [f"warning: {w.message}" for w in caught]
    renderer, page = fig.canvas.get_renderer(), fig.bbox
    W, H = fig.get_size_inches()
    for k, ax in enumerate(fig.axes):
        pos = ax.get_position()
        if pos.width < 0.25 or pos.width * W < 2.0 or pos.height * H < 1.0:
            bad.append(f"axes {k}: {pos.width * W:.2f} x {pos.height * H:.2f} inches")
        box = ax.get_tightbbox(renderer)  # with the title, tick labels, axis labels and legend
        if box.x0 < page.x0 - 1 or box.y0 < page.y0 - 1 or box.x1 > page.x1 + 1 or box.y1 > page.y1 + 1:
            bad.append(f"axes {k} ({ax.get_title()!r}): {box} leaves the figure {page}")
    return bad


def _legend_entries(fig) -> set[str]:
    return {t.get_text() for ax in fig.axes if ax.get_legend() is not None for t in ax.get_legend().get_texts()}


@pytest.mark.parametrize("known", [None, -1], ids=["kinova-34-31", "kinova-payload-10-10"])
def test_theta_D_C_figure_stays_readable_for_many_parameters(known):
    """Kinova's θ_D, θ_C (34 and 31 parameters; 10 and 10 with a payload): every panel
    keeps its size, no text leaves the figure, every parameter is named in a legend."""
    robot = mmac.load_robot("kinova")
    par = mmac.parametrize(robot) if known is None else mmac.parametrize(robot, known=robot.link_names[:known])
    labels = ["0 kg", "1.5 kg", "3 kg, the heaviest payload guess of the three"]
    res = fake_result(np.linspace(0, 1, 21), 6, 3, par.m, m_D=par.m_D, m_C=par.m_C, info={"N": 3, "models": labels})
    fig = plots.inertia_parameter_errors(res, par=par, title="kinova: estimates $\\theta_{D(i)}$, $\\theta_{C(i)}$")
    assert len(fig.axes) == 6
    assert _layout_problems(fig) == []
    entries = _legend_entries(fig)
    assert set(plots.parameter_labels(par, "theta_D")) <= entries and set(plots.parameter_labels(par, "theta_C")) <= entries
    assert "(3 kg" in fig.axes[4].get_title()  # the long label is there, on two lines or shortened


@pytest.mark.parametrize("m_D,m_C,N", [(1, 1, 6), (17, 2, 2), (60, 60, 3), (75, 1, 1)])
def test_theta_D_C_figure_layout_for_any_size(m_D, m_C, N):
    res = fake_result(np.linspace(0, 1, 21), 2, N, 5, m_D=m_D, m_C=m_C)
    fig = plots.inertia_parameter_errors(res, truth=(np.zeros(5), np.zeros(m_D), np.zeros(m_C)))
    assert _layout_problems(fig) == []
    texts = [t.get_text() for t in fig.axes[-2].get_legend().get_texts()] if m_D > 16 else []
    if m_D > 60:  # 59 named, the rest summarized
        assert len(texts) == 60 and texts[-1] == f"… and {m_D - 59} more (not listed)"
    elif m_D > 16:  # one legend per column, under the grid
        assert len(texts) == m_D and fig.axes[0].get_legend() is None


# ============================================================================ parameter names
def legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_thesis_figures_legends_carry_symbols_and_units(runs):
    fig = thesis_figures.thesis_figure("4.2", runs)
    assert legend_texts(fig.axes[1]) == [r"$\theta_{1}$ [kg·m²]", r"$\theta_{2}$ [kg·m²]", r"$\theta_{3}$ [SI]",
                                         r"$\theta_{4}$ [N·m]", r"$\theta_{5}$ [N·m]"]
    assert fig.axes[1].get_ylabel() == r"$\theta - \theta^*$ (units in legend)"
    fig = thesis_figures.thesis_figure("4.3", runs)
    assert legend_texts(fig.axes[3]) == [r"$\theta_{C}$ [SI]"]
    assert legend_texts(fig.axes[2])[0] == r"$\theta_{D1}$ [kg·m²]"


def test_legends_name_the_parameters(runs, thesis_par):
    res = runs[("I", "multiple")]
    fig = plots.parameter_errors(res, truth=(thesis_par.theta,), par=thesis_par)
    texts = legend_texts(fig.axes[0])
    # declared labels ("theta1") show their combination, shortened to the leading term
    assert texts == [r"$\theta_{1}$ link1.Izz … [kg·m²]", r"$\theta_{2}$ link2.Izz [kg·m²]",
                     r"$\theta_{3}$ 0.26 link2.mx [SI]", r"$\theta_{4}$ 9.81 link1.mx … [N·m]",
                     r"$\theta_{5}$ 9.81 link2.mx [N·m]"]
    fig = plots.inertia_parameter_errors(res, par=thesis_par)  # named: too wide beside the panels, one under each column
    assert fig.axes[1].get_legend() is None
    assert legend_texts(fig.axes[-1]) == [r"$\theta_{C}$ 0.26 link2.mx [SI]"]
    assert fig.axes[1].get_ylabel() == r"$\theta_C$ (SI)"


def test_long_names_shortened_and_unique():
    robot = mmac.load_robot("ur5")
    par = mmac.parametrize(robot)
    labels = plots.parameter_labels(par, "theta")
    assert len(labels) == par.m and len(set(labels)) == par.m
    names = [lab.split(" ", 1)[1].rsplit(" [", 1)[0] for lab in labels]  # without symbol and unit
    assert len(set(names)) == par.m  # the names alone are unique too
    for name, full in zip(names, par.theta_names):
        head = name.removesuffix(" (gravity)")
        assert head == full or (head.endswith(" …") and full.startswith(head.removesuffix(" …")) and len(head) < len(full))
    assert any(n.endswith(" …") for n in names)
    # the same combination in both θ blocks (wrist_1_link.mx): the gravity one is marked
    k_g = par.theta_names.index("wrist_1_link.mx", par.gravity.start)
    assert names[k_g] == "wrist_1_link.mx (gravity)"
    res = fake_result(np.linspace(0, 1, 5), 6, 2, par.m, m_D=par.m_D, m_C=par.m_C)
    fig = plots.parameter_errors(res, par=par)
    assert len(data_lines(fig.axes[0])) == par.m and fig.axes[0].get_legend() is None  # 44 lines: no legend
    tool = mmac.parametrize(robot, known=robot.link_names[:-1])
    res = fake_result(np.linspace(0, 1, 5), 6, 1, tool.m, m_D=tool.m_D, m_C=tool.m_C)
    fig = plots.parameter_errors(res, par=tool)
    texts = legend_texts(fig.axes[0])
    assert r"$\theta_{2}$ wrist_3_link.m [kg]" in texts and r"$\theta_{13}$ wrist_3_link.m (gravity) [kg]" in texts


def test_run_figures_with_par_name_the_parameters(runs, thesis_par, tmp_path):
    paths = plots.run_figures(runs[("I", "multiple")], tmp_path, "r", par=thesis_par)
    assert {"joints", "torque", "costs"} <= set(paths)
    assert all(p.is_file() for p in paths.values())


def test_a_parametrization_of_another_size_is_refused(runs):
    ur5 = mmac.parametrize(mmac.load_robot("ur5"))
    with pytest.raises(ShapeError, match=r"par: its theta has 44 entries, the result's theta estimates have 5"):
        plots.parameter_errors(runs[("I", "single")], par=ur5)
    with pytest.raises(ShapeError, match=r"its theta_D has \d+ entries, the result's theta_D estimates have 3"):
        plots.inertia_parameter_errors(runs[("I", "single")], par=ur5)
