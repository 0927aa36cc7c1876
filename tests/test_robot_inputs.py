"""Robots that load or are refused for the right reason: a SCARA whose middle link has no
``<inertial>`` (valid: the mass matrix decides, as the physics does), singular mass
matrices that name the joint and the missing tag, paths that are not URDF files (NUL
bytes, overlong paths, devices, FIFOs, symlink loops), arms too large to hold, and no
import cycle between mmac's modules."""

from __future__ import annotations

import ast
import os
import re
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import mmac
from mmac.errors import ConfigurationError, URDFError
from mmac.validation import MAX_JOINTS, MAX_LINKS

SCARA = Path(__file__).parent / "robots" / "scara_3dof.urdf"


def without_inertial(text: str, *links: str) -> str:
    for link in links:
        text, n = re.subn(rf'(<link name="{link}">)\s*<inertial>.*?</inertial>', r"\1", text, flags=re.S)
        assert n == 1, link
    return text


def scara(tmp_path: Path, *links: str, edit=lambda s: s) -> Path:
    path = tmp_path / "scara.urdf"
    path.write_text(edit(without_inertial(SCARA.read_text(), *links)))
    return path


# ============================================================================ massless links
def test_scara_loads():
    robot = mmac.load_robot(SCARA)
    assert robot.joint_names == ["shoulder", "elbow", "quill"]
    assert [j.kind for j in robot.joints] == ["revolute", "revolute", "prismatic"]


def test_scara_with_a_massless_middle_link_is_valid(tmp_path):
    """link2 has no <inertial>, but the quill it carries sits 0.3 m off the elbow's axis:
    every direction of D(q) carries inertia, so the arm loads, and its variants too."""
    robot = mmac.load_robot(scara(tmp_path, "link2"))
    assert robot.link_names == ["link1", "link2", "link3"]
    np.testing.assert_array_equal(robot.dynamic_parameters()[10:20], 0.0)  # link2 carries nothing itself
    rng = np.random.default_rng(1)
    for q in (np.zeros(3), *(robot.random_configuration(rng) for _ in range(5))):
        D = robot.mass_matrix(q)
        np.testing.assert_allclose(D, D.T)
        assert np.linalg.eigvalsh(D)[0] > 5e-3  # the elbow moves the quill's 0.5 kg at 0.3 m
        np.testing.assert_allclose(robot.inverse_dynamics(q, 0 * q, robot.forward_dynamics(q, 0 * q, np.ones(3))),
                                   np.ones(3), atol=1e-10)
    assert robot.with_parameters(robot.dynamic_parameters()).nv == 3
    assert robot.with_payload(0.2).dynamic_parameters()[20] == pytest.approx(0.7)


def test_singular_direction_names_the_joints_and_the_missing_inertial(tmp_path):
    """The elbow moved onto the shoulder's axis, and link1 without <inertial>: turning
    the shoulder one way and the elbow the other moves nothing, a direction of D(q) with
    no inertia although every joint moves mass."""
    path = scara(tmp_path, "link1", edit=lambda s: s.replace('<origin xyz="0.35 0 0.05"/>', '<origin xyz="0 0 0.05"/>'))
    with pytest.raises(URDFError) as info:
        mmac.load_robot(path)
    err, msg = info.value, str(info.value)
    assert err.joint in ("shoulder", "elbow") and "singular" in msg and "carries (almost) no inertia" in msg
    assert "(with joint 'elbow')" in msg or "(with joint 'shoulder')" in msg, msg
    assert "D(q) v ≈ 0 for v = (shoulder +0.707, elbow -0.707)" in msg or "v = (shoulder -0.707, elbow +0.707)" in msg, msg
    if err.joint == "shoulder":  # link1 is what it moves; the tool (a fixed frame) has no <inertial> either
        assert "links 'link1', 'tool' have no <inertial> tag" in msg, msg


def test_a_joint_that_moves_nothing_is_massless_and_says_which_tags_are_missing(tmp_path):
    with pytest.raises(URDFError) as info:
        mmac.load_robot(scara(tmp_path, "link2", "link3"))
    err, msg = info.value, str(info.value)
    assert err.joint == "elbow" and err.link == "link2" and Path(err.path) == tmp_path / "scara.urdf"
    assert "moving link is massless" in msg
    assert "links 'link2', 'link3', 'tool' have no <inertial> tag" in msg, msg


# ============================================================================ paths that are not URDF files
def test_nul_byte_in_the_path():
    with pytest.raises(ConfigurationError, match="contains a NUL byte") as info:
        mmac.load_robot("robots/ar\0m.urdf")
    assert "at index 9" in str(info.value)
    with pytest.raises(ConfigurationError, match="NUL byte"):
        mmac.load_robot("pan\0da")


def test_overlong_path_is_a_configuration_error():
    text = "/tmp/" + "a" * 5000 + ".urdf"
    with pytest.raises(ConfigurationError, match=r"5010 characters long, longer than the system allows") as info:
        mmac.load_robot(text)
    assert len(str(info.value)) < 300  # the message does not repeat 5000 characters
    with pytest.raises(ConfigurationError, match="longer than the system allows"):
        mmac.load_robot("/tmp/" + "/".join(["b" * 200] * 30) + ".urdf")  # short names, a long path


@pytest.mark.parametrize("kind", ["device", "fifo", "loop", "dangling", "directory", "missing", "under_a_file"])
def test_what_a_path_really_is(tmp_path, kind):
    path = tmp_path / "arm.urdf"
    expected = {
        "device": "is a character device, not a URDF file",
        "fifo": "is a FIFO (named pipe), not a URDF file",
        "loop": "is a symlink loop",
        "dangling": "is a dangling symlink (to ",
        "directory": "is a directory, not a URDF file",
        "missing": "no such URDF file",
        "under_a_file": "a folder of that path is a file",
    }[kind]
    if kind == "device":
        path = Path("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "loop":
        os.symlink(tmp_path / "other.urdf", path)
        os.symlink(path, tmp_path / "other.urdf")
    elif kind == "dangling":
        os.symlink(tmp_path / "gone.urdf", path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "under_a_file":
        (tmp_path / "file").write_text("x")
        path = tmp_path / "file" / "arm.urdf"
    start = time.monotonic()
    with pytest.raises(URDFError) as info:
        mmac.load_robot(path)
    assert time.monotonic() - start < 5  # a FIFO or /dev/zero is never read
    assert expected in str(info.value) and str(path) in str(info.value)


# ============================================================================ arms too large to hold
def chain(n: int, *, fixed_every: int = 0) -> str:
    """A chain of n moving joints (alternating axes), each link with mass; with
    ``fixed_every`` = k, a fixed link is inserted after every k-th joint."""
    inertial = ('<inertial><origin xyz="0.1 0 0"/><mass value="1"/>'
                '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')
    out, parent = ['<robot name="chain">', '<link name="l0"/>'], "l0"
    for i in range(1, n + 1):
        out.append(f'<link name="l{i}">{inertial}</link>')
        out.append(f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
                   f'<origin xyz="0.2 0 0"/><axis xyz="0 {i % 2} {1 - i % 2}"/>'
                   '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>')
        parent = f"l{i}"
        if fixed_every and i % fixed_every == 0:
            out.append(f'<link name="f{i}"/><joint name="fj{i}" type="fixed"><parent link="{parent}"/>'
                       f'<child link="f{i}"/></joint>')
            parent = f"f{i}"
    return "\n".join([*out, "</robot>"])


def test_too_many_joints_are_refused_before_anything_is_allocated(tmp_path):
    path = tmp_path / "chain.urdf"
    path.write_text(chain(MAX_JOINTS + 1))
    with pytest.raises(URDFError, match=rf"{MAX_JOINTS + 1} moving joints: mmac handles arms of at most {MAX_JOINTS}") as info:
        mmac.load_robot(path)
    assert "nv³" in str(info.value) and "locked_joints" in str(info.value)
    # locking one joint brings it within the limit
    robot = mmac.load_robot(path, locked_joints=(f"j{MAX_JOINTS + 1}",))
    assert robot.nv == MAX_JOINTS


def test_in_memory_model_with_too_many_joints(tmp_path):
    path = tmp_path / "chain.urdf"
    path.write_text(chain(MAX_JOINTS + 1))
    model = pin.buildModelFromUrdf(str(path))
    with pytest.raises(ConfigurationError, match=rf"{MAX_JOINTS + 1} joint coordinates, mmac handles at most {MAX_JOINTS}"):
        mmac.Robot(model)


def test_ten_thousand_links_are_refused_not_a_crash(tmp_path):
    """A 10 000-link chain (fixed links between few joints): refused by its size, in
    seconds, instead of overflowing Pinocchio's recursive parser."""
    path = tmp_path / "long.urdf"
    path.write_text(chain(50, fixed_every=1).replace("</robot>", "") + "\n".join(
        f'<link name="x{i}"/><joint name="xj{i}" type="fixed"><parent link="{"f50" if i == 0 else f"x{i - 1}"}"/>'
        f'<child link="x{i}"/></joint>' for i in range(10_000)) + "</robot>")
    start = time.monotonic()
    with pytest.raises(URDFError, match=rf"10101 links: mmac loads at most {MAX_LINKS}"):
        mmac.load_robot(path)
    assert time.monotonic() - start < 10


# ============================================================================ layout
def _imports(root: Path) -> dict[str, set[str]]:
    """{module: the mmac modules it imports (at the top or inside functions)}."""
    modules = {".".join(p.relative_to(root.parent).with_suffix("").parts): p for p in root.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        package = package.removesuffix(".__init__")
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")
                base = base[: len(base) - node.level + 1] if node.level else []
                target = ".".join([*base, *(node.module.split(".") if node.module else [])])
                candidates = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            deps.update(c for c in candidates if c in modules and c != name)
            deps.update(f"{c}.__init__" for c in candidates if f"{c}.__init__" in modules and f"{c}.__init__" != name)
        graph[name] = deps
    return graph


def test_no_import_cycle_between_mmac_modules():
    """robot.py and validation.py imported each other; no module may (the package's
    ``__init__`` re-exports, so it is left out)."""
    graph = {m: {d for d in deps if not d.endswith("__init__")} for m, deps in _imports(Path(mmac.__file__).parent).items()
             if not m.endswith("__init__")}
    assert "mmac.validation" in graph["mmac.robot"]
    cycles = []
    for start in graph:
        stack = [(start, [start])]
        while stack:
            node, path = stack.pop()
            for nxt in graph[node]:
                if nxt == start:
                    cycles.append(" -> ".join([*path, start]))
                elif nxt not in path:
                    stack.append((nxt, [*path, nxt]))
    assert cycles == []


def test_no_merge_leftovers_in_the_tree():
    """A merge's .orig / .rej copies (tests/test_cli.py.orig was tracked for a day) are not
    part of the library, its tests, docs or examples."""
    root = Path(mmac.__file__).resolve().parent.parent
    leftovers = [str(p.relative_to(root)) for d in ("mmac", "tests", "docs", "examples", "benchmarks", "robots")
                 for pattern in ("*.orig", "*.rej", "*.bak", "*~") for p in (root / d).rglob(pattern)]
    assert leftovers == []
