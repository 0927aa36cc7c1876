"""URDF validation before Pinocchio sees the file.

Pinocchio loads a massless arm silently and returns NaN later; so every
URDF goes through yourdfpy (parsing, its own schema checks) and then mmac's
physical checks. Each failure is a :class:`~mmac.errors.URDFError` naming the file
and the link or joint at fault.
"""

from __future__ import annotations

import io
import logging
import re
from pathlib import Path

import numpy as np

from .errors import URDFError, nearest, unknown_name

#: The most moving joints mmac loads. Memory grows with the cube of the joint count nv:
#: Pinocchio's ``Data`` holds second-order derivative tensors of nv³ entries (about
#: 64 nv³ bytes: 17 MB at nv = 64, 1.7 GB at nv = 300), and the controller's
#: parametrization (the regressor bases, nv × nv × 10 nv floats per block, and their
#: index tables) peaks at about 2.3 kB × nv³ (measured: 0.5 GB at nv = 60, 2.6 GB at
#: nv = 100). 64 joints keep a robot and its controller within about 0.7 GB; larger
#: arms are refused before any of it is allocated.
MAX_JOINTS = 64
#: The most links (moving or fixed) a URDF may have: Pinocchio's URDF parser recurses
#: once per link of a chain, and a chain of 10 000 links overflows its stack.
MAX_LINKS = 2000

_MOVING = {"revolute", "continuous", "prismatic"}
_SUPPORTED = _MOVING | {"fixed"}


#: Joint types of the URDF format (anything else is a typo or not URDF).
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_XACRO = "{http://www.ros.org/wiki/xacro}"
_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: Numeric attributes checked before yourdfpy (which reports them without the element):
#: (element path below <link>/<joint>, attribute, how many numbers).
_LINK_NUMBERS = (
    ("inertial/origin", "xyz", 3),
    ("inertial/origin", "rpy", 3),
    ("inertial/mass", "value", 1),
    *(("inertial/inertia", a, 1) for a in _INERTIA),
    *((f"{part}/origin", a, 3) for part in ("visual", "collision") for a in ("xyz", "rpy")),
    *((f"{part}/geometry/box", "size", 3) for part in ("visual", "collision")),
    *((f"{part}/geometry/{shape}", a, 1) for part in ("visual", "collision")
      for shape, a in (("cylinder", "radius"), ("cylinder", "length"), ("sphere", "radius"))),
    *((f"{part}/geometry/mesh", "scale", 3) for part in ("visual", "collision")),
)
_JOINT_NUMBERS = (
    ("origin", "xyz", 3),
    ("origin", "rpy", 3),
    ("axis", "xyz", 3),
    *(("limit", a, 1) for a in ("lower", "upper", "effort", "velocity")),
    *(("dynamics", a, 1) for a in ("damping", "friction")),
    *(("mimic", a, 1) for a in ("multiplier", "offset")),
)


def _numbers(text: str, count: int, what: str, path: Path, **where) -> list[float]:
    parts = text.split()
    try:
        values = [float(v) for v in parts]
    except ValueError:
        values = None
    if values is None or len(values) != count:
        expected = "a number" if count == 1 else f"{count} numbers"
        raise URDFError(f"{what}: expected {expected}, got {text!r}", path=path, **where)
    return values


def _check_elements(root, path: Path) -> None:
    """Structural checks on the raw XML, each naming the link or joint at fault: names,
    joint types and parent/child references present, numeric attributes numeric."""
    for el in root.iter():
        if isinstance(el.tag, str) and el.tag.startswith(_XACRO):
            raise URDFError("this is a xacro file, not a URDF: expand it first (xacro file.xacro > file.urdf)", path=path)
    seen: dict[str, set] = {"link": set(), "joint": set()}
    for kind in ("link", "joint"):
        for el in root.findall(kind):
            name = el.get("name")
            if not name:
                raise URDFError(f"a <{kind}> (line {el.sourceline}) has no name attribute", path=path)
            if name in seen[kind]:
                raise URDFError(f"{kind} defined twice", path=path, **{kind: name})
            seen[kind].add(name)
    for link in root.findall("link"):
        name = link.get("name")
        inertials = link.findall("inertial")
        if len(inertials) > 1:
            raise URDFError(f"{len(inertials)} <inertial> elements, expected at most one", path=path, link=name)
        for inertial in inertials:
            mass = inertial.find("mass")
            if mass is None or mass.get("value") is None:
                raise URDFError("<inertial> has no <mass value=...>", path=path, link=name)
            inertia = inertial.find("inertia")
            if inertia is None:
                raise URDFError("<inertial> has no <inertia> (ixx ixy ixz iyy iyz izz)", path=path, link=name)
            missing = [a for a in _INERTIA if inertia.get(a) is None]
            if missing:
                raise URDFError(f"<inertia> is missing {', '.join(missing)}", path=path, link=name)
        for sub, attr, count in _LINK_NUMBERS:
            for el in link.findall(sub):
                if el.get(attr) is not None:
                    _numbers(el.get(attr), count, f"<{sub.rsplit('/', 1)[-1]} {attr}> of {sub.split('/')[0]}", path, link=name)
    for joint in root.findall("joint"):
        name = joint.get("name")
        jtype = joint.get("type")
        if not jtype:
            raise URDFError(f"joint has no type attribute; URDF types are {', '.join(URDF_JOINT_TYPES)}", path=path, joint=name)
        if jtype not in URDF_JOINT_TYPES:
            raise URDFError(unknown_name("joint type", jtype, URDF_JOINT_TYPES), path=path, joint=name)
        for role in ("parent", "child"):
            el = joint.find(role)
            if el is None or not el.get("link"):
                raise URDFError(f"joint has no <{role} link=...>", path=path, joint=name)
        for sub, attr, count in _JOINT_NUMBERS:
            el = joint.find(sub)
            if el is not None and el.get(attr) is not None:
                _numbers(el.get(attr), count, f"<{sub} {attr}>", path, joint=name)
        axis = joint.find("axis")
        if axis is not None and axis.get("xyz") is None:
            # yourdfpy would read the default (1, 0, 0), Pinocchio (urdfdom) a zero axis
            raise URDFError("<axis> has no xyz attribute", path=path, joint=name)
        if jtype in ("revolute", "prismatic"):
            limit = joint.find("limit")
            if limit is None:  # urdfdom (Pinocchio's parser) refuses it too
                raise URDFError(
                    f"a {jtype} joint needs a <limit effort=... velocity=...> element (the URDF format requires it; "
                    "lower and upper may be left out for a joint without limits)",
                    path=path,
                    joint=name,
                )
            if (limit.get("lower") is None) != (limit.get("upper") is None):
                given = "lower" if limit.get("lower") is not None else "upper"
                raise URDFError(
                    f"joint limits: <limit> gives {given} only: give both lower and upper, or neither (a joint without limits)",
                    path=path,
                    joint=name,
                )
            if limit.get("lower") is None:  # no limits: see unlimited_joints
                continue
            lo, hi = float(limit.get("lower")), float(limit.get("upper"))
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise URDFError(f"joint limits: expected finite numbers, got lower={lo:g}, upper={hi:g}", path=path, joint=name)
            if not lo <= hi:
                raise URDFError(f"joint limits: expected lower ≤ upper, got lower={lo:g} > upper={hi:g}", path=path, joint=name)


def _parse(path: Path, locked_joints=()):
    import yourdfpy
    from lxml import etree

    if path.stat().st_size == 0:
        raise URDFError("malformed URDF: the file is empty", path=path)
    # yourdfpy silently falls back to a recovering parser on XML syntax errors (a
    # truncated file then loads partly): parse strictly first
    try:
        parser = etree.XMLParser(resolve_entities=False, no_network=True)
        root = etree.parse(str(path), parser).getroot()
    except etree.XMLSyntaxError as exc:
        raise URDFError(f"malformed URDF (XML syntax error: {exc})", path=path) from exc
    if root is None:
        raise URDFError("malformed URDF: no XML element", path=path)
    if root.tag != "robot":
        raise URDFError(f"malformed URDF: the root element is <{root.tag}>, not <robot>", path=path)
    _check_size(root, path, locked_joints)
    _check_elements(root, path)
    # yourdfpy logs schema problems and collects them in .errors
    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    named = _named(root, path)
    try:
        source = str(path) if named is None else io.BytesIO(named.encode())
        urdf = yourdfpy.URDF.load(source, build_scene_graph=False, load_meshes=False, load_collision_meshes=False,
                                  mesh_dir=str(path.parent))
    except Exception as exc:  # lxml.etree.XMLSyntaxError, ValueError, KeyError, ...
        raise URDFError(f"malformed URDF ({type(exc).__name__}: {exc})", path=path) from exc
    if urdf.robot is None:
        raise URDFError("malformed URDF: no <robot> element", path=path)
    return urdf


def _named(root, path: Path) -> str | None:
    """The URDF's XML with ``<robot name>`` set to the file's stem if it has none, else None."""
    if root.get("name"):
        return None
    from lxml import etree

    root.set("name", path.stem)
    return etree.tostring(root, encoding="unicode")


def named_urdf_xml(path) -> str | None:
    """For a URDF whose ``<robot>`` has no name (ur_description's ``ur3.urdf``), its XML
    with the name set to the file's stem; None when the robot is named (parse the file).
    The URDF format requires the name and urdfdom (Pinocchio's parser) and yourdfpy refuse
    a file without it, but nothing in the dynamics uses it: mmac names such a robot after
    its file."""
    path = Path(path)
    root = _root_or_none(path)  # None: the parser that reads the file says what is wrong
    return None if root is None else _named(root, path)


def validate_urdf(path, *, locked_joints=()) -> None:
    """Raise :class:`URDFError` unless the URDF at ``path`` describes a usable fixed-base arm.

    Checks: a non-empty, well-formed XML file (not xacro) with a ``<robot>`` root (one
    without a name is named after the file's stem, see :func:`named_urdf_xml`);
    every link and joint named once; every joint with a URDF type (the nearest one
    suggested), a ``<parent link>`` and a ``<child link>``; numeric attributes with the
    right count of numbers (origins, axes, masses, inertias, limits, geometry);
    ``<inertial>`` with ``<mass>`` and all six ``<inertia>`` entries; revolute and
    prismatic joints with a ``<limit>`` element whose lower and upper are finite, lower ≤
    upper, or both left out (a joint without limits: :func:`unlimited_joints`); yourdfpy's validation; a single
    tree (no dangling link, no second root, no cycle, no link with two parents, no
    unknown parent/child); supported joint types (no floating base); no ``<mimic>`` on
    a moving joint unless it is locked (a ``<mimic>`` on a fixed joint is ignored, as
    Pinocchio does: a fixed joint follows nothing); finite, non-zero
    axes of moving joints; finite, non-negative masses and finite inertias; a positive
    semi-definite inertia tensor meeting the triangle inequality, and no inertia without
    mass, for every link except those welded to the world (:func:`welded_to_world`:
    the root and what fixed or locked joints attach to it, whose inertia enters no
    dynamics), to within the robot's round-off (:data:`INERTIA_ROUNDOFF`);
    at most :data:`MAX_LINKS` links and :data:`MAX_JOINTS` moving (not locked) joints.
    :func:`mmac.load_robot` then checks the model Pinocchio built: its merged bodies and
    its mass matrix, which decides whether massless links are harmless (a link without
    ``<inertial>`` is fine when what it carries gives every joint direction inertia).
    """
    path = Path(path)
    urdf = _parse(path, locked_joints)
    robot = urdf.robot
    try:
        ok = urdf.validate()
    except Exception as exc:
        raise URDFError(f"malformed URDF ({type(exc).__name__}: {exc})", path=path) from exc
    # yourdfpy wants lower and upper in every <limit>; _check_elements allows neither (no limits)
    errors = [e for e in urdf.errors if not re.search(r"<limit> of joint is missing attribute '(lower|upper)'", str(e))]
    if not ok and errors:
        raise URDFError(f"yourdfpy validation failed: {'; '.join(map(str, errors))}", path=path)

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
            why = " (a floating base: mmac handles fixed-base arms)" if joint.type == "floating" else ""
            raise URDFError(
                f"joint type '{joint.type}' is not supported{why}; supported: revolute, continuous, prismatic, fixed",
                path=path,
                joint=joint.name,
            )
        # a fixed joint cannot follow another joint: Pinocchio (and the URDF's dynamics)
        # ignore its <mimic>, and so does mmac
        if joint.mimic is not None and joint.type != "fixed" and joint.name not in set(locked_joints):
            raise URDFError("mimic joints are not supported (lock it with locked_joints=...)", path=path, joint=joint.name)
        if joint.type in _MOVING:
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0.0, 0.0], dtype=float)
            if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
                raise URDFError(f"joint axis {axis} is zero or not finite", path=path, joint=joint.name)
        if not np.all(np.isfinite(np.asarray(joint.origin if joint.origin is not None else np.eye(4), float))):
            raise URDFError("joint origin is not finite", path=path, joint=joint.name)

    roots = [name for name in links if name not in parent_of]
    if not roots:
        raise URDFError("no root link: every link has a parent joint (the joints form a cycle)", path=path)
    if len(roots) != 1:
        # one root is the base; every other parentless link is dangling or a second tree
        connected = [r for r in roots if children[r]]
        base = connected[0] if connected else roots[0]
        others = [r for r in roots if r != base]
        second = [r for r in others if children[r]]
        if second:
            raise URDFError(
                f"a second root link (the first is '{base}'): a URDF must be a single tree", path=path, link=second[0]
            )
        raise URDFError(f"link is not connected to the tree (dangling); the base is '{base}'", path=path, link=others[0])
    reached, stack = {roots[0]}, [roots[0]]
    while stack:
        for j in children[stack.pop()]:
            if j.child not in reached:
                reached.add(j.child)
                stack.append(j.child)
    cut = [name for name in links if name not in reached]
    if cut:
        raise URDFError(f"link is on a cycle of joints, not reachable from the base '{roots[0]}'", path=path, link=cut[0])

    types = {j.name: j.type for j in robot.joints}
    moving = [j.name for j in robot.joints if j.type in _MOVING]
    for name in locked_joints:
        if types.get(name) == "fixed":
            raise URDFError(f"cannot lock a fixed joint: it is rigid already; moving joints are {moving}", path=path, joint=name)
        if name not in types:
            raise URDFError(
                f"cannot lock unknown joint '{name}'{nearest(name, moving)}; moving joints are {moving}", path=path, joint=name
            )

    welded = welded_to_world(roots[0], children, locked_joints)
    atol = INERTIA_ROUNDOFF * inertia_scale(_tensor(link) for link in robot.links if link.name not in welded)
    for link in robot.links:
        _check_link_inertial(link, path, atol=atol, welded=link.name in welded)


def welded_to_world(root: str, children: dict[str, list], locked_joints=()) -> set[str]:
    """The links rigidly attached to the world in the model mmac builds: the root and
    every link reached from it through fixed joints and ``locked_joints`` (Pinocchio's
    ``buildReducedModel`` merges what a locked joint carries into its parent, here the
    world). No joint moves them, so their inertia never enters D(q), C or φ (it joins
    Pinocchio's universe body, which a fixed base never accelerates). A link welded to a
    *moving* body is not among them: its inertia merges into that body."""
    locked = set(locked_joints)
    welded, stack = {root}, [root]
    while stack:
        for joint in children[stack.pop()]:
            if (joint.type == "fixed" or joint.name in locked) and joint.child not in welded:
                welded.add(joint.child)
                stack.append(joint.child)
    return welded


def _tensor(link) -> np.ndarray:
    """The 3×3 inertia tensor of a yourdfpy link (zero without ``<inertial>``)."""
    inertial = link.inertial
    if inertial is None or inertial.inertia is None:
        return np.zeros((3, 3))
    return np.asarray(inertial.inertia, dtype=float)


def _check_size(root, path: Path, locked_joints) -> None:
    """At most :data:`MAX_LINKS` links and :data:`MAX_JOINTS` moving joints (not locked):
    what Pinocchio and the controller can hold, checked before either allocates."""
    links = len(root.findall("link"))
    if links > MAX_LINKS:
        raise URDFError(
            f"{links} links: mmac loads at most {MAX_LINKS} (Pinocchio's URDF parser recurses once per link "
            "of a chain and would overflow its stack)",
            path=path,
        )
    locked = set(locked_joints)
    moving = sum(1 for j in root.findall("joint") if j.get("type") in _MOVING and j.get("name") not in locked)
    if moving > MAX_JOINTS:
        raise URDFError(
            f"{moving} moving joints: mmac handles arms of at most {MAX_JOINTS} (the memory of the dynamics and of the "
            f"controller's regressors grows as nv³: Pinocchio's data would take about {64 * moving**3 / 1e9:.2g} GB "
            f"and the parametrization about {2300 * moving**3 / 1e9:.2g} GB); lock the joints you do not control "
            "(locked_joints=...)",
            path=path,
        )


def _check_link_inertial(link, path: Path, *, atol: float = 0.0, welded: bool = False) -> None:
    """A link's mass and inertia: finite, mass ≥ 0 (every link); and, unless the link is
    ``welded`` to the world (its inertia enters no dynamics), an inertia tensor that is
    positive semi-definite and meets the triangle inequality to within ``atol`` (the
    robot's round-off, :data:`INERTIA_ROUNDOFF`), and none without mass."""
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
    if welded:
        return
    if m > 0:
        # a single link may be an idealized rod or point mass; the merged moving body
        # must be positive definite (checked on the Pinocchio model)
        check_inertia_tensor(I, link.name, path, definite=False, atol=atol)
    elif np.abs(I).max() > 0:
        raise URDFError("link has inertia but zero mass", path=path, link=link.name)


#: Round-off allowed in the inertia checks, relative to the robot's inertia scale
#: (:func:`inertia_scale`, its largest principal moment): 100 machine epsilons, about
#: 2e-14. The inertias of a URDF are computed (CAD tools rotate tensors, Pinocchio sums
#: merged bodies) in double precision, each step off by a few ε of the largest number
#: involved, so a link whose true tensor is zero or degenerate may come out at ±1e-35
#: (iCub's head: ixz = 2.4e-35, moments ±2.4e-35). What is within this of zero, relative
#: to the robot, is zero; a physical inertia is many orders of magnitude above it.
INERTIA_ROUNDOFF = 100 * float(np.finfo(float).eps)


def inertia_scale(tensors) -> float:
    """The inertia scale of a robot: the largest principal moment of its bodies' 3×3
    inertia tensors (0 if none: the checks are then exact). Non-finite tensors are left
    to the checks."""
    scale = 0.0
    for I in tensors:
        I = np.asarray(I, float)
        if np.all(np.isfinite(I)):
            scale = max(scale, float(np.abs(np.linalg.eigvalsh(0.5 * (I + I.T))).max()))
    return scale


def check_inertia_tensor(I_c: np.ndarray, link: str, path, *, rtol: float = 1e-9, atol: float = 0.0,
                         definite: bool = True) -> None:
    """Positive definite (semi-definite if not ``definite``: idealized rods and point
    masses of single URDF links), and principal moments meeting the triangle inequality.

    Both tolerate ``rtol`` times the tensor's own largest moment plus ``atol``, the robot's
    round-off (:data:`INERTIA_ROUNDOFF` times :func:`inertia_scale`): a moment within
    ``atol`` of zero counts as zero (so it fails ``definite``)."""
    if not np.all(np.isfinite(I_c)):
        raise URDFError("inertia tensor has non-finite entries", path=path, link=link)
    if np.abs(I_c - I_c.T).max() > 1e-12 * max(1.0, np.abs(I_c).max()):
        raise URDFError("inertia tensor is not symmetric", path=path, link=link)
    lam = np.linalg.eigvalsh(I_c)
    scale = max(abs(lam).max(), 1e-300)
    if lam[0] <= atol if definite else lam[0] < -rtol * scale - atol:
        kind = "positive definite" if definite else "positive semi-definite"
        raise URDFError(f"inertia tensor is not {kind} (principal moments {lam})", path=path, link=link)
    if lam[0] + lam[1] < lam[2] * (1 - rtol) - rtol * scale - atol:
        raise URDFError(
            f"inertia tensor breaks the triangle inequality: principal moments {lam} "
            f"({lam[0]:.6g} + {lam[1]:.6g} < {lam[2]:.6g})",
            path=path,
            link=link,
        )


def unlimited_joints(path) -> set[str]:
    """The revolute and prismatic joints of the URDF at ``path`` whose ``<limit>`` gives
    neither lower nor upper (centauro's wheels, quadruped's knees): joints without limits,
    like a continuous joint. The URDF format reads the missing values as 0 (urdfdom gives
    Pinocchio the range [0, 0]); mmac gives them the range (−inf, inf). Empty if the file
    cannot be read."""
    root = _root_or_none(path)
    if root is None:
        return set()
    return {
        j.get("name")
        for j in root.findall("joint")
        if j.get("type") in ("revolute", "prismatic") and j.find("limit") is not None
        and j.find("limit").get("lower") is None and j.find("limit").get("upper") is None
    }


def links_without_inertial(path) -> tuple[set[str], set[str]]:
    """The names of the URDF's links that carry no mass: (those without an ``<inertial>``
    element, those whose ``<mass value>`` is 0), what a singular mass matrix is
    explained by. Empty sets if the file cannot be read."""
    root = _root_or_none(path)
    if root is None:
        return set(), set()
    without, zero = set(), set()
    for el in root.findall("link"):
        mass = el.find("inertial/mass")
        if el.find("inertial") is None:
            without.add(el.get("name"))
        elif mass is not None and _float(mass.get("value")) == 0:
            zero.add(el.get("name"))
    return without, zero


def _root_or_none(path):
    """The root element of the XML file at ``path`` (lxml, no entities, no network), or
    None if it cannot be read or parsed (for helpers of files already validated)."""
    from lxml import etree

    try:
        return etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    except (OSError, etree.XMLSyntaxError):
        return None


def _float(text) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None
