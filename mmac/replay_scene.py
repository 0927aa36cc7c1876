"""The replay's scene: a result's frames, the robot's geometry, the camera and the keyframes.

:func:`build_scene` loads the replay of a result into a meshcat viewer (a live one, or
the :class:`~mmac.replay_page.OfflineWindow` of a saved page); :mod:`mmac.replay` writes
it as a page or plays it live. See :mod:`mmac.replay` for what is drawn.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer

from .errors import ConfigurationError, MmacError, URDFError
from .replay_page import MeshVisualizer, OfflineWindow
from .replay_payload import add_payloads, show_payloads
from .results import SimulationResult, load_result
from .robot import (
    BUNDLED_ROBOTS,
    EXAMPLE_ROBOTS,
    Robot,
    bundled_robot_path,
    example_robot_data_dir,
    load_robot,
)

#: Colours of the models (matplotlib's tab10), σ = 0, 1, ...; more models get evenly spaced hues.
TAB10 = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
#: Colour of the arm under a fixed controller (σ = −1).
NEUTRAL = (0.45, 0.45, 0.5)
GHOST = (0.3, 0.3, 0.35, 0.3)
DESIRED_PATH = (0.3, 0.3, 0.3)
#: Radius (m) of the sphere drawn for a link whose mesh file is not found.
PLACEHOLDER_RADIUS = 0.02
#: Background gradient, top and bottom.
BACKGROUND = ([0.98, 0.98, 0.98], [0.8, 0.8, 0.83])

ROOT = "mmac"  # every node of the scene hangs under /meshcat/mmac
_FOV = 75.0  # meshcat's default camera: vertical field of view (degrees)
_FAR = 100.0  # and far plane (m)


def model_colors(N: int) -> np.ndarray:
    """(N, 3) RGB in [0, 1]: tab10 for N ≤ 10, else N evenly spaced hues."""
    if N <= len(TAB10):
        return np.array([[int(h[i : i + 2], 16) / 255 for i in (1, 3, 5)] for h in TAB10[:N]]).reshape(N, 3)
    import colorsys

    return np.array([colorsys.hsv_to_rgb(k / N, 0.75, 0.85) for k in range(N)])


# ============================================================================ inputs
def as_result(result) -> SimulationResult:
    """``result`` itself, or the result saved at that path (:func:`mmac.load_result`)."""
    if isinstance(result, SimulationResult):
        return result
    if isinstance(result, (str, os.PathLike)):
        return load_result(result)  # MmacError naming the file if it is missing
    raise ConfigurationError(f"result must be a SimulationResult or a result file path, got {type(result).__name__}")


def robot_of(result, robot: Robot | None = None) -> Robot:
    """The robot to draw ``result`` with: ``robot`` if given, else the one it was simulated
    on, reloaded from ``result.info["robot"]`` (its URDF and locked joints).

    Raises:
        ConfigurationError: the result names no robot file (a run on an in-memory model,
            an old result), its URDF no longer exists, or the robot's nv differs from the
            result's (the message names the field or file).
    """
    result = as_result(result)
    if robot is None:
        info = result.info.get("robot")
        if not isinstance(info, dict):
            raise ConfigurationError(
                "the result has no info['robot'] (saved by an older mmac?): pass the robot to draw it with (robot=...)"
            )
        urdf = info.get("urdf")
        if not urdf:
            raise ConfigurationError(
                f"the result was simulated on an in-memory model of {info.get('name', 'a robot')!r} "
                "(info['robot']['urdf'] is null): pass the robot to draw it with (robot=...)"
            )
        robot = load_robot(_source(Path(urdf)), locked_joints=info.get("locked_joints") or ())
    elif not isinstance(robot, Robot):
        raise ConfigurationError(f"robot must be a mmac Robot, got {type(robot).__name__}")
    nv = result.q.shape[1] if result.q.ndim == 2 else None
    if nv != robot.nv:
        raise ConfigurationError(
            f"the result's q has shape {result.q.shape} but robot {robot.name!r} has nv = {robot.nv} "
            f"(joints {robot.joint_names}): not the robot of this result"
        )
    return robot


def _source(urdf: Path):
    """What to reload a result's robot from: a robot shipped with mmac or example-robot-data
    by its name when ``urdf`` is (or was, in another install) that robot's file, so that
    its meshes are found; else the file itself."""
    text = urdf.as_posix()
    for name, rel in {**EXAMPLE_ROBOTS, **BUNDLED_ROBOTS}.items():
        if text.endswith("/" + rel):
            try:
                known = bundled_robot_path(name) if name in BUNDLED_ROBOTS else example_robot_data_dir() / "robots" / rel
            except MmacError:  # pragma: no cover - example-robot-data is a dependency
                continue
            if not urdf.exists() or (known.exists() and known.samefile(urdf)):
                return name
    if not urdf.is_file():
        raise ConfigurationError(
            f"info['robot']['urdf'] of the result is {urdf}, which no longer exists: "
            "pass the robot to draw it with (robot=...)"
        )
    return urdf


#: The highest frame rate a replay is sampled at (a screen shows no more).
MAX_FPS = 120.0
#: The most frames a replay holds (10 minutes at 30 fps): every frame costs one transform
#: per moving mesh in the page, so a longer run is replayed at a lower ``fps``.
MAX_FRAMES = 18_000


def _frames(result: SimulationResult, fps: float):
    """Frame times t_k = t_0 + k/fps up to the last finite sample, with q, q_d (linearly
    interpolated) and σ (held) there: (t (K,), q (K, nv), q_d (K, nv), sigma (K,), fps).

    The work is bounded by the result's real size, not by what its numbers claim: never
    more frames than recorded samples (a run whose times were stretched a millionfold
    is sampled at its own samples, spread over its span, and the returned fps is then
    lower than asked), at most :data:`MAX_FPS` frames a second and :data:`MAX_FRAMES` in all.
    Inconsistent arrays (:func:`_check_result`) raise :class:`MmacError`."""
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        fps = float("nan")
    if not (np.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise ConfigurationError(f"fps must be a positive number of at most {MAX_FPS:g}, got {fps:g}")
    t, q, e, sigma = _check_result(result)
    finite = np.isfinite(q).all(axis=1) & np.isfinite(e).all(axis=1)
    n = int(np.argmin(finite)) if not finite.all() else t.size  # the finite prefix (a failed run's partial result)
    if n == 0:
        raise ConfigurationError("the result has no finite sample to replay")
    t, q, q_d, sigma = t[:n], q[:n], q[:n] - e[:n], sigma[:n]
    span = float(t[-1] - t[0])
    K = min(int(np.floor(span * fps + 1e-9)) + 1, n)
    if K > MAX_FRAMES:
        raise ConfigurationError(
            f"the replay of {span:.6g} s at {fps:g} fps would have {K} frames, at most {MAX_FRAMES}: "
            f"replay it at fps ≤ {max((MAX_FRAMES - 1) / span, 1e-3):.3g}"
        )
    if K < int(np.floor(span * fps + 1e-9)) + 1:  # fewer samples than frames: one frame per sample, evenly spread
        fps = (K - 1) / span
    tf = t[0] + np.arange(K) / fps if K > 1 else t[:1]

    def interp(x):
        return np.column_stack([np.interp(tf, t, x[:, j]) for j in range(x.shape[1])])

    held = sigma[np.searchsorted(t, tf + 1e-12, side="right") - 1]
    return tf, interp(q), interp(q_d), held, fps


def _check_result(result: SimulationResult):
    """(t, q, e, σ) of ``result`` as arrays, checked against each other: one row per
    sample, t finite and strictly increasing, σ integer model indices in [−1, N), N
    (``info["N"]``) the number of models the arrays hold. Raises :class:`MmacError`
    naming the field, so that a crafted file can neither crash nor stall the replay."""
    try:
        t, q, e = (np.asarray(getattr(result, n), float) for n in ("t", "q", "e"))
        sigma_raw = np.asarray(result.sigma)
    except (TypeError, ValueError, AttributeError) as exc:
        raise MmacError(f"result: t, q, e and sigma must be numeric arrays ({exc})") from exc
    if t.ndim != 1 or t.size == 0 or q.ndim != 2 or q.shape[0] != t.size or e.shape != q.shape or sigma_raw.shape != t.shape:
        raise MmacError(f"result arrays t {t.shape}, q {q.shape}, e {e.shape}, sigma {sigma_raw.shape} do not match "
                        "(expected t (T,), q and e (T, nv), sigma (T,))")
    if not np.all(np.isfinite(t)) or (t.size > 1 and not np.all(np.diff(t) > 0)):
        k = int(np.flatnonzero(~np.isfinite(t) | np.r_[False, np.diff(t) <= 0])[0]) if t.size > 1 else 0
        raise MmacError(f"result: t must be finite and strictly increasing, got t[{k}] = {t[k]:.6g} after {t[max(k - 1, 0)]:.6g}")
    if not np.issubdtype(sigma_raw.dtype, np.number) or not np.all(np.isfinite(sigma_raw)) or np.any(sigma_raw != np.round(sigma_raw)):
        raise MmacError(f"result: sigma must hold integer model indices, got dtype {sigma_raw.dtype} with values like "
                        f"{sigma_raw.flat[0]!r}")
    sigma = sigma_raw.astype(np.int64)
    J = np.asarray(getattr(result, "J", np.zeros((t.size, 0))))
    held = J.shape[1] if J.ndim == 2 and J.shape[0] == t.size else None
    N = result.info.get("N") if isinstance(result.info, dict) else None
    if N is not None and (isinstance(N, bool) or not isinstance(N, (int, np.integer, float)) or N != int(N) or N < 0
                          or (held is not None and held > 0 and int(N) != held)):
        raise MmacError(f"result: info['N'] = {N!r} does not match the {held} models of its cost array J {J.shape}")
    models = int(N) if N is not None else (held or 0)
    limit = models or 64  # a result that holds no model count: indices of at most 64 models
    bad = np.flatnonzero((sigma < -1) | (sigma >= limit))
    if bad.size:
        k = int(bad[0])
        of = f"its N = {models} models (0 … {models - 1}" if models else f"a result without info['N'] (0 … {limit - 1}"
        raise MmacError(f"result: sigma[{k}] = {sigma[k]} is not a model index of {of}, or −1 for a fixed controller)")
    return t, q, e, sigma


# ============================================================================ geometry
def _geometry(robot: Robot, allow_outside_meshes: bool = False) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """(model, visual, collision) of the robot's URDF, reduced by its locked joints; every
    mesh from the robot's own tree unless ``allow_outside_meshes`` (:func:`_check_meshes`)."""
    if robot.urdf_path is None:
        raise ConfigurationError(f"robot {robot.name!r} was built in memory: it has no URDF geometry to draw")
    urdf = str(robot.urdf_path)
    dirs = _package_dirs(robot)
    text, missing = _with_meshes_found(Path(urdf), dirs)
    if missing:
        shown = "; ".join(f"link {link!r}: {name!r}" for link, name in missing[:5]) + ("; …" if len(missing) > 5 else "")
        warnings.warn(f"{urdf}: {len(missing)} mesh file(s) not found (package dirs {dirs}), drawn as "
                      f"{PLACEHOLDER_RADIUS * 100:g} cm spheres in the replay: {shown}", UserWarning, stacklevel=3)
    try:
        full = pin.buildModelFromXML(text)  # the file's model (its name set if it had none: urdfdom needs one)
        geoms = [pin.buildGeomFromUrdfString(full, text, kind, package_dirs=dirs)
                 for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION)]
    except (ValueError, RuntimeError, OSError) as exc:  # e.g. a mesh file that cannot be read
        raise URDFError(f"cannot load the geometry (package dirs {dirs}): {exc}", path=urdf) from exc
    if not allow_outside_meshes:
        for geom in geoms:
            _check_meshes(full, geom, Path(urdf), dirs)
    if robot.locked_joints:
        ids = [full.getJointId(name) for name in robot.locked_joints]
        model, geoms = pin.buildReducedModel(full, geoms, ids, pin.neutral(full))
    else:
        model = full
    if model.nv != robot.nv or list(model.names) != list(robot.model.names):
        raise URDFError(f"the file no longer matches robot {robot.name!r} (joints {list(model.names)[1:]})", path=urdf)
    return model, geoms[0], geoms[1]


def _mesh_file(name: str, urdf: Path, dirs: list[str]) -> Path | None:
    """The file a URDF mesh ``filename`` names, found as Pinocchio finds it, or None:
    ``package://PKG/rest`` under each of ``dirs``, ``file://`` and absolute paths as they
    are, a relative path from the URDF's folder (then from each of ``dirs``)."""
    if name.startswith("package://"):
        rest, bases = name[len("package://"):], dirs
    elif name.startswith("file://"):
        rest, bases = name[len("file://"):], []
    else:
        rest, bases = name, [str(urdf.parent), *dirs]
    if os.path.isabs(rest):
        return Path(rest) if os.path.isfile(rest) else None
    return next((Path(b) / rest for b in bases if os.path.isfile(Path(b) / rest)), None)


def _with_meshes_found(urdf: Path, dirs: list[str]) -> tuple[str, list[tuple[str, str]]]:
    """(the URDF's text with each mesh's filename made the absolute path of its file, the
    (link, filename) of every mesh whose file is not found). A missing mesh (a URDF copied
    without its description package) becomes a sphere of :data:`PLACEHOLDER_RADIUS`, so
    that the replay still draws the link instead of failing after the run."""
    from lxml import etree

    try:
        root = etree.parse(str(urdf), etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:  # pragma: no cover - validated when the robot was loaded
        raise URDFError(f"cannot read the geometry: {exc}", path=urdf) from exc
    missing = []
    for link in root.findall("link"):
        for mesh in link.iterfind("./*/geometry/mesh"):
            name = mesh.get("filename") or ""
            found = _mesh_file(name, urdf, dirs)
            if found is not None:
                mesh.set("filename", str(found.resolve()))
                continue
            missing.append((link.get("name"), name))
            mesh.getparent().replace(mesh, etree.Element("sphere", radius=repr(PLACEHOLDER_RADIUS)))
    if not root.get("name"):  # urdfdom needs one; mmac names such a robot after its file (validation.named_urdf_xml)
        root.set("name", urdf.stem)
    return etree.tostring(root, encoding="unicode"), missing


def _own_roots(urdf: Path, dirs: list[str]) -> list[Path]:
    """The folders a robot's meshes may come from: the URDF's own folder, and each
    package its ``package://PKG/...`` meshes name that contains the URDF (a ROS layout,
    ``PKG/urdf/arm.urdf`` with ``package://PKG/meshes/...``; example-robot-data's
    ``package://example-robot-data/robots/...``)."""
    real = Path(os.path.realpath(urdf))
    roots = [real.parent]
    text = urdf.read_text(encoding="utf-8", errors="replace")
    for package in dict.fromkeys(re.findall(r"package://([^/\"'<>\s]+)/", text)):
        for d in dirs:
            root = Path(os.path.realpath(Path(d) / package))
            if real.is_relative_to(root) and root not in roots:
                roots.append(root)
    return roots


def _check_meshes(model: pin.Model, geometry: pin.GeometryModel, urdf: Path, dirs: list[str]) -> None:
    """Refuse a mesh file outside the robot's own tree (:func:`_own_roots`): a replay page
    embeds every mesh verbatim and is made to be shared, so an absolute path, a ``../``
    or a ``package://`` resolved far up the folders must not carry an arbitrary file of
    this machine into it. Raises :class:`URDFError` naming the mesh and the link."""
    roots = None
    for obj in geometry.geometryObjects:
        if not obj.meshPath or not hasattr(obj.geometry, "vertices"):  # a primitive shape, no file
            continue
        real = Path(os.path.realpath(obj.meshPath))
        roots = roots if roots is not None else _own_roots(urdf, dirs)
        if any(real.is_relative_to(root) for root in roots):
            continue
        link = model.frames[obj.parentFrame].name
        named = _mesh_uri(urdf, link, real) or obj.meshPath
        raise URDFError(
            f"mesh {named!r} is {real}, outside the robot's own tree ({', '.join(map(str, roots))}): a replay page "
            "embeds its meshes, so it is not taken in; pass allow_outside_meshes=True (mmac replay "
            "--allow-outside-meshes) to embed it anyway",
            path=urdf,
            link=link,
        )


def _mesh_uri(urdf: Path, link: str, real: Path) -> str | None:
    """The ``filename`` the URDF gives for the mesh of ``link`` that resolved to ``real``."""
    from lxml import etree

    try:
        root = etree.parse(str(urdf), etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    except (OSError, etree.XMLSyntaxError):  # pragma: no cover - Pinocchio read it just before
        return None
    names = [m.get("filename") for el in root.findall("link") if el.get("name") == link for m in el.iter("mesh")]
    return next((n for n in names if n and Path(n).name == real.name), names[0] if names else None)


def _package_dirs(robot: Robot) -> list[str]:
    """Where ``package://`` meshes are looked for: the robot's package dirs, then the
    URDF's ancestor folders (a ROS layout: ``<dir>/<package>/...``), then
    example-robot-data's ``share`` (a URDF of it reloaded by path)."""
    dirs = list(robot.package_dirs)
    dirs += [str(p) for p in Path(robot.urdf_path).resolve().parents]
    try:
        dirs.append(str(example_robot_data_dir().parent))
    except MmacError:  # pragma: no cover - a dependency
        pass
    return list(dict.fromkeys(dirs))


def _subset(geom: pin.GeometryModel, moving: bool) -> pin.GeometryModel:
    """The geometry objects on moving joints (``moving``) or on the fixed base (not)."""
    out = pin.GeometryModel()
    for obj in geom.geometryObjects:
        if (obj.parentJoint > 0) == moving:
            out.addGeometryObject(obj)
    return out


def _stick_figure(model: pin.Model) -> pin.GeometryModel:
    """Spheres at the joints and cylinders along the links, for a URDF without geometry."""
    import coal

    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    reach = max([np.linalg.norm(data.oMi[j].translation) for j in range(model.njoints)] + [0.1])
    r = 0.03 * reach
    out = pin.GeometryModel()
    for j in range(1, model.njoints):
        out.addGeometryObject(pin.GeometryObject(f"joint{j}", j, pin.SE3.Identity(), coal.Sphere(1.5 * r)))
        for c in [c for c in range(j + 1, model.njoints) if model.parents[c] == j]:
            p = model.jointPlacements[c].translation
            length = float(np.linalg.norm(p))
            if length > 1e-9:  # a cylinder (axis z) from joint j to its child
                R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), p / length).toRotationMatrix()
                out.addGeometryObject(pin.GeometryObject(f"link{j}_{c}", j, pin.SE3(R, p / 2), coal.Cylinder(r, length)))
    return out

def _tip(model: pin.Model, geometry: pin.GeometryModel, frame: str | None) -> tuple[int, np.ndarray]:
    """The tool tip whose path the replay draws, as (joint id, point in that joint's frame):
    the frame ``frame`` if given, else the point of the last link farthest from its joint,
    over its frames (a tool frame) and the vertices of its geometry (a gripper's finger
    tips), so that the path follows the tool, not the last joint's origin."""
    if frame is not None:
        if not model.existFrame(frame):
            raise ConfigurationError(f"no frame {frame!r} in the model; frames are {[f.name for f in model.frames]}")
        f = model.frames[model.getFrameId(frame)]
        return int(f.parentJoint), np.array(f.placement.translation)
    last = model.njoints - 1
    candidates = [np.array(f.placement.translation) for f in model.frames if f.parentJoint == last]
    for obj in geometry.geometryObjects:
        if obj.parentJoint == last:
            local = _extreme_points(obj.geometry) * np.asarray(obj.meshScale, float)
            candidates.extend(local @ obj.placement.rotation.T + obj.placement.translation)
    points = np.array(candidates).reshape(-1, 3)
    return last, points[int(np.argmax(np.linalg.norm(points, axis=1)))]


def _extreme_points(shape) -> np.ndarray:
    """Points of a collision shape in its own frame that contain its farthest point from
    any origin: a mesh's vertices, a box's corners, a cylinder's or capsule's rims and
    caps, a sphere's poles (empty for shapes without extent)."""
    if hasattr(shape, "vertices"):
        return np.asarray(shape.vertices(), float).reshape(-1, 3)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    if hasattr(shape, "halfSide"):
        return signs * np.asarray(shape.halfSide, float)
    if hasattr(shape, "halfLength") and hasattr(shape, "radius"):
        ring = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 16, endpoint=False)]) * shape.radius
        caps = [ring + [0, 0, z * shape.halfLength] for z in (-1, 1)]
        extra = [np.array([[0, 0, z * (shape.halfLength + shape.radius)] for z in (-1, 1)])] if "Capsule" in type(shape).__name__ else []
        return np.vstack(caps + extra)
    if hasattr(shape, "radius"):
        return np.vstack([np.eye(3), -np.eye(3)]) * shape.radius
    return np.zeros((0, 3))

# ============================================================================ scene
@dataclass(frozen=True)
class Scene:
    """A replay loaded into a meshcat viewer.

    viewer: the ``meshcat.Visualizer``;  arm, base, ghost: Pinocchio visualizers of the
    moving links (coloured by σ), the fixed base (URDF colours) and the desired-motion
    ghost;  t: (K,) frame times;  q, q_d: (K, nv) actual and desired configurations;
    sigma: (K,) applied model;  colors: (N, 3) model colours;  fps: frames per simulated
    second;  animation: the keyframes of the run (transforms of every moving body, colours
    of the arm at the switches), not yet sent (``viewer.set_animation``);
    switch_times: the sample times where σ changes, as (t, σ) pairs, σ(t_0) first.
    """

    viewer: meshcat.Visualizer
    robot: Robot
    arm: MeshcatVisualizer
    base: MeshcatVisualizer
    ghost: MeshcatVisualizer
    t: np.ndarray
    q: np.ndarray
    q_d: np.ndarray
    sigma: np.ndarray
    colors: np.ndarray
    fps: float
    animation: Animation
    switch_times: tuple
    #: the camera's framing (see :func:`_set_camera`) and the tool tip (joint id, point in its frame)
    framing: dict = field(default_factory=dict)
    tip: tuple = ()
    #: payloads picked up by plant events (:mod:`mmac.replay_payload`)
    payloads: tuple = ()

    def color_of(self, sigma: int) -> tuple[float, float, float]:
        """The colour of model ``sigma`` (NEUTRAL for −1, a fixed controller)."""
        return tuple(NEUTRAL) if sigma < 0 or sigma >= len(self.colors) else tuple(self.colors[sigma])

    def paint(self, sigma: int) -> None:
        """Colour the moving links in the colour of model ``sigma`` (live playback; meshcat's
        "color" property recolours every mesh under a node)."""
        self.viewer[f"{ROOT}/arm"].set_property("color", [*self.color_of(sigma), 1.0])

    def show(self, k: int) -> None:
        """Display frame k (arm at q, ghost at q_d)."""
        self.arm.display(self.robot.configuration(self.q[k]))
        self.ghost.display(self.robot.configuration(self.q_d[k]))
        if self.payloads:
            show_payloads(self.viewer, self.payloads, self.arm.data, float(self.t[k]))


def build_scene(viewer: meshcat.Visualizer | None, result, robot: Robot | None = None, *, fps: float = 30,
                frame: str | None = None, allow_outside_meshes: bool = False) -> Scene:
    """Load the replay of ``result`` into ``viewer`` (None: an offline viewer, no server),
    at frame 0, and prepare its animation.

    ``robot`` defaults to :func:`robot_of` (the result's own); ``frame`` names the
    end-effector frame whose paths are drawn (default: the frame on the last joint
    farthest from it). Meshes outside the robot's own tree (its URDF's folder and its
    packages) are refused unless ``allow_outside_meshes`` (:func:`_check_meshes`).
    """
    result = as_result(result)
    robot = robot_of(result, robot)
    t, q, q_d, sigma, fps = _frames(result, fps)
    J = np.asarray(getattr(result, "J", np.zeros((0, 0))))
    N = max(int(result.info.get("N") or (J.shape[1] if J.ndim == 2 else 0)), int(sigma.max()) + 1)  # checked by _frames
    if viewer is None:
        viewer = meshcat.Visualizer(window=OfflineWindow(title=f"mmac replay: {robot.name}"))
    model, visual, collision = _geometry(robot, allow_outside_meshes)
    moving = next((g for g in (_subset(visual, True), _subset(collision, True)) if g.ngeoms), None)
    moving = moving or _stick_figure(model)  # a URDF without geometry on its links
    ghost = _subset(collision, True)
    tip_joint, tip_point = _tip(model, visual if visual.ngeoms else moving, frame)

    viewer[ROOT].delete()
    viewer["/Background"].set_property("top_color", BACKGROUND[0])
    viewer["/Background"].set_property("bottom_color", BACKGROUND[1])
    viewer["/Axes"].set_property("visible", False)
    # the base keeps its meshes' own materials (Pinocchio's loading); the moving links get one colour
    scene = Scene(viewer, robot, MeshVisualizer(model, None, moving), MeshcatVisualizer(model, None, _subset(visual, False)),
                  MeshVisualizer(model, None, ghost if ghost.ngeoms else moving), t, q, q_d, sigma, model_colors(N),
                  float(fps), Animation(default_framerate=fps), _switches(result, t))
    for viz, name, color in ((scene.base, "base", None), (scene.ghost, "ghost", list(GHOST)),
                             (scene.arm, "arm", [*scene.color_of(sigma[0]), 1.0])):
        viz.initViewer(viewer=viewer)
        viz.loadViewerModel(rootNodeName=f"{ROOT}/{name}", visual_color=color)

    # the end-effector paths, and the camera framing every joint and both paths
    data = model.createData()
    paths, points = {}, [np.zeros(3)]  # the base's origin is in view
    for name, qs in (("actual", q), ("desired", q_d)):
        path = np.empty((len(t), 3))
        for k, qk in enumerate(qs):
            pin.forwardKinematics(model, data, robot.configuration(qk))
            path[k] = data.oMi[tip_joint].act(tip_point)
            points.extend(data.oMi[j].translation.copy() for j in range(model.njoints))
        paths[name] = path
        points.extend(path)
    colors = {"actual": np.array([scene.color_of(s) for s in sigma]), "desired": np.tile(DESIRED_PATH, (len(t), 1))}
    if len(t) > 1:
        for name, path in paths.items():
            geom = mg.PointsGeometry(path.T.astype(np.float32), color=colors[name].T.astype(np.float32))
            viewer[f"{ROOT}/path/{name}"].set_object(mg.Line(geom, mg.LineBasicMaterial(vertexColors=True)))
    scene.framing.update(_set_camera(viewer, np.array(points)))
    object.__setattr__(scene, "tip", (tip_joint, tip_point))

    scene.base.display(robot.configuration(q[0]))
    scene.show(0)
    _keyframes(scene, model)
    shapes = add_payloads(viewer, model, [robot.configuration(qk) for qk in q], t, scene.animation,
                          result.info.get("events"), robot.link_names)
    object.__setattr__(scene, "payloads", tuple(shapes))
    return scene


def _switches(result: SimulationResult, t: np.ndarray) -> tuple:
    """(t, σ) at the start and at every sample where σ changes, within the frames' span."""
    ts, sig = np.asarray(result.t, float), np.asarray(result.sigma, int)
    keep = ts <= t[-1] + 1e-12
    ts, sig = ts[keep], sig[keep]
    out = [(float(ts[0]), int(sig[0]))]
    for k in np.flatnonzero(np.diff(sig)) + 1:
        out.append((float(ts[k]), int(sig[k])))
    return tuple(out)


def _keyframes(scene: Scene, model: pin.Model) -> None:
    """The animation: at frame k the transform of every moving body of the arm and the
    ghost; the arm's colour stepping at each switch time (two keys 1/1000 frame apart)."""
    anim, viewer = scene.animation, scene.viewer
    for viz, qs in ((scene.arm, scene.q), (scene.ghost, scene.q_d)):
        geom, gdata = viz.visual_model, viz.visual_data
        names = [viz.getViewerNodeName(obj, pin.GeometryType.VISUAL) for obj in geom.geometryObjects]
        for k, qk in enumerate(qs):
            pin.forwardKinematics(model, viz.data, scene.robot.configuration(qk))
            pin.updateGeometryPlacements(model, viz.data, geom, gdata)
            for i, name in enumerate(names):
                # rotation and translation only: the mesh scale stays from the first display
                anim.at_frame(viewer[name], k).set_transform(gdata.oMg[i].homogeneous)
    t0, last = scene.t[0], len(scene.t) - 1
    keys = [(0.0, scene.switch_times[0][1])]
    for ts, s in scene.switch_times[1:]:
        f = (ts - t0) * scene.fps
        keys += [(max(f - 1e-3, 0.0), keys[-1][1]), (f, s)]
    keys.append((float(last), keys[-1][1]))  # every clip lasts the whole run
    for obj in scene.arm.visual_model.geometryObjects:
        node = viewer[scene.arm.getViewerNodeName(obj, pin.GeometryType.VISUAL) + "/<object>"]
        for f, s in keys:
            anim.at_frame(node, f).set_property("material.color", "color", list(scene.color_of(s)))


# ============================================================================ camera and floor
GRID = (0.55, 0.55, 0.6)


def _floor_grid(viewer: meshcat.Visualizer, centre: np.ndarray, floor: float, cell: float, cells: int) -> None:
    """A floor grid of ``cell``-sized squares at height ``floor``, 2 ``cells`` wide, under
    the workspace's centre, in place of meshcat's 20 m grid (which would put lines at
    arm height at the horizon and, drawn behind the camera, clip badly)."""
    viewer["/Grid"].set_property("visible", False)
    x0, y0 = np.round(centre[:2] / cell) * cell
    ticks = np.arange(-cells, cells + 1) * cell
    half = cells * cell
    segments = []
    for d in ticks:
        segments += [[x0 + d, y0 - half, floor], [x0 + d, y0 + half, floor], [x0 - half, y0 + d, floor], [x0 + half, y0 + d, floor]]
    geometry = mg.PointsGeometry(np.array(segments, np.float32).T, color=np.tile(GRID, (len(segments), 1)).T.astype(np.float32))
    viewer[f"{ROOT}/floor"].set_object(mg.LineSegments(geometry, mg.LineBasicMaterial(vertexColors=True)))


def _set_camera(viewer: meshcat.Visualizer, points: np.ndarray) -> dict:
    """Frame the arm's workspace (``points``: joint origins and tool-tip paths over the
    run, the base's origin among them) from above the horizon, and lay the floor grid at
    the base, under everything drawn.

    The scene is shifted so that the workspace's centre is the camera's orbit target
    (meshcat orbits the origin). The camera looks across the motion's widest horizontal
    spread, from the front (−y), 30° above the horizon; for a motion in one vertical
    plane it faces that plane (20° above it), for a motion in a horizontal plane (a
    SCARA) it looks down at 55°. Its distance fits the workspace's bounding sphere in
    the vertical field of view. The grid lies at z = 0 (the base), or lower if the arm
    reaches below its base, scaled to cells of about a fifth of the workspace.

    Returns the framing (world coordinates): centre, radius, camera position, floor z,
    grid cell size."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    size = max(float(np.linalg.norm(hi - lo)), 0.05)
    floor = min(0.0, float(lo[2]) - 0.02 * size)
    lo = np.minimum(lo, [lo[0], lo[1], floor])
    centre = (lo + hi) / 2
    # 1.3: the meshes reach beyond the joint origins and the tool path
    radius = max(float(np.linalg.norm(points - centre, axis=1).max()), 0.5 * (hi[2] - floor), 0.05) * 1.3
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    _, sv, Vt = np.linalg.svd(xy, full_matrices=False)
    spread = Vt[0] if sv[0] > 1e-9 else np.array([1.0, 0.0])
    side = np.array([spread[1], -spread[0]])  # horizontal, across the widest spread
    side = side if side @ [0.4, -1.0] >= 0 else -side  # from the front (−y), a little from the right
    elevation = 30.0
    _, s3, V3 = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    if s3[0] > 0 and s3[-1] < 1e-6 * s3[0]:  # a planar motion
        normal = V3[-1]
        if abs(normal[2]) > 0.9:  # a horizontal plane: look down at it
            elevation = 55.0
        elif abs(normal[2]) < 0.3:  # a vertical plane: face it, from a little above
            n = normal[:2] / np.linalg.norm(normal[:2])
            side, elevation = (n if n @ [0.4, -1.0] >= 0 else -n), 20.0
    e = np.radians(elevation)
    direction = np.array([side[0] * np.cos(e), side[1] * np.cos(e), np.sin(e)])
    distance = min(radius / np.sin(np.radians(_FOV / 2)), 0.5 * _FAR)
    w = distance * direction
    shift = np.eye(4)
    shift[:3, 3] = -centre
    viewer[ROOT].set_transform(shift)
    cell = _nice(size / 5)
    _floor_grid(viewer, centre, floor, cell, cells=int(np.ceil(1.3 * radius / cell)))
    # the camera sits in meshcat's y-up "rotated" frame: local (x, y, z) = world (x, z, -y)
    viewer["/Cameras/default/rotated/<object>"].set_property("position", [float(w[0]), float(w[2]), float(-w[1])])
    return {"centre": centre, "radius": radius, "camera": centre + w, "floor": floor, "cell": cell}


def _nice(x: float) -> float:
    """The 1, 2 or 5 × 10^k nearest below ``x``: a grid cell a reader can count in."""
    k = np.floor(np.log10(x))
    return float(max(m for m in (1.0, 2.0, 5.0) if m * 10**k <= x) * 10**k)
