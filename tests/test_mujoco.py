"""MuJoCo as the plant (mmac/mujoco_plant.py, docs/mujoco.md): the same URDF in MuJoCo,
driven through update() at dt, agrees with the Pinocchio sampled loop.

What is measured: max |Δq| over every recorded tick of a 2 s run between
``simulate(..., method="sampled", plant="mujoco")`` and the same call with Pinocchio.
Both integrate the same ODE (2.3) with RK4 at the same step and the torque held, so
they differ by round-off only: measured 2.7e-15 rad (thesis arm, Case I, two models,
with a switch), 2.2e-16 rad (Panda, nominal controller), about 1e-15 with friction and
with a payload picked up and put down. The bound asserted is 1e-12 rad.
"""

import numpy as np
import pytest

import mmac
import mmac.thesis as th

try:
    import mujoco  # noqa: F401
except ImportError as exc:  # pragma: no cover - CI installs it (.ci/run)
    pytest.skip(f"MUJOCO NOT INSTALLED: the MuJoCo plant is not tested ({exc}); pip install \"mmac[mujoco]\"",
                allow_module_level=True)

DT = 1e-3
TOL = 1e-12  # rad: round-off of two RK4 integrations of the same ODE over 2000 steps (measured ≤ 3e-15)


def _thesis(robot, engine, **kw):
    c = th.controller("I", "multiple", robot=robot, dt=DT)
    return mmac.simulate(robot, c, c.trajectory, th.Q0, th.DQ0, t_final=2.0, dt=DT, method="sampled", plant=engine, **kw)


@pytest.fixture(scope="module")
def robot():
    return mmac.load_robot("thesis_2link")


def test_thesis_arm_agrees_with_pinocchio(robot):
    a, b = _thesis(robot, "pinocchio"), _thesis(robot, "mujoco")
    assert np.abs(a.q - b.q).max() < TOL
    assert np.abs(a.dq - b.dq).max() < 1e-8
    assert [s["tick"] for s in a.switches] == [s["tick"] for s in b.switches] and a.switches
    assert b.info["engine"] == "mujoco"


def test_substeps_agree(robot):
    """MuJoCo's timestep is dt / substeps: three substeps per tick agree with Pinocchio's
    three RK4 substeps."""
    a, b = _thesis(robot, "pinocchio", substeps=3), _thesis(robot, "mujoco", substeps=3)
    # RK4 at dt = 1 ms is so accurate that three substeps move q by only 3.8e-11 rad: the
    # engines must agree far closer than that (measured: round-off, about 3e-15 rad)
    assert np.abs(a.q - b.q).max() < 1e-13
    assert np.abs(a.q - _thesis(robot, "pinocchio").q).max() > 1e-11


def test_panda_agrees_with_pinocchio(panda):
    par = mmac.parametrize(panda)
    offset = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7])
    traj = mmac.Sinusoid(offset=offset, amplitude=0.3 * np.ones(7), omega=2.0 * np.ones(7), phase=np.zeros(7))

    def run(engine, **kw):
        c = mmac.NominalController(par, Lambda=5.0, Lambda1=10.0, dt=DT, trajectory=traj)
        return mmac.simulate(panda, c, traj, offset + 0.05, np.zeros(7), t_final=2.0, dt=DT, method="sampled",
                             plant=engine, **kw)

    a, b = run("pinocchio"), run("mujoco")
    assert np.abs(a.q - b.q).max() < TOL
    assert np.abs(a.q - a.q[0]).max() > 0.1  # the arm moved
    # the URDF's joint damping (panda.urdf: damping="0.003") mapped to MuJoCo's dof damping
    a, b = run("pinocchio", friction="urdf"), run("mujoco", friction="urdf")
    assert np.abs(a.q - b.q).max() < TOL


def test_friction_and_events_map_to_mujoco(robot):
    """Viscous and smooth Coulomb friction, a payload picked up and put down, a scaled
    link: the two engines still agree to round-off (and the plant did change)."""
    friction = mmac.Friction([0.5, 0.3], [0.4, 0.2], eps=1e-2)
    events = [mmac.PlantEvent(0.5, payload=mmac.Payload(1.0, com=(0.05, 0.01, 0.0), inertia=np.diag([1e-3, 2e-3, 2.5e-3]))),
              mmac.PlantEvent(1.2, drop=True), mmac.PlantEvent(1.5, scale={"link1": 1.3})]
    a, b = _thesis(robot, "pinocchio", friction=friction, events=events), _thesis(robot, "mujoco", friction=friction, events=events)
    assert np.abs(a.q - b.q).max() < TOL
    plain = _thesis(robot, "mujoco")
    assert np.abs(plain.q - b.q).max() > 1e-3


def test_mujoco_needs_the_sampled_loop_and_a_urdf(robot):
    with pytest.raises(mmac.ConfigurationError, match="sampled"):
        c = th.controller("I", "single", robot=robot, dt=DT)
        mmac.simulate(robot, c, c.trajectory, th.Q0, th.DQ0, t_final=0.1, dt=DT, plant="mujoco")
    with pytest.raises(mmac.ConfigurationError, match="engine"):
        c = th.controller("I", "single", robot=robot, dt=DT)
        mmac.simulate(robot, c, c.trajectory, th.Q0, th.DQ0, t_final=0.1, dt=DT, method="sampled", plant="bullet")
    from mmac.mujoco_plant import MujocoPlant

    in_memory = mmac.Robot(robot.model.copy())
    with pytest.raises(mmac.ConfigurationError, match="built in memory"):
        MujocoPlant(in_memory, dt=DT)


def test_toml_engine_mujoco(tmp_path):
    from mmac.config import parse_config

    cfg = parse_config({"t_final": 0.3, "dt": DT, "method": "sampled", "arm": {"robot": "thesis_2link"},
                        "trajectory": {"kind": "set-point", "q_d": ["pi", "pi/2"]}, "models": [{"theta": "true"}],
                        "plant": {"engine": "mujoco"}})
    res = cfg.simulate()
    assert res.info["engine"] == "mujoco"
    with pytest.raises(mmac.ConfigurationError, match="sampled"):
        parse_config({"t_final": 0.3, "arm": {"robot": "thesis_2link"}, "trajectory": {"kind": "set-point", "q_d": [0, 0]},
                      "models": [{"theta": "true"}], "plant": {"engine": "mujoco"}})
