"""Replay of a simulation result in a browser: a static HTML page, or a live viewer.

The scene is drawn by Pinocchio's ``MeshcatVisualizer`` from the URDF's own visual
geometry (meshes found through the robot's package dirs; locked joints reduced the
same way as :func:`mmac.load_robot` does):

- the arm at q(t), its moving links coloured by the applied model σ(t): one colour
  per model (tab10; a neutral grey for σ = −1, a fixed controller);
- a translucent ghost at the desired configuration q_d(t) = q(t) − e(t) (drawn with
  the URDF's collision geometry when it has some: lighter than the visual meshes);
- the end-effector paths, desired (grey) and actual (coloured by σ).

:func:`save_html` writes one self-contained page (meshcat's viewer and every command
embedded, no server, works from ``file://``) that plays the run at real-time speed,
looping; :func:`serve` plays it live on a local meshcat server.

Frames are sampled from ``result.t`` every 1/fps of simulated time (q linearly
interpolated, σ held), and the animation plays at fps frames per second, so playback
takes the simulated duration.
"""

from __future__ import annotations

import base64
import html
import json
import os
import signal
import tempfile
import threading
import time
import webbrowser
from dataclasses import dataclass
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation
from meshcat.servers.tree import SceneTree, find_node, walk
from pinocchio.visualize import MeshcatVisualizer

from .errors import ConfigurationError, MmacError, URDFError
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
def _as_result(result) -> SimulationResult:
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
    result = _as_result(result)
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


def _frames(result: SimulationResult, fps: float):
    """Frame times t_k = t_0 + k/fps up to the last finite sample, with q, q_d (linearly
    interpolated) and σ (held) there: (t (K,), q (K, nv), q_d (K, nv), sigma (K,))."""
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        fps = float("nan")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigurationError(f"fps must be a positive number, got {fps}")
    t, q, e = np.asarray(result.t, float), np.asarray(result.q, float), np.asarray(result.e, float)
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size or e.shape != q.shape or result.sigma.shape != t.shape:
        raise ConfigurationError(f"result arrays t {t.shape}, q {q.shape}, e {e.shape}, sigma {result.sigma.shape} do not match")
    finite = np.isfinite(t) & np.isfinite(q).all(axis=1) & np.isfinite(e).all(axis=1)
    n = int(np.argmin(finite)) if not finite.all() else t.size  # the finite prefix (a failed run's partial result)
    if n == 0:
        raise ConfigurationError("the result has no finite sample to replay")
    t, q, q_d, sigma = t[:n], q[:n], q[:n] - e[:n], np.asarray(result.sigma[:n], int)
    K = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    tf = t[0] + np.arange(K) / fps

    def interp(x):
        return np.column_stack([np.interp(tf, t, x[:, j]) for j in range(x.shape[1])])

    held = sigma[np.searchsorted(t, tf + 1e-12, side="right") - 1]
    return tf, interp(q), interp(q_d), held


# ============================================================================ geometry
def _geometry(robot: Robot) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """(model, visual, collision) of the robot's URDF, reduced by its locked joints."""
    if robot.urdf_path is None:
        raise ConfigurationError(f"robot {robot.name!r} was built in memory: it has no URDF geometry to draw")
    urdf = str(robot.urdf_path)
    dirs = _package_dirs(robot)
    try:
        full = pin.buildModelFromUrdf(urdf)
        geoms = [pin.buildGeomFromUrdf(full, urdf, kind, package_dirs=dirs)
                 for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION)]
    except (ValueError, RuntimeError, OSError) as exc:  # e.g. a mesh file that cannot be found
        raise URDFError(f"cannot load the geometry (package dirs {dirs}): {exc}", path=urdf) from exc
    if robot.locked_joints:
        ids = [full.getJointId(name) for name in robot.locked_joints]
        model, geoms = pin.buildReducedModel(full, geoms, ids, pin.neutral(full))
    else:
        model = full
    if model.nv != robot.nv or list(model.names) != list(robot.model.names):
        raise URDFError(f"the file no longer matches robot {robot.name!r} (joints {list(model.names)[1:]})", path=urdf)
    return model, geoms[0], geoms[1]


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


class _MeshFile(mg.MeshGeometry):
    """A mesh file's contents as a meshcat geometry, under its current type name
    (``mg.MeshGeometry`` sends the deprecated "_meshfile", which the viewer warns about)."""

    def lower(self, object_data):
        return {**super().lower(object_data), "type": "_meshfile_geometry"}


class _Visualizer(MeshcatVisualizer):
    """Pinocchio's MeshcatVisualizer, with Collada meshes sent as plain geometry so that
    each body is one mesh with one material whose colour the replay can set (meshcat's
    viewer keeps the .dae file's own materials otherwise)."""

    def loadMeshFromFile(self, geometry_object):
        if Path(geometry_object.meshPath).suffix.lower() == ".dae":
            return _MeshFile(Path(geometry_object.meshPath).read_text(encoding="utf-8", errors="replace"), "dae")
        obj = super().loadMeshFromFile(geometry_object)
        return _MeshFile(obj.contents, obj.mesh_format) if isinstance(obj, mg.MeshGeometry) else obj


def _tip_frame(model: pin.Model, frame: str | None) -> int:
    """The end-effector frame: ``frame``, else the frame on the last joint farthest from it."""
    if frame is not None:
        if not model.existFrame(frame):
            raise ConfigurationError(f"no frame {frame!r} in the model; frames are {[f.name for f in model.frames]}")
        return model.getFrameId(frame)
    last = model.njoints - 1
    ids = [i for i, f in enumerate(model.frames) if f.parentJoint == last]
    return max(ids, key=lambda i: (np.linalg.norm(model.frames[i].placement.translation), i))


# ============================================================================ offline window
class _OfflineWindow:
    """A meshcat window without a server: it keeps the scene tree the way meshcat's server
    does and writes it as one static HTML page (``get_scene``, called by
    ``meshcat.Visualizer.static_html``). Its commands run in order, synchronously, the
    animation last, so animation tracks bind to the objects already loaded."""

    web_url = None

    def __init__(self, *, title: str = "mmac replay", overlay: str = ""):
        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.title = title
        self.overlay = overlay

    def send(self, command) -> None:
        data = command.lower()
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        if kind == "set_animation":
            self.animation = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:  # capture_image and the like need a browser
            raise MmacError(f"a static scene cannot run the meshcat command {kind!r}")

    def commands(self) -> list[bytes]:
        out = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out

    def get_scene(self) -> str:
        js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
        commands = ",\n".join(json.dumps(base64.b64encode(c).decode("ascii")) for c in self.commands())
        return _PAGE.format(title=html.escape(self.title), meshcat_js=js, commands=commands, overlay=self.overlay)


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#mmac-status {{ position: absolute; left: 8px; top: 8px; padding: 4px 8px; font: 13px sans-serif;
  background: rgba(255, 255, 255, 0.8); border-radius: 4px; pointer-events: none; }}
#mmac-status .swatch {{ display: inline-block; width: 10px; height: 10px; margin: 0 3px 0 8px; }}
#mmac-status .active {{ font-weight: bold; text-decoration: underline; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="mmac-status"></div>
<script>
{meshcat_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  function bytes(b64) {{
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }}
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) viewer.handle_command_bytearray(bytes(commands[i]));
}})();
{overlay}
</script>
</body>
</html>
"""

_OVERLAY = """(function () {{
  var info = {info};
  var el = document.getElementById("mmac-status");
  function label(s) {{ return s < 0 ? "fixed controller" : "model " + (s + 1); }}
  function draw() {{
    var t = viewer.animator.actions.reduce(function (m, a) {{ return Math.max(m, a.time); }}, 0);
    var s = info.sigma[0][1];
    for (var i = 0; i < info.sigma.length; i++) if (info.sigma[i][0] <= t + 1e-9) s = info.sigma[i][1];
    var h = info.title + " &nbsp; t = " + (info.t0 + t).toFixed(2) + " s &nbsp; applied: <b>" + label(s) + "</b><br>";
    for (var k = 0; k < info.colors.length; k++)
      h += '<span class="swatch" style="background:' + info.colors[k] + '"></span><span'
        + (k === s ? ' class="active"' : "") + ">" + label(k) + "</span>";
    h += '<span class="swatch" style="background:rgba(140,140,153,0.5)"></span>desired (ghost)';
    el.innerHTML = h;
    requestAnimationFrame(draw);
  }}
  draw();
}})();"""


# ============================================================================ scene
def _hex(rgb) -> str:
    return "#" + "".join(f"{round(255 * float(c)):02x}" for c in rgb[:3])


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


def build_scene(viewer: meshcat.Visualizer | None, result, robot: Robot | None = None, *, fps: float = 30,
                frame: str | None = None) -> Scene:
    """Load the replay of ``result`` into ``viewer`` (None: an offline viewer, no server),
    at frame 0, and prepare its animation.

    ``robot`` defaults to :func:`robot_of` (the result's own); ``frame`` names the
    end-effector frame whose paths are drawn (default: the frame on the last joint
    farthest from it).
    """
    result = _as_result(result)
    robot = robot_of(result, robot)
    t, q, q_d, sigma = _frames(result, fps)
    N = result.n_models
    N = max(int(result.info.get("N") or N), int(sigma.max()) + 1)
    if viewer is None:
        viewer = meshcat.Visualizer(window=_OfflineWindow(title=f"mmac replay: {robot.name}"))
    model, visual, collision = _geometry(robot)
    moving = next((g for g in (_subset(visual, True), _subset(collision, True)) if g.ngeoms), None)
    moving = moving or _stick_figure(model)  # a URDF without geometry on its links
    ghost = _subset(collision, True)
    tip = _tip_frame(model, frame)

    viewer[ROOT].delete()
    viewer["/Background"].set_property("top_color", BACKGROUND[0])
    viewer["/Background"].set_property("bottom_color", BACKGROUND[1])
    viewer["/Axes"].set_property("visible", False)
    # the base keeps its meshes' own materials (Pinocchio's loading); the moving links get one colour
    scene = Scene(viewer, robot, _Visualizer(model, None, moving), MeshcatVisualizer(model, None, _subset(visual, False)),
                  _Visualizer(model, None, ghost if ghost.ngeoms else moving), t, q, q_d, sigma, model_colors(N),
                  float(fps), Animation(default_framerate=fps), _switches(result, t))
    for viz, name, color in ((scene.base, "base", None), (scene.ghost, "ghost", list(GHOST)),
                             (scene.arm, "arm", [*scene.color_of(sigma[0]), 1.0])):
        viz.initViewer(viewer=viewer)
        viz.loadViewerModel(rootNodeName=f"{ROOT}/{name}", visual_color=color)

    # the end-effector paths, and the camera framing every joint and both paths
    data = model.createData()
    paths, points = {}, []
    for name, qs in (("actual", q), ("desired", q_d)):
        path = np.empty((len(t), 3))
        for k, qk in enumerate(qs):
            pin.framesForwardKinematics(model, data, robot.configuration(qk))
            path[k] = data.oMf[tip].translation
            points.extend(data.oMi[j].translation.copy() for j in range(model.njoints))
        paths[name] = path
        points.extend(path)
    colors = {"actual": np.array([scene.color_of(s) for s in sigma]), "desired": np.tile(DESIRED_PATH, (len(t), 1))}
    if len(t) > 1:
        for name, path in paths.items():
            geom = mg.PointsGeometry(path.T.astype(np.float32), color=colors[name].T.astype(np.float32))
            viewer[f"{ROOT}/path/{name}"].set_object(mg.Line(geom, mg.LineBasicMaterial(vertexColors=True)))
    _set_camera(viewer, np.array(points))

    scene.base.display(robot.configuration(q[0]))
    scene.show(0)
    _keyframes(scene, model)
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


def _set_camera(viewer: meshcat.Visualizer, points: np.ndarray) -> None:
    """Frame every point: centre the scene (it is shifted so that its centre is the
    camera's orbit target, the origin) and look along the normal of the motion's plane
    for a planar motion, else from the front-right, above."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(points - centre, axis=1).max()), 0.05) * 1.1
    ref = np.array([0.5, -1.0, 0.35]) / np.linalg.norm([0.5, -1.0, 0.35])
    _, s, Vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    direction = ref
    if s[0] > 0 and s[-1] < 1e-6 * s[0]:  # a planar motion: face its plane
        n = Vt[-1] * np.sign(Vt[-1] @ ref or 1.0)
        direction = n + 0.25 * ref
        if abs(n[2]) > 0.9:  # a horizontal plane: look down at it, tilted
            direction = n + np.array([0.0, -0.5, 0.0])
        direction /= np.linalg.norm(direction)
    distance = min(radius / np.sin(np.radians(_FOV / 2)), 0.5 * _FAR)
    w = distance * direction
    shift = np.eye(4)
    shift[:3, 3] = -centre
    for node in (ROOT, "/Grid"):
        viewer[node].set_transform(shift)
    # the camera sits in meshcat's y-up "rotated" frame: local (x, y, z) = world (x, z, -y)
    viewer["/Cameras/default/rotated/<object>"].set_property("position", [float(w[0]), float(w[2]), float(-w[1])])


# ============================================================================ outputs
def save_html(result, path, *, robot: Robot | None = None, fps: float = 30) -> Path:
    """Write the replay of ``result`` (a result or its file) as one self-contained HTML
    page at ``path``: it plays the run at real-time speed when opened, looping, offline
    (meshcat's viewer is embedded; no server, no network). Written atomically.

    Returns the path written.
    """
    result = _as_result(result)
    scene = build_scene(None, result, robot, fps=fps)
    window = scene.viewer.window
    info = {
        "title": html.escape(f"{scene.robot.name}: {result.info.get('case', '')} {result.info.get('scheme', '')}".strip(" :")),
        "t0": float(scene.t[0]),
        "sigma": [[ts - float(scene.t[0]), s] for ts, s in scene.switch_times],
        "colors": [_hex(c) for c in scene.colors],
    }
    window.overlay = _OVERLAY.format(info=json.dumps(info))
    if len(scene.t) > 1:  # (a run of one sample is a still picture)
        scene.viewer.set_animation(scene.animation, play=True, repetitions=float("inf"))
    page = scene.viewer.static_html()
    return _write_atomic(Path(path), page)


def _write_atomic(path: Path, text: str) -> Path:
    path = path.expanduser()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise MmacError(f"{path}: cannot write the replay ({exc.strerror or exc})") from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise MmacError(f"{path}: cannot write the replay ({exc.strerror or exc})") from exc
        raise
    return path


def serve(result, *, robot: Robot | None = None, fps: float = 30, loop: bool = False, open_browser: bool = False,
          wait_for_browser: bool = True) -> str:
    """Play the replay of ``result`` live on a local meshcat server (loopback only).

    Prints the viewer's URL, opens it if ``open_browser``, waits until a browser is
    connected if ``wait_for_browser``, then plays the run in real time (wall-clock paced,
    late frames dropped), once or, with ``loop``, until interrupted (Ctrl-C). The server
    is shut down on return. Returns the URL.
    """
    result = _as_result(result)
    robot = robot_of(result, robot)
    main = threading.current_thread() is threading.main_thread()
    if main:  # a SIGTERM, too, ends in the ``finally`` that shuts the server down
        previous = signal.signal(signal.SIGTERM, _terminate)
    viewer = meshcat.Visualizer()
    window = viewer.window
    try:
        url = viewer.url()
        scene = build_scene(viewer, result, robot, fps=fps)
        print(f"mmac replay: {url}", flush=True)
        if open_browser:
            webbrowser.open(url, new=2)
        if wait_for_browser:
            print("mmac replay: waiting for a browser to connect (Ctrl-C to stop) ...", flush=True)
            viewer.wait()
            # meshcat's server answers "wait" outside its socket's event handler and then
            # misses the next request (it hangs); a fresh socket gets through, as meshcat
            # itself reconnects after asking for the URL
            window.zmq_socket.close(linger=0)
            window.connect_zmq()
        try:
            while True:
                _play(scene)
                if not loop:
                    break
        except KeyboardInterrupt:
            pass
        return url
    finally:
        _shutdown(window)
        if main:
            signal.signal(signal.SIGTERM, previous)


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


def _play(scene: Scene) -> None:
    shown = None
    start = time.monotonic()
    last = len(scene.t) - 1
    for k in range(last + 1):
        due = start + (scene.t[k] - scene.t[0])
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
        elif k < last and now > due + 1.0 / scene.fps:  # behind: drop the frame
            continue
        if scene.sigma[k] != shown:
            scene.paint(int(scene.sigma[k]))
            shown = scene.sigma[k]
        scene.show(k)


def _shutdown(window) -> None:
    """Stop meshcat's server process and close the socket to it."""
    proc = getattr(window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
    if proc is not None:
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
    sock = getattr(window, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)
