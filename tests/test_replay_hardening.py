"""The replay page read by a new user, and fed by someone hostile: framing (the arm
inside the view, above a floor grid at its base, seen in headless Chromium), the tool
path at the tool tip, the legend, each mesh once in the page, meshes only from the
robot's own tree, crafted results that must neither crash nor stall it, and the live
server on loopback with its overlay."""

from __future__ import annotations

import re
import shutil
import socket
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from browser import Chromium, find_chromium
from test_replay import PANDA_FINGERS, commands, synthetic

import mmac
from mmac import replay, replay_scene
from mmac.errors import ConfigurationError, MmacError, URDFError
from mmac.robot import example_robot_data_dir

SCARA = Path(__file__).parent / "robots" / "scara_3dof.urdf"


@pytest.fixture(scope="module")
def kinova():
    return mmac.load_robot("kinova")


@pytest.fixture(scope="module")
def scara():
    return mmac.load_robot(SCARA)


# ============================================================================ crafted results
@pytest.mark.parametrize("craft, message", [
    (lambda r: r.info.update(N=10**8), r"info\['N'\] = 100000000 does not match the 3 models"),
    (lambda r: r.sigma.__setitem__(slice(500, None), 10**7), r"sigma\[500\] = 10000000 is not a model index of its N = 3"),
    (lambda r: r.sigma.__setitem__(0, -2), r"sigma\[0\] = -2"),
    (lambda r: r.t.__setitem__(slice(100, None), r.t[100:] - 1.0), r"t must be finite and strictly increasing, got t\[100\]"),
    (lambda r: r.t.__setitem__(7, np.nan), r"t must be finite and strictly increasing, got t\[7\] = nan"),
], ids=["N=1e8", "sigma=1e7", "sigma=-2", "time backwards", "t NaN"])
def test_inconsistent_results_are_refused_at_once(thesis_robot, craft, message):
    result = synthetic(thesis_robot, t_final=1.0, N=3)
    craft(result)  # in place: a file crafted this way loads as such
    start = time.monotonic()
    with pytest.raises(MmacError, match=message):
        replay.build_scene(None, result)
    assert time.monotonic() - start < 5


def test_sigma_must_be_integer_model_indices(thesis_robot):
    for bad in (0.5, "a", np.nan):
        result = synthetic(thesis_robot, t_final=1.0, N=3, sigma=bad)
        with pytest.raises(MmacError, match="sigma must hold integer model indices"):
            replay.build_scene(None, result)


def test_stretched_time_is_bounded_by_the_recorded_samples(thesis_robot, tmp_path):
    """t × 1e7 (a 1 s run claiming 10⁷ s): one frame per sample at most, spread over the
    span, in seconds; before, 3·10⁸ frames were interpolated."""
    result = synthetic(thesis_robot, t_final=0.5, N=3, switch_at=0.25)
    result.t[:] *= 1e7
    start = time.monotonic()
    scene = replay.build_scene(None, result)
    assert len(scene.t) == result.t.size and scene.fps == pytest.approx((result.t.size - 1) / result.t[-1])
    assert replay.save_html(result, tmp_path / "stretched.html").stat().st_size < 3e6
    assert time.monotonic() - start < 20


def test_crafted_result_files_neither_stall_nor_crash_mmac_replay(thesis_robot, tmp_path, capsys):
    """Small files claiming huge sizes: ``mmac replay`` refuses N = 1e8 at once, and
    replays a t × 1e7 run in bounded time."""
    import json

    from mmac.cli import main

    npz, js = synthetic(thesis_robot, t_final=1.0, N=3).save(tmp_path / "n")
    data = json.loads(js.read_text())
    data["info"]["N"] = 10**8
    js.write_text(json.dumps(data))
    start = time.monotonic()
    assert main(["replay", str(npz), "--html", str(tmp_path / "n.html")]) == 2
    assert "info N = 100000000 does not match its per-model signals (N = [3])" in capsys.readouterr().err  # load_result's check
    stretched = synthetic(thesis_robot, t_final=0.5, N=3)
    stretched.t[:] *= 1e7
    npz, _ = stretched.save(tmp_path / "t")
    assert main(["replay", str(npz), "--html", str(tmp_path / "t.html")]) == 0
    assert time.monotonic() - start < 30


def test_frame_rate_and_frame_count_are_capped(thesis_robot):
    result = synthetic(thesis_robot, t_final=1.0)
    with pytest.raises(ConfigurationError, match=r"fps must be a positive number of at most 120, got 1e\+09"):
        replay.build_scene(None, result, fps=1e9)
    long = synthetic(thesis_robot, t_final=1000.0, dt=0.05)
    with pytest.raises(ConfigurationError, match=r"would have 20001 frames, at most 18000: replay it at fps ≤ 18"):
        replay.build_scene(None, long)
    assert len(replay.build_scene(None, long, fps=10).t) == 10001


# ============================================================================ the page: meshes, tip, legend
def test_each_mesh_file_is_sent_once(kinova, tmp_path):
    """The Kinova's arm and ghost share their Collada files, and its fingers one file
    for two links: each file is in the page once (gzipped), the commands refer to it.
    A 3 s page was 18.6 MB, with every mesh twice or four times, in base64."""
    result = synthetic(kinova, t_final=3.0, N=3, switch_at=1.5)
    path = replay.save_html(result, tmp_path / "kinova.html")
    text = path.read_text()
    assert path.stat().st_size < 6e6, f"{path.stat().st_size / 1e6:.1f} MB"
    table = re.search(r"var meshes = \{\n(.*?)\n  \};", text, re.DOTALL).group(1)
    keys = re.findall(r'^"([0-9a-f]{16})": \["dae", "', table, re.MULTILINE)
    refs = []
    for cmd in commands(text):
        for g in cmd.get("object", {}).get("geometries", []) if cmd["type"] == "set_object" else []:
            if g["type"] == "_meshfile_geometry":
                assert isinstance(g["data"], str) and g["data"].startswith("mmac-mesh:")
                refs.append(g["data"][len("mmac-mesh:"):])
    files = {Path(o.meshPath).resolve() for o in replay.build_scene(None, result).arm.visual_model.geometryObjects}
    assert len(keys) == len(set(keys)) == len(set(refs)) == len(files)
    assert len(refs) > 2 * len(keys)  # arm + ghost + shared files: shared, not repeated


def test_tool_path_follows_the_tool_tip_not_the_last_joint(panda):
    """Panda (fingers locked into link 7): the path is traced at the fingertips, 0.22 m
    from joint 7, beyond its farthest frame (the hand, 0.21 m); ``frame=`` picks a frame."""
    result = synthetic(panda, t_final=0.5)
    scene = replay.build_scene(None, result)
    model = scene.arm.model
    joint, point = scene.tip
    frames = [np.linalg.norm(f.placement.translation) for f in model.frames if f.parentJoint == joint]
    assert joint == model.njoints - 1 and np.linalg.norm(point) > max(frames) + 0.005
    vertices = [np.linalg.norm(o.placement.act(v)) for o in scene.arm.visual_model.geometryObjects
                if o.parentJoint == joint for v in np.asarray(o.geometry.vertices())]
    assert np.linalg.norm(point) == pytest.approx(max(vertices))
    data = model.createData()
    pin.forwardKinematics(model, data, panda.configuration(scene.q[-1]))
    expected = data.oMi[joint].act(point)
    named = replay.build_scene(None, result, frame="panda_link8")
    f = model.frames[model.getFrameId("panda_link8")]
    assert named.tip[0] == f.parentJoint and np.allclose(named.tip[1], f.placement.translation)
    assert not np.allclose(expected, data.oMi[joint].act(named.tip[1]))


def test_legend_names_both_tool_paths(thesis_robot, tmp_path):
    text = replay.save_html(synthetic(thesis_robot, t_final=0.5), tmp_path / "legend.html").read_text()
    assert "desired tool path" in text and "actual tool path" in text and "desired (ghost)" in text


def test_saved_page_draws_its_legend_in_chromium(chromium, thesis_robot, tmp_path):
    """The saved page's overlay (the live one's is checked in its own test) draws the
    status line and, below it, each model's name with the applied one marked, and the paths."""
    path = replay.save_html(synthetic(thesis_robot, t_final=1.0, N=3, switch_at=0.5), tmp_path / "legend.html")
    view = chromium.open(path.resolve().as_uri())
    status = "document.getElementById('mmac-status')"
    text = view.wait_for(f"(s => s.includes('applied: model') && s)({status}.textContent)", timeout=60)
    assert all(f"model {k}" in text for k in (1, 2, 3)) and "desired (ghost)" in text and "actual tool path" in text
    assert view.evaluate(f"{status}.querySelectorAll('span.active').length") == 1


# ============================================================================ meshes outside the robot's tree
def _mesh_urdf(folder: Path, filename: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "arm.urdf"
    path.write_text(f"""<?xml version="1.0"?>
<robot name="meshy">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l1">
    <inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><mesh filename="{filename}"/></geometry></visual>
  </link>
</robot>
""")
    return path


@pytest.fixture(scope="module")
def stl():
    return example_robot_data_dir() / "robots" / "double_pendulum_description" / "meshes" / "base_link.stl"


@pytest.mark.parametrize("where", ["absolute", "dotdot", "package far up"])
def test_meshes_outside_the_robots_tree_are_refused(tmp_path, stl, where):
    secret = tmp_path / "outside" / "secret.stl"
    secret.parent.mkdir()
    shutil.copy(stl, secret)
    filename = {"absolute": str(secret), "dotdot": "../outside/secret.stl", "package far up": "package://outside/secret.stl"}[where]
    if where == "dotdot":
        filename = str(tmp_path / "robot" / ".." / "outside" / "secret.stl")
    urdf = _mesh_urdf(tmp_path / "robot", filename)
    robot = mmac.load_robot(urdf)
    result = synthetic(robot, t_final=0.3)
    with pytest.raises(URDFError) as info:
        replay.save_html(result, tmp_path / "page.html")
    msg = str(info.value)
    assert info.value.link == "l1" and f"mesh {filename!r} is {secret}" in msg, msg
    assert "outside the robot's own tree" in msg and "allow_outside_meshes=True" in msg
    assert not (tmp_path / "page.html").exists()
    page = replay.save_html(result, tmp_path / "page.html", allow_outside_meshes=True)  # the user opts in
    assert page.stat().st_size > 0


def test_meshes_of_the_robots_own_tree_are_embedded(tmp_path, stl):
    """Beside the URDF, and in the ROS package that holds it (package://mypkg/...)."""
    own = tmp_path / "robot" / "meshes" / "part.stl"
    own.parent.mkdir(parents=True)
    shutil.copy(stl, own)
    robot = mmac.load_robot(_mesh_urdf(tmp_path / "robot", str(own)))
    assert replay.save_html(synthetic(robot, t_final=0.3), tmp_path / "a.html").stat().st_size > 0
    pkg = tmp_path / "ws" / "mypkg"
    (pkg / "meshes").mkdir(parents=True)
    shutil.copy(stl, pkg / "meshes" / "part.stl")
    robot = mmac.load_robot(_mesh_urdf(pkg / "urdf", "package://mypkg/meshes/part.stl"))
    assert replay.save_html(synthetic(robot, t_final=0.3), tmp_path / "b.html").stat().st_size > 0


def test_a_mesh_that_is_not_found_is_drawn_as_a_placeholder(tmp_path, stl):
    """A URDF copied without its description package: `mmac run`, `compare` and `replay`
    failed after the simulation ("Mesh package://… could not be found"), with the results
    saved but no page and exit 2. The page is written; the missing mesh is a sphere, and a
    warning names the link and the mesh."""
    missing = "package://myarm_description/meshes/link1.stl"
    robot = mmac.load_robot(_mesh_urdf(tmp_path / "robot", missing))
    with pytest.warns(UserWarning, match=r"1 mesh file\(s\) not found .* link 'l1': 'package://myarm_description/meshes/link1.stl'"):
        model, visual, _ = replay_scene._geometry(robot)
    (obj,) = [o for o in visual.geometryObjects if model.frames[o.parentFrame].name == "l1"]
    assert type(obj.geometry).__name__ == "Sphere" and obj.geometry.radius == replay_scene.PLACEHOLDER_RADIUS
    with pytest.warns(UserWarning, match="not found"):
        assert replay.save_html(synthetic(robot, t_final=0.3), tmp_path / "page.html").stat().st_size > 0
    found = tmp_path / "robot" / "meshes" / "l1.stl"  # the same URDF with its mesh in place: the mesh, no warning
    found.parent.mkdir()
    shutil.copy(stl, found)
    robot = mmac.load_robot(_mesh_urdf(tmp_path / "robot", "meshes/l1.stl"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, visual, _ = replay_scene._geometry(robot)
    assert [Path(o.meshPath) for o in visual.geometryObjects] == [found.resolve()]


def test_every_example_robot_with_meshes_passes_the_tree_check():
    for name in ("panda", "ur5", "xarm7", "z1", "kinova", "so100"):
        robot = mmac.load_robot(name, locked_joints=PANDA_FINGERS if name == "panda" else ())
        model, visual, _ = replay_scene._geometry(robot)
        assert visual.ngeoms > 0, name


# ============================================================================ the live server
def _listening(port: int) -> set[str]:
    """The local addresses listening on TCP ``port`` (Linux /proc)."""
    out = set()
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, p = local.split(":")
            if state == "0A" and int(p, 16) == port:
                raw = bytes.fromhex(address)
                if v6:
                    out.add(socket.inet_ntop(socket.AF_INET6, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))))
                else:
                    out.add(socket.inet_ntop(socket.AF_INET, raw[::-1]))
    return out


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads the listening sockets from Linux's /proc")
@pytest.mark.parametrize("host, expected", [(None, {"127.0.0.1"}), ("0.0.0.0", {"0.0.0.0"})], ids=["default", "explicit"])
def test_live_server_listens_on_loopback_unless_told(thesis_robot, monkeypatch, host, expected):
    seen = {}

    def opened(url, new=0):
        port = int(re.match(r"http://[^/]+:(\d+)/mmac/$", url).group(1))
        time.sleep(0.3)
        seen["addresses"] = _listening(port)

    monkeypatch.setattr(replay.webbrowser, "open", opened)
    kwargs = {} if host is None else {"host": host}
    replay.serve(synthetic(thesis_robot, t_final=0.5), fps=10, open_browser=True, wait_for_browser=False, **kwargs)
    assert seen["addresses"] == expected
    with pytest.raises(ConfigurationError, match="host: expected a host name"):
        replay.serve(synthetic(thesis_robot, t_final=0.5), host="bad host", wait_for_browser=False)


# ============================================================================ in Chromium
@pytest.fixture(scope="module")
def chromium():
    if find_chromium() is None:
        pytest.skip("CHROMIUM NOT INSTALLED: the browser tests of the replay did not run (apt-get install chromium)")
    with Chromium(width=800, height=600) as browser:
        yield browser


PARTS = ("arm", "ghost", "base", "path")


def _shot(view, t: float, hide=()) -> np.ndarray:
    js = "; ".join(f"viewer.scene_tree.find(['meshcat', 'mmac', '{p}']).object.visible = {str(p not in hide).lower()}"
                   for p in (*PARTS, "floor"))
    view.evaluate(f"viewer.animator.pause(); viewer.animator.seek({t}); {js}; viewer.set_dirty(); 0")
    view.next_frames(3)
    return view.screenshot().astype(int)


@pytest.mark.parametrize("name", ["thesis_2link", "panda", "kinova", "scara"])
def test_framing_in_chromium_the_arm_is_in_view_and_above_the_grid(chromium, tmp_path, name, thesis_robot, panda,
                                                                    kinova, scara):
    """At the start, middle and end of a run: the arm's pixels (the page against the page
    without the robot) lie inside the view, fill a good part of it, and stand on the
    floor grid (the page without the robot against the page without anything): no arm
    pixel is below the grid's lowest row, and the grid is a floor seen from above (it
    covers a third of the view's height), not a band at arm height."""
    robot = {"thesis_2link": thesis_robot, "panda": panda, "kinova": kinova, "scara": scara}[name]
    result = synthetic(robot, t_final=1.0, N=3, switch_at=0.5)
    scene = replay.build_scene(None, result)
    framing = scene.framing
    lift = framing["camera"] - framing["centre"]
    assert np.degrees(np.arcsin(lift[2] / np.linalg.norm(lift))) >= 19.9  # from above the horizon
    assert framing["floor"] <= 0.0 and framing["camera"][2] > framing["floor"] + 0.2 * framing["radius"]
    path = replay.save_html(result, tmp_path / f"{name}.html")
    view = chromium.open(path.resolve().as_uri())
    view.wait_for("viewer.animator.playing && viewer.animator.actions.length > 0", timeout=60)
    view.evaluate("document.getElementById('mmac-status').style.display = 'none'")
    from PIL import Image

    for t in (0.0, 0.5, 1.0):
        full, bare, empty = _shot(view, t), _shot(view, t, hide=PARTS), _shot(view, t, hide=(*PARTS, "floor"))
        if t == 0.5:
            Image.fromarray(full.astype(np.uint8)).save(tmp_path / f"{name}.png")  # kept for a look (pytest's tmp)
        arm = np.argwhere(np.abs(full - bare).max(-1) > 40)
        grid = np.argwhere(np.abs(bare - empty).max(-1) > 12)
        H, W = full.shape[:2]
        assert len(arm) > 2000, f"{name} t={t}: the arm covers only {len(arm)} pixels"
        (top, left), (bottom, right) = arm.min(axis=0), arm.max(axis=0)
        assert top > 2 and left > 2 and bottom < H - 3 and right < W - 3, f"{name} t={t}: arm at rows {top}-{bottom}, cols {left}-{right}"
        assert bottom - top > 0.25 * H or right - left > 0.25 * W, f"{name} t={t}: the arm is small in the view"
        assert len(grid) > 500 and grid[:, 0].max() - grid[:, 0].min() > H / 3, f"{name} t={t}: the grid is a band"
        assert bottom <= grid[:, 0].max(), f"{name} t={t}: arm pixels below the grid (rows to {bottom}, grid to {grid[:, 0].max()})"
    assert view.console_errors() == []


def test_live_page_shows_the_overlay_and_says_when_the_replay_ends(chromium, thesis_robot, monkeypatch):
    box, url_seen = {}, threading.Event()

    def opened(url, new=0):
        box["url"] = url
        url_seen.set()

    monkeypatch.setattr(replay.webbrowser, "open", opened)
    result = synthetic(thesis_robot, t_final=2.0, N=3, switch_at=1.0)
    server = threading.Thread(target=lambda: box.update(ret=replay.serve(result, fps=10, open_browser=True)), daemon=True)
    server.start()
    assert url_seen.wait(30), "serve never gave its URL"
    view = chromium.open(box["url"])
    status = "document.getElementById('mmac-status').textContent"
    text = view.wait_for(f"(s => s.includes('applied: model') && s)({status})", timeout=30)
    assert "thesis_2link" in text and "desired tool path" in text
    text = view.wait_for(f"(s => s.includes('replay ended') && s)({status})", timeout=30)
    assert "applied: model 3" in text  # the model applied at the end
    server.join(20)
    assert not server.is_alive() and box["ret"] == box["url"]
    text = view.wait_for(f"(s => s.includes('the server has stopped') && s)({status})", timeout=10)
    drawn = (np.abs(view.screenshot().astype(int) - 240).max(-1) > 60).sum()
    assert drawn > 1000  # the arm was streamed and drawn
