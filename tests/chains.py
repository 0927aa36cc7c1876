"""Hypothesis strategy: random serial-chain URDFs written to a temporary file.

``chains()`` draws a fixed-base serial arm with 1 to 7 moving joints, each of a
random type (revolute, continuous, prismatic), a random non-zero axis (any
direction, not only x/y/z), a random origin (xyz and rpy), and a random physically
valid inertia: mass > 0 and a positive definite tensor meeting the triangle
inequality, built from random principal moments and a random rotation. Some links
get a rigidly attached (fixed-joint) child link, with or without mass, which
Pinocchio merges into the moving body (the next joint may hang off either); a few
moving links carry no inertial at all and get their mass from such a child.

Numbers are drawn on coarse grids (lengths in cm, angles in 1/100 rad, masses in
0.1 kg, ...): every chain is generic or *exactly* degenerate (e.g. exactly parallel
axes), never nearly degenerate, so numeric ranks are unambiguous. The draw is a
:class:`Chain` with the file path and what was written, for assertions.
"""

from __future__ import annotations

import atexit
import itertools
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

_TMPDIR = Path(tempfile.mkdtemp(prefix="mmac_chains_"))
atexit.register(shutil.rmtree, _TMPDIR, ignore_errors=True)
_COUNTER = itertools.count()

JOINT_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class Chain:
    """A drawn chain: ``path`` of the written URDF, its ``text``, and per moving joint
    its name, type, the link it moves and the unit axis."""

    path: Path
    text: str
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    link_names: tuple[str, ...]
    axes: tuple[tuple[float, float, float], ...]
    fixed_children: tuple[str, ...]

    @property
    def nv(self) -> int:
        return len(self.joint_names)

    def __repr__(self) -> str:  # hypothesis prints the falsifying example with this
        return f"Chain({self.path}, joints={list(zip(self.joint_types, self.axes))})\n{self.text}"


def _rot(rpy) -> np.ndarray:
    """URDF rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def write_urdf(text: str | bytes, stem: str = "chain") -> Path:
    """Write ``text`` (or raw bytes) to a fresh file in this module's temporary folder."""
    path = _TMPDIR / f"{stem}_{next(_COUNTER)}.urdf"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    return path


def _f(x: float) -> str:
    return repr(float(x))


_coord = st.integers(-30, 30).map(lambda k: k / 100.0)  # metres, 1 cm grid
_angle = st.integers(-314, 314).map(lambda k: k / 100.0)  # radians, 0.01 grid
_xyz = st.tuples(_coord, _coord, _coord)
_rpy = st.tuples(_angle, _angle, _angle)
_mass = st.integers(1, 50).map(lambda k: k / 10.0)  # 0.1 .. 5 kg
_second_moment = st.integers(1, 100).map(lambda k: k / 1000.0)  # ∫x² dm / m, m²


@st.composite
def axes(draw) -> tuple[float, float, float]:
    """A random non-zero axis: integer components in [-3, 3] (so also oblique ones)."""
    a = draw(st.tuples(*(st.integers(-3, 3),) * 3).filter(lambda v: any(v)))
    return tuple(float(x) for x in a)


@st.composite
def inertias(draw) -> tuple[float, np.ndarray]:
    """(mass, 3×3 inertia about the centre of mass): PD, triangle inequality strict.

    Principal moments come from the second moments d_i > 0 of a body along its
    principal axes, J = (d2 + d3, d1 + d3, d1 + d2) m, which meet the triangle
    inequality with margin 2 d_k m; the tensor is then turned by a random rotation.
    """
    m = draw(_mass)
    d = np.array([draw(_second_moment) for _ in range(3)])
    J = m * np.array([d[1] + d[2], d[0] + d[2], d[0] + d[1]])
    R = _rot(draw(_rpy))
    I = R @ np.diag(J) @ R.T
    return m, 0.5 * (I + I.T)


def _inertial_xml(m: float, I: np.ndarray, xyz, rpy) -> str:
    return (
        "    <inertial>\n"
        f'      <origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, rpy))}"/>\n'
        f'      <mass value="{_f(m)}"/>\n'
        f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
        f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>\n'
        "    </inertial>\n"
    )


def _origin_xml(xyz, rpy) -> str:
    return f'    <origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, rpy))}"/>\n'


@st.composite
def chains(draw, min_joints: int = 1, max_joints: int = 7) -> Chain:
    """A random serial chain URDF, written to a temporary file (see module docstring)."""
    n = draw(st.integers(min_joints, max_joints))
    parts = ['<?xml version="1.0"?>\n<robot name="random_chain">\n  <link name="base"/>\n']
    parent = "base"
    if draw(st.booleans()):  # sometimes a fixed mount between the world and the arm
        parts.append(
            '  <joint name="mount" type="fixed">\n    <parent link="base"/>\n    <child link="mount_link"/>\n'
            + _origin_xml(draw(_xyz), draw(_rpy))
            + "  </joint>\n"
        )
        parts.append('  <link name="mount_link"/>\n')
        parent = "mount_link"
    joint_names, joint_types, link_names, unit_axes, fixed_children = [], [], [], [], []
    for i in range(n):
        jname, lname = f"j{i}", f"l{i}"
        jtype = draw(st.sampled_from(JOINT_TYPES))
        axis = draw(axes())
        parts.append(f'  <joint name="{jname}" type="{jtype}">\n    <parent link="{parent}"/>\n    <child link="{lname}"/>\n')
        parts.append(_origin_xml(draw(_xyz), draw(_rpy)))
        parts.append(f'    <axis xyz="{" ".join(map(_f, axis))}"/>\n')
        if jtype == "revolute":
            parts.append('    <limit lower="-3.0" upper="3.0" effort="100" velocity="10"/>\n')
        elif jtype == "prismatic":
            parts.append('    <limit lower="-0.5" upper="0.5" effort="100" velocity="10"/>\n')
        parts.append("  </joint>\n")

        # 0: own inertial only; 1: own + massive fixed child; 2: own + massless fixed
        # child; 3: no own inertial, all the mass in the fixed child
        kind = draw(st.sampled_from((0, 0, 1, 2, 3)))
        body = f'  <link name="{lname}">\n'
        if kind != 3:
            m, I = draw(inertias())
            body += _inertial_xml(m, I, draw(_xyz), draw(_rpy))
        parts.append(body + "  </link>\n")
        if kind:
            cname = f"{lname}_fixed"
            parts.append(
                f'  <joint name="{jname}_fixed" type="fixed">\n    <parent link="{lname}"/>\n    <child link="{cname}"/>\n'
                + _origin_xml(draw(_xyz), draw(_rpy))
                + "  </joint>\n"
            )
            child = f'  <link name="{cname}">\n'
            if kind in (1, 3):
                m, I = draw(inertias())
                child += _inertial_xml(m, I, draw(_xyz), draw(_rpy))
            parts.append(child + "  </link>\n")
            fixed_children.append(cname)
        joint_names.append(jname)
        joint_types.append(jtype)
        link_names.append(lname)
        a = np.asarray(axis)
        unit_axes.append(tuple(a / np.linalg.norm(a)))
        # the next joint hangs off the moving link or, sometimes, off its fixed child
        parent = f"{lname}_fixed" if kind and draw(st.booleans()) else lname
    parts.append("</robot>\n")
    text = "".join(parts)
    path = write_urdf(text)
    return Chain(path, text, tuple(joint_names), tuple(joint_types), tuple(link_names), tuple(unit_axes), tuple(fixed_children))
