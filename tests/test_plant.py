"""The plant beyond the rigid arm: events (payloads picked up and put down, scaled links),
friction, sensor noise and delay (mmac/plant.py), from Python and from TOML."""

import numpy as np
import pytest

import mmac
import mmac.thesis as th
from mmac.config import parse_config
from mmac.plant import Friction, PlantPhases

DT = 1e-3


@pytest.fixture(scope="module")
def robot():
    return mmac.load_robot("thesis_2link")


def _fd_rk4(plant, q, dq, u, h, friction=None):
    """One RK4 step of q̈ = FD(q, q̇, u − τ_f(q̇)) with u held, written out by hand."""
    def f(q, dq):
        tau = u if friction is None else u - friction(dq)
        return plant.forward_dynamics(q, dq, tau)

    a1 = f(q, dq)
    a2 = f(q + h / 2 * dq, dq + h / 2 * a1)
    a3 = f(q + h / 2 * (dq + h / 2 * a1), dq + h / 2 * a2)
    a4 = f(q + h * (dq + h / 2 * a2), dq + h * a3)
    v2, v3, v4 = dq + h / 2 * a1, dq + h / 2 * a2, dq + h * a3
    return q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4), dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


def _run(robot, method="sampled", t_final=0.6, **kw):
    c = th.controller("I", "multiple", robot=robot, dt=DT)
    return mmac.simulate(robot, c, c.trajectory, th.Q0, th.DQ0, t_final=t_final, dt=DT, method=method, **kw), c


PAYLOAD = mmac.Payload(1.5, com=(0.1, 0.02, 0.0), inertia=np.diag([1e-3, 2e-3, 3e-3]), link="link2")


def _step_error(plant, res, k):
    """|Δ| between the recorded state at tick k + 1 and one RK4 step of ``plant`` from tick k."""
    q1, dq1 = _fd_rk4(plant, res.q[k], res.dq[k], res.u[k], DT)
    return max(np.abs(q1 - res.q[k + 1]).max(), np.abs(dq1 - res.dq[k + 1]).max())


def test_pick_up_and_put_down_change_the_plant_at_exactly_their_ticks(robot):
    """Sampled loop: every step from tick k is one RK4 step of the plant of phase k (the
    arm before the pick-up tick, Robot.with_payload's arm from it until the put-down
    tick, the arm again after), and not of the other plant: D, C and φ jump at the tick."""
    carrying = PAYLOAD.on(robot)
    res, _ = _run(robot, events=[mmac.PlantEvent(0.2004, payload=PAYLOAD), mmac.PlantEvent(0.4, drop=True)])
    up, down = 200, 400
    assert [(e["tick"], e["what"]) for e in res.info["events"]] == [(up, "pick-up"), (down, "put-down")]
    assert res.info["events"][0]["mass"] == 1.5 and res.info["events"][0]["link"] == "link2"
    for k in (0, up - 2, up - 1, down, down + 5):
        assert _step_error(robot, res, k) < 1e-12, k
        assert _step_error(carrying, res, k) > 1e-9, k
    for k in (up, up + 1, down - 1):
        assert _step_error(carrying, res, k) < 1e-12, k
        assert _step_error(robot, res, k) > 1e-9, k


def test_payload_event_matches_a_plant_that_carries_it(robot):
    """The mass matrix, Coriolis and gravity of the phase after a pick-up are those of
    Robot.with_payload, and different from the arm's."""
    phases = PlantPhases(robot, [mmac.PlantEvent(0.1, payload=PAYLOAD)], DT, 1000)
    assert phases.ticks == [0, 100]
    after, ref = phases.robots[1], robot.with_payload(1.5, PAYLOAD.com, PAYLOAD.inertia, link="link2")
    q, dq = np.array([0.3, -0.7]), np.array([0.5, 1.1])
    for f in (lambda r: r.mass_matrix(q), lambda r: r.coriolis(q, dq), lambda r: r.gravity(q)):
        np.testing.assert_array_equal(f(after), f(ref))
        assert np.abs(f(after) - f(robot)).max() > 1e-3


def test_rk4_loop_switches_the_plant_at_the_event_tick(robot):
    """Continuous loop: the run with an event equals the run without one up to the event
    tick (bit for bit) and departs from it right after."""
    base, _ = _run(robot, method="rk4", t_final=0.3)
    ev, _ = _run(robot, method="rk4", t_final=0.3, events=[mmac.PlantEvent(0.15, payload=PAYLOAD)])
    np.testing.assert_array_equal(ev.q[:151], base.q[:151])
    np.testing.assert_array_equal(ev.dq[:151], base.dq[:151])
    assert np.abs(ev.dq[151] - base.dq[151]).max() > 1e-8


def test_scale_event_and_lyapunov_use_the_plant_of_each_instant(robot):
    """A scale event scales the link parameters from its tick on, and the recorded V of
    every instant is the controller's Lyapunov function with that instant's plant."""
    ev = mmac.PlantEvent(0.2, scale={"link2": 1.2, "link1.m": 0.9})
    res, c = _run(robot, method="rk4", t_final=0.4, events=[ev])
    scaled = PlantPhases(robot, [ev], DT, 400).robots[1]
    pi, names = robot.dynamic_parameters(), robot.parameter_names
    want = pi.copy()
    want[10:20] *= 1.2
    want[names.index("link1.m")] *= 0.9
    np.testing.assert_allclose(scaled.dynamic_parameters(), want, rtol=1e-14)
    par = c.par
    for lo, hi, plant in ((0, 200, robot), (200, 401, scaled)):
        V = c.lyapunov(plant, res.q[lo:hi], res.s_tilde[lo:hi], res.theta[lo:hi], res.theta_D[lo:hi], res.theta_C[lo:hi])
        np.testing.assert_allclose(res.V[lo:hi], V, rtol=1e-13)
    other = c.lyapunov(robot, res.q[200:], res.s_tilde[200:], res.theta[200:], res.theta_D[200:], res.theta_C[200:])
    assert np.abs(other - res.V[200:]).max() > 1e-6
    assert par.thetas_of(scaled.dynamic_parameters())[1][0] != par.thetas_of(robot.dynamic_parameters())[1][0]


def test_bad_events_are_named(robot):
    with pytest.raises(mmac.ConfigurationError, match="no payload was picked up"):
        _run(robot, events=[mmac.PlantEvent(0.1, drop=True)])
    with pytest.raises(mmac.ConfigurationError, match="after the run's end"):
        _run(robot, events=[mmac.PlantEvent(5.0, payload=PAYLOAD)])
    with pytest.raises(mmac.ConfigurationError, match="exactly one of"):
        mmac.PlantEvent(0.1, payload=PAYLOAD, drop=True)
    with pytest.raises(mmac.ConfigurationError, match="PlantEvent.*link9"):
        _run(robot, events=[mmac.PlantEvent(0.1, payload=mmac.Payload(1.0, link="link9"))])
    with pytest.raises(mmac.ConfigurationError, match="expected mmac.PlantEvent"):
        _run(robot, events=[(0.1, "payload")])
    with pytest.raises(mmac.ConfigurationError, match="PlantEvent.t: expected a number"):
        _run(robot, events=[mmac.PlantEvent("soon", drop=True)])
    with pytest.raises(mmac.ConfigurationError, match="a list of mmac.PlantEvent"):
        _run(robot, events=mmac.PlantEvent(0.1, payload=PAYLOAD))
    with pytest.raises(mmac.ConfigurationError, match="PlantEvent\\(t=0.1\\): the arm carrying this payload is not physical: "
                       "link 'link2': inertia tensor breaks the triangle inequality"):
        _run(robot, events=[mmac.PlantEvent(0.1, payload=mmac.Payload(1.0, inertia=np.diag([1e-3, 2e-3, 4e-3])))])


# ------------------------------------------------------------------ friction


def test_friction_is_read_from_the_urdf(robot, with_friction, panda):
    arm = with_friction(robot, [0.7, 0.25], [0.3, 0.15])
    f = Friction.from_urdf(arm)
    np.testing.assert_array_equal(f.viscous, [0.7, 0.25])
    np.testing.assert_array_equal(f.coulomb, [0.3, 0.15])
    np.testing.assert_array_equal(Friction.from_urdf(panda).viscous, np.full(7, 0.003))  # panda.urdf's damping="0.003"
    assert not Friction.from_urdf(robot).torque(2)  # the thesis arm has none: no friction term at all


def test_friction_enters_the_plant(robot, with_friction):
    """With friction="urdf" every step is RK4 of D q̈ + C q̇ + φ + F_v q̇ + F_c tanh(q̇/ε) = u."""
    arm = with_friction(robot, [0.7, 0.25], [0.3, 0.15])
    res, _ = _run(arm, t_final=0.1, friction="urdf")
    assert res.info["friction"]["viscous"] == [0.7, 0.25]
    tau_f = Friction([0.7, 0.25], [0.3, 0.15]).torque(2)
    for k in (0, 50, 99):
        _q1, dq1 = _fd_rk4(arm, res.q[k], res.dq[k], res.u[k], DT, tau_f)
        np.testing.assert_allclose(res.dq[k + 1], dq1, atol=1e-12)
        _q0, dq0 = _fd_rk4(arm, res.q[k], res.dq[k], res.u[k], DT)
        assert np.abs(dq0 - res.dq[k + 1]).max() > 1e-5  # the friction is felt
    rk, _ = _run(arm, method="rk4", t_final=0.1, friction="urdf")
    free, _ = _run(arm, method="rk4", t_final=0.1)
    assert np.abs(rk.dq - free.dq).max() > 1e-3


def test_friction_values_are_checked(robot):
    with pytest.raises(mmac.ConfigurationError, match="non-negative"):
        _run(robot, friction=Friction([-1.0, 0.0]))
    with pytest.raises(mmac.ShapeError, match="friction.coulomb"):
        _run(robot, friction=Friction(0.0, [1.0, 2.0, 3.0]))
    with pytest.raises(mmac.ConfigurationError, match="urdf"):
        _run(robot, friction="pinocchio")


# ------------------------------------------------------------------ sensors
def test_noise_is_reproducible_from_its_seed(robot):
    noise = mmac.Noise(q=1e-3, dq=1e-2, seed=7)
    a, _ = _run(robot, noise=noise, t_final=0.5)
    b, _ = _run(robot, noise=mmac.Noise(q=1e-3, dq=1e-2, seed=7), t_final=0.5)
    c, _ = _run(robot, noise=mmac.Noise(q=1e-3, dq=1e-2, seed=8), t_final=0.5)
    np.testing.assert_array_equal(a.q_measured, b.q_measured)
    np.testing.assert_array_equal(a.q, b.q)
    assert np.abs(a.q_measured - c.q_measured).max() > 1e-4
    # the measurement is the true state plus noise of the stated size (501 samples per joint)
    r_q, r_dq = a.q_measured - a.q, a.dq_measured - a.dq
    assert np.all(np.abs(r_q.std(axis=0) / 1e-3 - 1) < 0.15) and np.all(np.abs(r_dq.std(axis=0) / 1e-2 - 1) < 0.15)
    assert a.info["sensor"] == {"q": [1e-3, 1e-3], "dq": [1e-2, 1e-2], "seed": 7, "delay": 0}


def test_measured_signals_and_events_are_saved(robot, tmp_path):
    res, _ = _run(robot, t_final=0.2, noise=mmac.Noise(q=1e-4, seed=2), events=[mmac.PlantEvent(0.1, payload=PAYLOAD)])
    res.save(tmp_path / "noisy")
    back = mmac.load_result(tmp_path / "noisy")
    np.testing.assert_array_equal(back.q_measured, res.q_measured)
    assert back.info["events"] == res.info["events"] and back.specs["dq_measured"]["label"] == res.specs["dq_measured"]["label"]


def test_delay_shifts_the_measurement_by_exactly_k_ticks(robot):
    k = 3
    res, _ = _run(robot, delay=k, t_final=0.3)
    np.testing.assert_array_equal(res.q_measured[k:], res.q[:-k])
    np.testing.assert_array_equal(res.dq_measured[k:], res.dq[:-k])
    np.testing.assert_array_equal(res.q_measured[:k], np.repeat(res.q[:1], k, axis=0))
    base, _ = _run(robot, t_final=0.3)
    assert np.abs(base.u[k:] - res.u[k:]).max() > 1e-6  # the controller acted on the late state


def test_sensors_need_the_sampled_loop(robot):
    with pytest.raises(mmac.ConfigurationError, match="sampled"):
        _run(robot, method="rk4", delay=2)
    with pytest.raises(mmac.ConfigurationError, match="noise.q"):
        _run(robot, noise=mmac.Noise(q=-1.0))


def test_plain_runs_are_unchanged(robot):
    """No events, no friction, no sensor: the same run as before, bit for bit, and no
    measured signals."""
    a, _ = _run(robot, t_final=0.2)
    b, _ = _run(robot, t_final=0.2, events=[], friction=None, noise=None, delay=0)
    np.testing.assert_array_equal(a.q, b.q)
    assert "q_measured" not in a.signals and "events" not in a.info


# ------------------------------------------------------------------ TOML
CONFIG = {
    "t_final": 0.4, "dt": DT, "method": "sampled", "arm": {"robot": "thesis_2link"},
    "trajectory": {"kind": "set-point", "q_d": ["pi", "pi/2"]},
    "models": [{"theta": "true"}],
}


def _config(plant):
    return parse_config(dict(CONFIG, plant=plant))


def test_toml_events_friction_noise_delay():
    cfg = _config({"friction": {"viscous": [0.5, 0.2], "coulomb": 0.1}, "noise": {"q": 1e-4, "seed": 3}, "delay": 2,
                   "events": [{"t": 0.1, "payload": {"mass": 1.0, "com": [0.05, 0, 0]}}, {"t": 0.3, "drop": True},
                              {"t": 0.35, "scale": {"link1": 1.1}}]})
    o = cfg.plant_options
    assert [e.what for e in o["events"]] == ["pick-up", "put-down", "scale"] and o["delay"] == 2
    assert o["friction"].vectors(2)[1].tolist() == [0.1, 0.1] and o["noise"].seed == 3
    assert cfg.plant_summary() == "plant = model (3 event(s) at t = 0.1, 0.3, 0.35 s, friction, noise, delay 2 tick(s))"
    res = cfg.simulate()
    assert [e["tick"] for e in res.info["events"]] == [100, 300, 350]
    assert res.info["sensor"]["delay"] == 2 and "q_measured" in res.signals


@pytest.mark.parametrize("plant, message", [
    ({"events": [{"t": 0.1, "drop": True}]}, "no payload was picked up"),
    ({"events": [{"t": 0.1}]}, "exactly one of"),
    ({"events": [{"t": 0.1, "drop": False}]}, "expected true"),
    ({"events": [{"t": 0.1, "payload": {"mass": 1.0, "lnk": "x"}}]}, "plant.events\\[0\\].payload.lnk"),
    ({"friction": "coulomb"}, "plant.friction"),
    ({"noise": {"q": 1e-3, "sed": 1}}, "plant.noise.sed"),
    ({"delay": 1.5}, "whole number"),
    ({"engine": "bullet"}, "plant.engine"),
])
def test_toml_plant_mistakes_are_named(plant, message):
    with pytest.raises(mmac.ConfigurationError, match=message):
        _config(plant)


def test_toml_sensors_need_the_sampled_loop():
    with pytest.raises(mmac.ConfigurationError, match="sampled"):
        parse_config(dict(CONFIG, method="rk4", plant={"delay": 1}))


# ------------------------------------------------------------------ figures
def test_every_run_figure_marks_the_events(robot, tmp_path, monkeypatch):
    """Each axes of each figure run_figures writes has a vertical line at every event."""
    from mmac import plots

    res, _ = _run(robot, t_final=0.4, events=[mmac.PlantEvent(0.1, payload=PAYLOAD), mmac.PlantEvent(0.3, drop=True)])
    drawn = []
    save = plots.save_figure

    def keep(fig, path, **kw):
        drawn.append(fig)
        return save(fig, path, **kw)

    monkeypatch.setattr(plots, "save_figure", keep)
    paths = plots.run_figures(res, tmp_path, "events")
    assert len(drawn) == len(paths) == 7 and all(p.is_file() for p in paths.values())
    figures = drawn + [plots.overlay({"a": res, "b": res}, signals=("e", "u"))]
    for fig in figures:
        for ax in fig.axes:
            xs = sorted({float(ln.get_xdata()[0]) for ln in ax.get_lines() if ln.get_label() == "_event"})
            assert xs == [0.1, 0.3], (fig.texts, ax.get_ylabel())
    assert plots.plant_events(res)[1]["what"] == "put-down"


# ------------------------------------------------------------------ replay
def test_replay_page_shows_the_payload_only_while_carried(robot, tmp_path):
    """The page's animation has a payload sphere placed at its centre of mass on its link
    at every frame (Pinocchio's forward kinematics), visible from the pick-up frame to the
    put-down frame and hidden before and after."""
    import base64
    import json
    import re

    import pinocchio as pin
    import umsgpack

    res, _ = _run(robot, t_final=0.6, events=[mmac.PlantEvent(0.2, payload=PAYLOAD), mmac.PlantEvent(0.4, drop=True)])
    html = mmac.replay.save_html(res, tmp_path / "events.html", fps=30).read_text()
    block = re.search(r"var commands = \[\n(.*?)\n  \];", html, re.DOTALL).group(1)
    cmd = [umsgpack.unpackb(base64.b64decode(s)) for s in json.loads("[" + block + "]")][-1]
    clip = {a["path"]: a["clip"] for a in cmd["animations"]}["/meshcat/mmac/payload/0"]
    tracks = {tr["name"]: tr["keys"] for tr in clip["tracks"]}
    assert [(k["time"], k["value"]) for k in tracks[".visible"]] == [(0, False), (6, True), (12, False)]
    data = robot.model.createData()
    for k in (0, 9, 18):
        qk = np.array([np.interp(k / 30, res.t, res.q[:, j]) for j in range(2)])  # the frame's q (interpolated)
        pin.forwardKinematics(robot.model, data, robot.configuration(qk))
        want = data.oMi[2].act(np.asarray(PAYLOAD.com))
        np.testing.assert_allclose(tracks[".position"][k]["value"], want, atol=1e-9)


# ------------------------------------------------------------------ every controller
@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_events_work_for_every_controller(robot, method):
    """For every controller of the contract tests: an event that leaves the plant as it is
    (scale 1) changes nothing: the run bit for bit, the signals (each phase's computed on
    its own instants with its plant, then joined) to round-off, since the plant rebuilt
    from its link parameters carries the URDF's inertia to within an ulp (which moves the
    truth θ* in V); a real pick-up changes the run after its tick."""
    from test_contract import FACTORIES

    def run(make, events):
        c = make(robot)
        traj = c.trajectory or th.trajectory("II")
        return mmac.simulate(robot, c, traj, th.Q0, th.DQ0, t_final=0.3, dt=DT, method=method, events=events)

    for name, make in FACTORIES.items():
        plain = run(make, None)
        same = run(make, [mmac.PlantEvent(0.1, scale=1.0), mmac.PlantEvent(0.2, scale={"link2": 1.0})])
        np.testing.assert_array_equal(same.q, plain.q, err_msg=name)
        assert set(same.signals) == set(plain.signals), name
        for key, val in plain.signals.items():
            np.testing.assert_allclose(same.signals[key], val, rtol=1e-14, atol=1e-300, err_msg=f"{name}: {key}")
        try:
            moved = run(make, [mmac.PlantEvent(0.1, payload=PAYLOAD)])
        except mmac.Diverged as exc:  # a scheme the payload destabilizes (Ciliz–Narendra, sampled: docs/ciliz_narendra.md)
            assert exc.t > 0.1, (name, exc.t)  # after the pick-up, not before
            moved = exc.partial
        np.testing.assert_array_equal(moved.q[:101], plain.q[:101], err_msg=name)
        assert np.abs(moved.q[-1] - plain.q[moved.t.size - 1]).max() > 1e-6, name
