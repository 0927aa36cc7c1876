"""Shared fixtures: robots loaded once per session, and their default parametrizations.

``Robot`` objects carry Pinocchio scratch data, so tests must not rely on it between
calls; they only read the model, which no mmac call mutates.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import mmac

# tests/chains.py (the random-URDF strategy) is imported as a plain module
sys.path.insert(0, str(Path(__file__).resolve().parent))

PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


@pytest.fixture(scope="session")
def thesis_robot():
    return mmac.load_robot("thesis_2link")


@pytest.fixture(scope="session")
def panda():
    """Panda with both finger joints locked (their bodies merge into link 7): nv = 7."""
    return mmac.load_robot("panda", locked_joints=PANDA_FINGERS)


@pytest.fixture(scope="session")
def ur5():
    return mmac.load_robot("ur5")


@pytest.fixture(scope="session")
def named_robots(thesis_robot, panda, ur5):
    return {"thesis_2link": thesis_robot, "panda": panda, "ur5": ur5}


@pytest.fixture(scope="session")
def default_parametrizations(named_robots):
    """``mmac.parametrize(robot)`` (all defaults) of every named robot."""
    return {name: mmac.parametrize(robot) for name, robot in named_robots.items()}


@pytest.fixture
def rng(request):
    """A generator seeded from the test's name: reproducible and different per test."""
    seed = sum(map(ord, request.node.nodeid)) % (2**32)
    return np.random.default_rng(seed)


@pytest.fixture
def with_friction(tmp_path):
    """``with_friction(robot, damping, friction)``: the thesis arm's URDF with
    ``<dynamics damping friction>`` on each joint, saved in tmp_path and loaded."""

    def make(robot, damping, friction):
        text = robot.urdf_path.read_text()
        for j, (d, f) in enumerate(zip(damping, friction), start=1):
            marker = f'<joint name="joint{j}" type="revolute">'
            assert marker in text
            text = text.replace(marker, marker + f'\n    <dynamics damping="{d}" friction="{f}"/>')
        path = tmp_path / "arm_with_friction.urdf"
        path.write_text(text)
        return mmac.load_robot(path)

    return make
