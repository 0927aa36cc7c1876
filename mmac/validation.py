"""URDF validation before Pinocchio sees the file.

Pinocchio loads a massless moving link silently and returns NaN later; so every
URDF goes through yourdfpy (parsing, its own schema checks) and then mmac's
physical checks. Each failure is a :class:`~mmac.errors.URDFError` naming the file
and the link or joint at fault.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .errors import URDFError

_MOVING = {"revolute", "continuous", "prismatic"}
_SUPPORTED = _MOVING | {"fixed"}


def _parse(path: Path):
    import yourdfpy
    from lxml import etree

    # yourdfpy silently falls back to a recovering parser on XML syntax errors (a
    # truncated file then loads partly): parse strictly first
    try:
        root = etree.parse(str(path), etree.XMLParser()).getroot()
    except etree.XMLSyntaxError as exc:
        raise URDFError(f"malformed URDF (XML syntax error: {exc})", path=path) from exc
    if root.tag != "robot":
        raise URDFError(f"malformed URDF: the root element is <{root.tag}>, not <robot>", path=path)
    # yourdfpy logs schema problems and collects them in .errors
    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    except Exception as exc:  # lxml.etree.XMLSyntaxError, ValueError, KeyError, ...
        raise URDFError(f"malformed URDF ({type(exc).__name__}: {exc})", path=path) from exc
    if urdf.robot is None:
        raise URDFError("malformed URDF: no <robot> element", path=path)
    return urdf


def validate_urdf(path, *, locked_joints=()) -> None:
    """Raise :class:`URDFError` unless the URDF at ``path`` describes a usable fixed-base arm.

    Checks: well-formed XML with a ``<robot>``; yourdfpy's validation; a single tree
    (no dangling link, no link with two parents, no unknown parent/child); supported
    joint types; finite, non-zero axes of moving joints; finite, non-negative masses
    and finite inertias; a positive definite inertia tensor meeting the triangle
    inequality for every link with mass; and a positive mass on every body that a
    moving (not locked) joint carries.
    """
    path = Path(path)
    urdf = _parse(path)
    robot = urdf.robot
    try:
        ok = urdf.validate()
    except Exception as exc:
        raise URDFError(f"malformed URDF ({type(exc).__name__}: {exc})", path=path) from exc
    if not ok:
        raise URDFError(f"yourdfpy validation failed: {'; '.join(map(str, urdf.errors))}", path=path)

    links = {link.name: link for link in robot.links}
    if len(links) != len(robot.links):
        seen = set()
        for link in robot.links:
            if link.name in seen:
                raise URDFError("link defined twice", path=path, link=link.name)
            seen.add(link.name)
    if not links:
        raise URDFError("URDF has no link", path=path)

    parent_of: dict[str, str] = {}
    children: dict[str, list] = {name: [] for name in links}
    for joint in robot.joints:
        for role, name in (("parent", joint.parent), ("child", joint.child)):
            if name not in links:
                raise URDFError(f"{role} link '{name}' does not exist", path=path, joint=joint.name)
        if joint.child in parent_of:
            raise URDFError(f"link has two parent joints ('{parent_of[joint.child]}', '{joint.name}')", path=path, link=joint.child)
        parent_of[joint.child] = joint.name
        children[joint.parent].append(joint)
        if joint.type not in _SUPPORTED:
            raise URDFError(
                f"joint type '{joint.type}' is not supported (revolute, continuous, prismatic, fixed)",
                path=path,
                joint=joint.name,
            )
        if joint.mimic is not None and joint.name not in set(locked_joints):
            raise URDFError("mimic joints are not supported (lock it with locked_joints=...)", path=path, joint=joint.name)
        if joint.type in _MOVING:
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0.0, 0.0], dtype=float)
            if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
                raise URDFError(f"joint axis {axis} is zero or not finite", path=path, joint=joint.name)
        if not np.all(np.isfinite(np.asarray(joint.origin if joint.origin is not None else np.eye(4), float))):
            raise URDFError("joint origin is not finite", path=path, joint=joint.name)

    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        # one root is the base; every other parentless link is dangling
        connected = [r for r in roots if children[r]]
        base = connected[0] if connected else roots[0]
        dangling = [r for r in roots if r != base]
        raise URDFError(
            f"link is not connected to the tree (dangling); the base is '{base}'",
            path=path,
            link=dangling[0],
        )

    for link in robot.links:
        _check_link_inertial(link, path)

    locked = set(locked_joints)
    joint_names = {j.name for j in robot.joints}
    for name in locked:
        if name not in joint_names:
            raise URDFError(f"cannot lock unknown joint '{name}'", path=path, joint=name)

    # every body carried by a moving joint must have mass: sum over the links rigidly
    # attached to the joint's child (through fixed or locked joints)
    def rigid_mass(link_name: str) -> float:
        total = _mass(links[link_name])
        for j in children[link_name]:
            if j.type == "fixed" or j.name in locked:
                total += rigid_mass(j.child)
        return total

    for joint in robot.joints:
        if joint.type in _MOVING and joint.name not in locked:
            if not rigid_mass(joint.child) > 0:
                raise URDFError(
                    f"moving link is massless (moved by joint '{joint.name}'); Pinocchio would give "
                    "a singular mass matrix",
                    path=path,
                    link=joint.child,
                )


def _mass(link) -> float:
    if link.inertial is None or link.inertial.mass is None:
        return 0.0
    return float(link.inertial.mass)


def _check_link_inertial(link, path: Path) -> None:
    from .robot import _check_inertia_tensor

    inertial = link.inertial
    if inertial is None:
        return
    m = inertial.mass
    if m is None:
        m = 0.0
    m = float(m)
    if not np.isfinite(m):
        raise URDFError(f"mass is not finite ({m})", path=path, link=link.name)
    if m < 0:
        raise URDFError(f"mass is negative ({m})", path=path, link=link.name)
    I = np.zeros((3, 3)) if inertial.inertia is None else np.asarray(inertial.inertia, dtype=float)
    if not np.all(np.isfinite(I)):
        raise URDFError("inertia has non-finite entries", path=path, link=link.name)
    if inertial.origin is not None and not np.all(np.isfinite(np.asarray(inertial.origin, float))):
        raise URDFError("inertial origin is not finite", path=path, link=link.name)
    if m > 0:
        # a single link may be an idealized rod or point mass; the merged moving body
        # must be positive definite (checked on the Pinocchio model)
        _check_inertia_tensor(I, link.name, path, definite=False)
    elif np.abs(I).max() > 0:
        raise URDFError("link has inertia but zero mass", path=path, link=link.name)
