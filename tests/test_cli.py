"""The ``mmac`` command line: ``main([...])`` as the console script calls it."""

from __future__ import annotations

import os
import sysconfig
from pathlib import Path

import pytest

import mmac
from mmac.cli import COMMANDS, main
from mmac.robot import bundled_robot_path


def test_demo_prints_thesis_parameters_and_robot_sizes(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "theta (5):" in out and "theta_D (3):" in out and "theta_C (1):" in out
    # θ* of (3.50) on the shipped URDF
    for value in ("0.335295", "0.0126728", "0.0121807", "11.5078", "0.459587"):
        assert value in out
    assert "theta* = [" in out
    assert "Robot 'thesis_2link'" in out
    assert "nv = 2" in out
    assert "joints: joint1, joint2" in out
    par = mmac.parametrize(mmac.load_robot("thesis_2link"))
    assert f"m = {par.m}, m_D = {par.m_D}, m_C = {par.m_C}" in out


def test_demo_other_robot_with_locked_joints(capsys):
    lock = ["panda_finger_joint1", "panda_finger_joint2"]
    assert main(["demo", "--robot", "panda", "--lock", *lock]) == 0
    out = capsys.readouterr().out
    robot = mmac.load_robot("panda", locked_joints=lock)
    par = mmac.parametrize(robot)
    assert "Robot 'panda' (locked: panda_finger_joint1, panda_finger_joint2)" in out
    assert "nv = 7" in out
    assert "joints: " + ", ".join(robot.joint_names) in out
    assert f"m = {par.m}, m_D = {par.m_D}, m_C = {par.m_C}" in out


def test_demo_accepts_a_urdf_path(capsys):
    assert main(["demo", "--robot", str(bundled_robot_path("thesis_2link"))]) == 0
    assert "nv = 2" in capsys.readouterr().out


def test_robots_lists_every_name(capsys):
    assert main(["robots"]) == 0
    assert capsys.readouterr().out.split() == mmac.available_robots()


def test_unknown_robot_is_one_line_error_listing_names(capsys):
    assert main(["demo", "--robot", "no_such_arm"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing printed before the error
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("mmac: error: unknown robot 'no_such_arm'")
    assert "Traceback" not in captured.err
    for name in mmac.available_robots():
        assert name in lines[0]


def test_locking_an_unknown_joint_is_an_mmac_error(capsys):
    assert main(["demo", "--lock", "no_such_joint"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mmac: error: ") and "no_such_joint" in err


def test_missing_urdf_file_is_an_mmac_error(tmp_path, capsys):
    assert main(["demo", "--robot", str(tmp_path / "missing.urdf")]) == 2
    assert "no such URDF file" in capsys.readouterr().err


def test_usage_errors_exit_2():
    with pytest.raises(SystemExit) as info:
        main([])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main(["no-such-command"])
    assert info.value.code == 2


def test_every_command_has_help(capsys):
    assert set(COMMANDS) >= {"demo", "robots"}
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_bundled_urdf_ships_with_the_package():
    path = bundled_robot_path("thesis_2link")
    assert path.is_file()
    if os.environ.get("MMAC_EXPECT_INSTALLED") == "1":  # set by .ci/run
        site = Path(sysconfig.get_paths()["purelib"]).resolve()
        assert site in Path(mmac.__file__).resolve().parents, mmac.__file__
        assert site in path.resolve().parents, path


def test_thesis_command_short_run(tmp_path, capsys):
    from mmac.cli import main

    code = main(["thesis", "--t-final", "0.6", "--dt", "0.002", "--jobs", "1", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "claims reproduced" in out and "Case III settles on controller 2" in out
    assert (tmp_path / "case_I_multiple.npz").is_file() and (tmp_path / "case_III_multiple.json").is_file()
