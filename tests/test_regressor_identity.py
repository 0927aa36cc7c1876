"""The regressor identities (3.3), (3.13), (3.10) to round-off on every arm mmac loads.

For the default base parametrization (``mmac.parametrize(robot)``) of each arm,

    Y θ + y0          = D v̇ + C v + φ      (3.3)
    Y_D θ_D + D0 a    = D a                 (3.13)
    Y_C θ_C + C0 b    = C b                 (3.10)

within 1e-13 of the right side's norm, at random states, with D, C, φ from Pinocchio
(``robot.mass_matrix``, ``robot.coriolis``, ``robot.gravity``). The base-parameter
dependency coefficients are cut relative to the column norms
(``mmac.combinations.base_combinations``); an absolute cut-off removed genuine
small coefficients and left errors of about 1e-12 on xarm7 and kinova.

Kinova's Coriolis block is the one known exception, and it is the URDF's: its joint
origins write π/2 and π with 12 digits (``1.57079632679``, ``3.14159265359``), so
consecutive axes are off square by about 5e-12 rad. That leaves Coriolis columns of
about 3e-14 of the largest one, which the base parametrization drops as
unidentifiable (the rank does not depend on how many digits a URDF gives), and
Y_C θ_C misses C b by up to about 2e-13 (KNOWN). The same arm with full-precision angles meets
1e-13 on all three identities with the same parameter counts.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import mmac
from mmac.robot import EXAMPLE_ROBOTS, example_robot_data_dir

TOL = 1e-13
STATES = 4
#: Load options for arms that need them: Panda's finger joints are mimic joints,
#: which mmac rejects unless they are locked (README, "Your own arm").
LOAD_OPTIONS = {"panda": {"locked_joints": ["panda_finger_joint1", "panda_finger_joint2"]}}
#: (arm, identity) pairs that can miss TOL: the bound they meet instead, and why (module
#: docstring). Kinova's C block, over 60 random states: median 4.5e-14, largest 2.4e-13,
#: above 1e-13 at 7% of them; with full-precision angles, largest 1.2e-14.
KNOWN = {
    ("kinova", "C"): (
        1e-12,
        "kinova.urdf's 12-digit π/2 and π leave ~3e-14 Coriolis columns that base parameters "
        "drop; Y_C θ_C misses C b by up to ~2e-13 (full precision: test_kinova_full_precision_angles)",
    ),
}
ARMS = sorted(set(mmac.available_robots()) | set(EXAMPLE_ROBOTS))


def _load(name: str):
    try:
        return mmac.load_robot(name, **LOAD_OPTIONS.get(name, {}))
    except mmac.MmacError as exc:
        print(f"{name}: skipped, it does not load: {exc}")
        pytest.skip(f"{name} does not load: {exc}")


def identity_errors(robot, count: int = STATES, seed: int = 7) -> dict[str, float]:
    """Largest relative error, over ``count`` random states, of each identity."""
    par = mmac.parametrize(robot)
    rng = np.random.default_rng(seed)
    n = robot.nv
    worst = {"Y": 0.0, "D": 0.0, "C": 0.0}
    for _ in range(count):
        q = robot.random_configuration(rng)
        dq, v, dv, a, b = (rng.standard_normal(n) for _ in range(5))
        D, Cm, phi = robot.mass_matrix(q), robot.coriolis(q, dq), robot.gravity(q)
        st = par.step(q, dq, v, dv)
        pairs = {
            "Y": (st.Y @ par.theta + st.y0, D @ dv + Cm @ v + phi),
            "D": (st.Y_D(a) @ par.theta_D + st.D0 @ a, D @ a),
            "C": (st.Y_C(b) @ par.theta_C + st.C0 @ b, Cm @ b),
        }
        for key, (lhs, rhs) in pairs.items():
            worst[key] = max(worst[key], np.linalg.norm(lhs - rhs) / np.linalg.norm(rhs))
    return worst


def _check(name: str, errors: dict[str, float]) -> None:
    print(name, {k: f"{e:.2e}" for k, e in errors.items()})
    for key, err in errors.items():
        if (name, key) in KNOWN:
            bound, why = KNOWN[name, key]
            print(f"{name} {key}: held to {bound:g}, not {TOL:g}: {why}")
            assert err <= bound, f"{name}: identity {key} misses by {err:.3g} (relative) > {bound:g}"
            continue
        assert err <= TOL, f"{name}: identity {key} misses by {err:.3g} (relative) > {TOL:g}"


@pytest.mark.parametrize("name", ARMS)
def test_identity_every_arm(name):
    """Every arm (about 0.3 s each: the file runs in about 5 s, so none is marked slow)."""
    _check(name, identity_errors(_load(name)))


def test_kinova_full_precision_angles(tmp_path):
    """The stock kinova.urdf with π/2 and π written to full double precision meets TOL on
    all three identities, with the stock arm's parameter counts: the 2e-13 of KNOWN is
    the 12-digit angles', not the parametrization's."""
    text = (example_robot_data_dir() / "robots" / EXAMPLE_ROBOTS["kinova"]).read_text()
    exact = re.sub(r"(?<![\d.])1\.5707963\d*", repr(np.pi / 2), text)
    exact = re.sub(r"(?<![\d.])3\.14159265\d*", repr(np.pi), exact)
    assert exact != text
    path = tmp_path / "kinova_exact.urdf"
    path.write_text(exact)
    robot = mmac.load_robot(path)
    stock = mmac.parametrize(_load("kinova"))
    par = mmac.parametrize(robot)
    assert (par.m, par.m_D, par.m_C) == (stock.m, stock.m_D, stock.m_C)
    errors = identity_errors(robot)
    print("kinova, full-precision angles", {k: f"{e:.2e}" for k, e in errors.items()})
    assert max(errors.values()) <= TOL, errors
