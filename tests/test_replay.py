"""Browser replay of a result (mmac.replay): the scene, the static page, live playback,
and the page itself played by a real headless Chromium.

The page is checked from what it embeds (meshcat commands decoded here: one keyframe
per 1/fps of simulated time, placements equal to Pinocchio's forward kinematics of the
run, the arm's colour stepping at the switch), then in Chromium over the DevTools
protocol (tests/browser.py): the arm is drawn (pixels differ from the same page with
the robot hidden), in the colour of the applied model, and the page animates by itself.
"""

from __future__ import annotations

import asyncio
import base64
import json
import re
import socket
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from browser import BrowserError, Chromium, find_chromium

import mmac
import mmac.thesis as th
from mmac import replay
from mmac.errors import ConfigurationError, MmacError
from mmac.results import SimulationResult

PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
FPS = 30
T_FINAL = 1.0  # thesis Case I, multiple models: one switch, model 1 -> model 3 at t = 0.5 s (dwell T_min)


# ============================================================================ fixtures
@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A short thesis run, saved and reloaded (what ``mmac replay RESULT.npz`` sees)."""
    result = th.run("I", "multiple", t_final=T_FINAL)
    npz, _ = result.save(tmp_path_factory.mktemp("replay") / "case_I")
    return npz, mmac.load_result(npz)


@pytest.fixture(scope="module")
def page(run, tmp_path_factory):
    path = replay.save_html(run[1], tmp_path_factory.mktemp("page") / "replay.html")
    return path, path.read_text(encoding="utf-8")


def synthetic(robot, *, t_final=2.0, dt=1e-3, switch_at=1.0, N=2, sigma=None, info=None) -> SimulationResult:
    """A result with the shapes of a real run on ``robot``: q swings, e decays, σ steps
    from model 0 to model N−1 at ``switch_at`` (a replay only reads t, q, e, σ and info)."""
    t = np.arange(round(t_final / dt) + 1) * dt
    K, nv = t.size, robot.nv
    q = 0.5 * np.sin(np.pi * t / t_final)[:, None] * np.linspace(1.0, 0.5, nv)[None, :]
    e = 0.2 * np.exp(-t)[:, None] * np.ones(nv)
    sig = np.where(t >= switch_at, N - 1, 0) if sigma is None else np.broadcast_to(sigma, (K,)).copy()
    robot_info = {"name": robot.name, "urdf": str(robot.urdf_path), "locked_joints": list(robot.locked_joints)}
    z = np.zeros((K, N))
    return SimulationResult(
        t=t, q=q, dq=q, e=e, u=q, sigma=sig,
        signals=dict(J=z, theta=np.zeros((K, N, 1)), theta_D=np.zeros((K, N, 1)), theta_C=np.zeros((K, N, 1)),
                     s_hat=np.zeros((K, N, nv)), s_tilde=np.zeros((K, N, nv)), V=z),
        info={"N": N, "robot": robot_info, "status": "complete"} if info is None else info,
    )


def commands(html: str) -> list[dict]:
    """The meshcat commands a page embeds, decoded, in the order it runs them."""
    block = re.search(r"var commands = \[\n(.*?)\n  \];", html, re.DOTALL).group(1)
    return [umsgpack.unpackb(base64.b64decode(s)) for s in json.loads("[" + block + "]")]


def animation(html: str) -> tuple[dict, dict]:
    """({node path: clip}, options) of the page's set_animation command (its last one)."""
    cmd = commands(html)[-1]
    assert cmd["type"] == "set_animation"
    return {a["path"]: a["clip"] for a in cmd["animations"]}, cmd["options"]


def track(clip: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    (tr,) = [tr for tr in clip["tracks"] if tr["name"] == name]
    return np.array([k["time"] for k in tr["keys"]]), np.array([k["value"] for k in tr["keys"]])


def arm_nodes(clips: dict, who: str = "arm") -> list[str]:
    return sorted(p for p in clips if p.startswith(f"/meshcat/mmac/{who}/visuals/") and not p.endswith("<object>"))


# ============================================================================ robot_of and errors
def test_robot_of_reloads_the_robot_of_a_saved_result(run):
    npz, loaded = run
    robot = replay.robot_of(loaded)
    assert robot.name == "thesis_2link" and robot.nv == 2
    assert robot.urdf_path == mmac.robot.bundled_robot_path("thesis_2link")
    assert robot.joint_names == ["joint1", "joint2"]
    assert replay.robot_of(npz).urdf_path == robot.urdf_path  # a file path works too
    given = mmac.load_robot("thesis_2link")
    assert replay.robot_of(loaded, given) is given


def test_robot_of_keeps_locked_joints_and_finds_moved_installs(panda, tmp_path):
    npz, _ = synthetic(panda).save(tmp_path / "panda")
    robot = replay.robot_of(mmac.load_result(npz))
    assert robot.locked_joints == PANDA_FINGERS and robot.nv == 7
    assert robot.joint_names == panda.joint_names
    # saved in another environment: its example-robot-data (and mmac) lived elsewhere
    moved = synthetic(panda)
    moved.info["robot"]["urdf"] = "/old/venv/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
    assert replay.robot_of(moved).urdf_path == panda.urdf_path
    thesis = synthetic(mmac.load_robot("thesis_2link"))
    thesis.info["robot"]["urdf"] = "/old/checkout/robots/thesis_2link.urdf"
    assert replay.robot_of(thesis).urdf_path == mmac.robot.bundled_robot_path("thesis_2link")


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda info: info.pop("robot"), r"no info\['robot'\].*robot="),
        (lambda info: info["robot"].update(urdf=None), r"in-memory model of 'thesis_2link'.*robot="),
        (lambda info: info["robot"].update(urdf="/no/such/arm.urdf"), r"/no/such/arm\.urdf.*no longer exists"),
    ],
    ids=["no robot info", "in-memory model", "URDF gone"],
)
def test_robot_of_says_what_is_missing(run, change, message):
    result = run[1]
    info = json.loads(json.dumps(result.info))
    change(info)
    broken = SimulationResult(**{**result.__dict__, "info": info})
    with pytest.raises(ConfigurationError, match=message):
        replay.robot_of(broken)
    with pytest.raises(ConfigurationError, match=message):
        replay.save_html(broken, "/tmp/never-written.html")
    assert not Path("/tmp/never-written.html").exists()


def test_nv_mismatch_names_both_shapes(run, panda):
    with pytest.raises(ConfigurationError, match=r"shape \(\d+, 2\).*'panda' has nv = 7"):
        replay.robot_of(run[1], panda)
    with pytest.raises(ConfigurationError, match="must be a mmac Robot"):
        replay.robot_of(run[1], panda.model)


def test_missing_result_file_and_bad_options(run, tmp_path):
    with pytest.raises(MmacError, match=r"nope\.npz: no such result file"):
        replay.save_html(tmp_path / "nope.npz", tmp_path / "out.html")
    for fps in (0, -5, float("nan")):
        with pytest.raises(ConfigurationError, match="fps must be a positive number"):
            replay.save_html(run[1], tmp_path / "out.html", fps=fps)
    with pytest.raises(ConfigurationError, match="no frame 'tcp'"):
        replay.build_scene(None, run[1], frame="tcp")
    assert not (tmp_path / "out.html").exists()


# ============================================================================ the page's content
def test_page_is_self_contained(page):
    _, html = page
    assert not re.search(r"<script[^>]*\bsrc\s*=", html, re.IGNORECASE), "a script is loaded from outside the page"
    assert not re.search(r"<link\b|<iframe\b|@import", html, re.IGNORECASE)
    urls = set(re.findall(r"https?://[^\s\"'<>)]*", html))
    assert urls <= {"http://www.w3.org/1999/xhtml"}, urls  # an XML namespace name, never fetched
    # the viewer is embedded and never connects to a server (its websocket code stays unused)
    assert "new MeshCat.Viewer" in html and "viewer.connect" not in html


def test_animation_has_one_frame_per_tick_and_plays_the_run(run, page):
    result = run[1]
    clips, options = animation(page[1])
    K = int(np.floor(result.t[-1] * FPS + 1e-9)) + 1
    assert K == int(T_FINAL * FPS) + 1
    assert options == {"play": True, "repetitions": float("inf")}  # autoplay, looping
    nodes = arm_nodes(clips) + arm_nodes(clips, "ghost")
    assert len(arm_nodes(clips)) == 2 and len(arm_nodes(clips, "ghost")) == 2  # link1, link2 (the base stays)
    for node in nodes:
        assert clips[node]["fps"] == FPS
        for name in (".position", ".quaternion"):
            times, _ = track(clips[node], name)
            np.testing.assert_array_equal(times, np.arange(K))  # frame k at k/fps s: playback lasts the run
    for clip in clips.values():  # every clip (colours too) spans the whole run
        assert max(max(k["time"] for k in tr["keys"]) for tr in clip["tracks"]) == K - 1


def test_keyframes_are_the_runs_forward_kinematics(run, page):
    """Frame k places link 2 of the arm where Pinocchio puts it at q(k/fps), and the
    ghost's where it is at q_d = q − e: the replay shows this run, sampled in time."""
    result = run[1]
    robot = replay.robot_of(result)
    geom = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL)
    link2 = geom.geometryObjects[geom.getGeometryId("link2_0")]
    clips, _ = animation(page[1])
    data = robot.model.createData()
    for who, q_of in (("arm", result.q), ("ghost", result.q - result.e)):
        times, positions = track(clips[f"/meshcat/mmac/{who}/visuals/link2_0"], ".position")
        _, quats = track(clips[f"/meshcat/mmac/{who}/visuals/link2_0"], ".quaternion")
        for k in (0, 7, len(times) - 1):
            tk = k / FPS
            q = np.array([np.interp(tk, result.t, q_of[:, j]) for j in range(robot.nv)])
            pin.forwardKinematics(robot.model, data, q)
            M = data.oMi[link2.parentJoint] * link2.placement
            np.testing.assert_allclose(positions[k], M.translation, atol=1e-9)
            x, y, z, w = quats[k]
            np.testing.assert_allclose(abs(np.dot([x, y, z, w], pin.Quaternion(M.rotation).coeffs())), 1.0, atol=1e-9)


def test_switch_changes_the_arms_colour_at_the_switch_time(run, page):
    result = run[1]
    (switch,) = result.switches
    assert (switch["t"], switch["from_model"], switch["to_model"]) == (0.5, 0, 2)
    clips, _ = animation(page[1])
    colors = replay.model_colors(3)
    for node in arm_nodes(clips):
        times, values = track(clips[node + "/<object>"], ".material.color")
        before, after = values[times < switch["t"] * FPS], values[times >= switch["t"] * FPS]
        np.testing.assert_allclose(before, np.tile(colors[0], (len(before), 1)))
        np.testing.assert_allclose(after, np.tile(colors[2], (len(after), 1)))
        assert times[times < switch["t"] * FPS].max() > switch["t"] * FPS - 0.01  # a step, not a blend
    # the ghost keeps its colour; the legend names the models in the same colours
    assert not any(p.startswith("/meshcat/mmac/ghost") and p.endswith("<object>") for p in clips)
    assert all(replay.hex_color(c) in page[1] for c in colors)


#: model labels as a config gives them ([[models]] label = ...), one with HTML in it
LABELS = ["0 kg", "1.5 kg", "<b>2 kg</b>"]


@pytest.fixture(scope="module")
def labelled_page(run, tmp_path_factory):
    """The page of the run whose models are labelled :data:`LABELS`."""
    result = mmac.load_result(run[0])
    result.info["models"] = list(LABELS)
    path = replay.save_html(result, tmp_path_factory.mktemp("labelled") / "replay.html")
    return path, path.read_text(encoding="utf-8")


def overlay_info(html: str) -> dict:
    return json.loads(re.search(r"var info = (\{.*?\});\n", html).group(1))


def test_page_names_the_models_as_the_figures_do(run, page, labelled_page):
    """The legend's names are the figures' (plots' panel titles): "model 1 (0 kg)" for a
    labelled model, HTML-escaped; "model 1" without labels."""
    from mmac.labels import model_name

    info = overlay_info(labelled_page[1])
    assert info["labels"] == ["model 1 (0 kg)", "model 2 (1.5 kg)", "model 3 (&lt;b&gt;2 kg&lt;/b&gt;)"]
    result = mmac.load_result(run[0])
    result.info["models"] = list(LABELS)
    assert [model_name(result.info, i) for i in range(3)] == ["model 1 (0 kg)", "model 2 (1.5 kg)", "model 3 (<b>2 kg</b>)"]
    assert mmac.plots.parameter_errors(result).axes[0].get_title().startswith("model 1 (0 kg), applied")
    assert overlay_info(page[1])["labels"] == ["model 1", "model 2", "model 3"]  # the thesis run: no labels
    live = replay._live_page(result, mmac.load_robot("thesis_2link"))
    assert overlay_info(live)["labels"] == info["labels"]


def test_page_size_of_a_20s_thesis_run(thesis_robot, tmp_path):
    """A 20 s run at dt = 1 ms (20 001 samples) gives a page of about 1 MB (meshcat's
    viewer is 0.85 MB of it): frames are sampled at fps, not at dt."""
    path = replay.save_html(synthetic(thesis_robot, t_final=20.0, switch_at=5.0, N=3), tmp_path / "20s.html")
    size = path.stat().st_size
    assert size < 2.5e6, f"{size / 1e6:.2f} MB"
    clips, _ = animation(path.read_text())
    assert len(track(clips[arm_nodes(clips)[0]], ".position")[0]) == 20 * FPS + 1


def test_write_is_atomic_and_replaces(run, tmp_path):
    target = tmp_path / "sub" / "replay.html"
    target.parent.mkdir()
    target.write_text("old")
    plain = tmp_path / "sub" / "plain.txt"
    plain.write_text("x")
    assert replay.save_html(run[1], target) == target
    assert target.read_text().startswith("<!DOCTYPE html>")
    assert sorted(p.name for p in target.parent.iterdir()) == ["plain.txt", "replay.html"]  # no temp file left
    assert target.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777  # not mkstemp's 0600


# ============================================================================ other robots and runs
def test_panda_meshes_locked_joints_and_colours(panda):
    """Panda: Collada meshes through its package dirs, fingers locked; every moving mesh
    is one material the animation recolours; the ghost is its (lighter) collision meshes."""
    scene = replay.build_scene(None, synthetic(panda))
    window = scene.viewer.window
    arm = scene.arm.visual_model.geometryObjects
    assert {Path(g.meshPath).suffix for g in arm} == {".dae"} and len(arm) >= 8
    ghost = {Path(g.meshPath).suffix for g in scene.ghost.visual_model.geometryObjects}
    assert ".stl" in ghost and ".dae" not in ghost
    objects = [umsgpack.unpackb(c) for c in window.commands() if umsgpack.unpackb(c)["type"] == "set_object"]
    meshes = [o for o in objects if o["path"].startswith("/meshcat/mmac/arm/visuals/")]
    assert len(meshes) == len(arm)
    blue = replay.model_colors(1)[0] * 255  # model 1's colour, σ(0) = 0
    for o in meshes:
        (geometry,) = o["object"]["geometries"]
        (material,) = o["object"]["materials"]
        assert geometry["type"] == "_meshfile_geometry" and geometry["format"] == "dae"
        rgb = [(material["color"] >> shift) & 0xFF for shift in (16, 8, 0)]
        np.testing.assert_allclose(rgb, blue, atol=1.0)
    clips = {a["path"] for a in scene.animation.lower()}
    for g in arm:
        assert f"/meshcat/mmac/arm/visuals/{g.name}/<object>" in clips


URDF_NO_GEOMETRY = """<?xml version="1.0"?>
<robot name="bare">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/></joint>
  <link name="l2"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>
"""


def test_urdf_without_geometry_gets_a_stick_figure_and_fixed_controller_is_neutral(tmp_path):
    urdf = tmp_path / "bare.urdf"
    urdf.write_text(URDF_NO_GEOMETRY)
    robot = mmac.load_robot(urdf)
    result = synthetic(robot, sigma=-1, N=0, info={"N": 0, "robot": {"name": "bare", "urdf": str(urdf), "locked_joints": []}})
    scene = replay.build_scene(None, result)
    names = sorted(g.name for g in scene.arm.visual_model.geometryObjects)
    assert names == ["joint1", "joint2", "link1_2"]  # spheres at the joints, a cylinder between them
    clips = {a["path"]: a["clip"] for a in scene.animation.lower()}
    _, values = track(clips["/meshcat/mmac/arm/visuals/joint1/<object>"], ".material.color")
    np.testing.assert_allclose(values, np.tile(replay.NEUTRAL, (len(values), 1)))  # σ = −1: no model applied
    html = replay.save_html(result, tmp_path / "bare.html").read_text()
    assert "fixed controller" in html


def test_failed_run_is_replayed_up_to_its_last_finite_sample(thesis_robot, tmp_path):
    result = synthetic(thesis_robot, t_final=1.0)
    result.q[601:] = np.nan  # a run that diverged at t = 0.601 s
    scene = replay.build_scene(None, result)
    assert scene.t[-1] == pytest.approx(0.6) and len(scene.t) == 19
    assert all(np.isfinite(k["value"]).all() for a in scene.animation.lower() for tr in a["clip"]["tracks"] for k in tr["keys"])
    still = synthetic(thesis_robot, t_final=1.0)
    still.q[1:] = np.nan  # diverged at once: one picture, no animation
    html = replay.save_html(still, tmp_path / "still.html").read_text()
    assert [c["type"] for c in commands(html)].count("set_animation") == 0
    nan = synthetic(thesis_robot, t_final=1.0)
    nan.q[:] = np.nan
    with pytest.raises(ConfigurationError, match="no finite sample"):
        replay.build_scene(None, nan)


# ============================================================================ live playback
def _port_is_closed(url: str) -> bool:
    host, port = re.match(r"http://([\d.]+):(\d+)/", url).groups()
    with socket.socket() as s:
        return s.connect_ex((host, int(port))) != 0


def test_serve_plays_in_wall_clock_time_and_shuts_its_server_down(run, capsys, monkeypatch):
    opened = []
    monkeypatch.setattr(replay.webbrowser, "open", lambda url, new=0: opened.append(url))
    start = time.monotonic()
    url = replay.serve(run[1], fps=10, open_browser=True, wait_for_browser=False)
    elapsed = time.monotonic() - start
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/mmac/", url)  # loopback only
    out = capsys.readouterr().out
    assert opened == [url] and out.count(url) == 1 and f"mmac replay: {url}\n" in out  # the URL once
    assert "mmac replay: played the run (1 s of simulated time); the server is stopped" in out
    assert T_FINAL * 0.95 <= elapsed < T_FINAL + 15  # paced by the wall clock, not as fast as possible
    assert _port_is_closed(url), "the meshcat server is still listening"


def test_serve_streams_the_run_to_a_connected_viewer(run, monkeypatch):
    """A websocket client in place of the browser: it gets the scene, then the arm's
    placements over time and its colour switching from model 1 to model 3; serve waits
    for it, and closes the connection when done."""
    from tornado.websocket import websocket_connect

    url_seen = threading.Event()
    box = {}

    def fake_open(url, new=0):
        box["url"] = url
        url_seen.set()

    monkeypatch.setattr(replay.webbrowser, "open", fake_open)
    server = threading.Thread(target=lambda: box.update(ret=replay.serve(run[1], fps=15, open_browser=True)), daemon=True)
    server.start()
    assert url_seen.wait(30), "serve never gave its URL"

    async def listen():
        ws = await websocket_connect(box["url"].replace("http://", "ws://").replace("/mmac/", "/"))
        messages = []
        while (m := await asyncio.wait_for(ws.read_message(), 20)) is not None:
            messages.append(umsgpack.unpackb(m))
        return messages

    messages = asyncio.run(listen())
    server.join(20)
    assert not server.is_alive() and box["ret"] == box["url"]
    assert _port_is_closed(box["url"])
    node = "/meshcat/mmac/arm/visuals/link2_0"
    assert any(m["type"] == "set_object" and m["path"] == node for m in messages)
    placements = [tuple(m["matrix"]) for m in messages if m["type"] == "set_transform" and m["path"] == node]
    assert len(set(placements)) >= 10  # it moved
    colors = [m["value"][:3] for m in messages if m["type"] == "set_property" and m["property"] == "color"]
    expected = replay.model_colors(3)
    np.testing.assert_allclose(colors, [expected[0], expected[2]])  # painted at the start and at the switch


# ============================================================================ in a real browser
@pytest.fixture(scope="module")
def chromium():
    binary = find_chromium()
    if binary is None:
        reason = ("CHROMIUM NOT INSTALLED: the browser test of the replay page did not run "
                  "(apt-get install chromium; .ci/run installs it)")
        warnings.warn(reason, stacklevel=1)
        print(f"\n*** WARNING: {reason}", file=sys.stderr)
        pytest.skip(reason)
    with Chromium(binary) as browser:
        yield browser


def hue_counts(image: np.ndarray, colors: np.ndarray, tol: float = 12.0) -> list[int]:
    """Number of saturated pixels within ``tol`` degrees of hue of each colour."""
    def hsv(rgb):
        rgb = rgb.astype(float) / 255
        mx, mn = rgb.max(-1), rgb.min(-1)
        d = np.where(mx > mn, mx - mn, 1.0)
        r, g, b = np.moveaxis(rgb, -1, 0)
        h = np.select([mx == r, mx == g], [(g - b) / d % 6, (b - r) / d + 2], (r - g) / d + 4) * 60
        return h, np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0), mx

    h, s, v = hsv(image)
    vivid = (s > 0.45) & (v > 0.25)
    out = []
    for c in colors:
        hc, _, _ = hsv(np.round(np.asarray(c) * 255).reshape(1, 3))
        dh = np.abs((h - hc[0] + 180) % 360 - 180)
        out.append(int((vivid & (dh < tol)).sum()))
    return out


def open_page(chromium, path: Path):
    page = chromium.open(path.resolve().as_uri())
    page.wait_for("viewer.animator.playing && viewer.animator.actions.length > 0")
    page.evaluate("document.getElementById('mmac-status').style.display = 'none'")  # only the 3-D scene is compared
    return page


def test_page_animates_by_itself_in_chromium(chromium, page):
    """Opened, the page plays the run on its own at real-time speed, looping: its clock
    runs at the wall clock's rate, and pictures taken early and late in a loop differ."""
    view = open_page(chromium, page[0])
    now = "viewer.animator.actions.reduce((m, a) => Math.max(m, a.time), 0)"
    rates = []
    while len(rates) < 3:  # the rate over 0.3 s of wall clock, three times (a window where the loop wrapped is dropped)
        t_a, wall_a = view.evaluate(now), time.monotonic()
        time.sleep(0.3)
        t_b, wall_b = view.evaluate(now), time.monotonic()
        if t_b > t_a:
            rates.append((t_b - t_a) / (wall_b - wall_a))
    rate = float(np.median(rates))  # one slow window (a busy machine stalls the renderer) does not decide
    assert 0.6 < rate < 1.4, f"plays at {rate:.2f}x real time (windows: {', '.join(f'{r:.2f}' for r in rates)})"
    shots = []
    for lo, hi in ((0.05, 0.3), (0.6, 0.9)):  # early, then late in the same loop
        view.wait_for(f"(t => t > {lo} && t < {hi})({now})", timeout=10, every=0.01)
        shots.append(view.screenshot().astype(int))
    changed = (np.abs(shots[0] - shots[1]).max(-1) > 30).sum()
    assert changed > 1000, f"only {changed} pixels changed"
    assert view.console_errors() == []


def test_page_draws_the_arm_in_the_applied_models_colour(chromium, page):
    """Seeked to t = 0.25 s (model 1 applied) and t = 0.9 s (model 3): the arm covers
    thousands of pixels (against the page with the robot hidden) in model 1's colour,
    then in model 3's; the ghost and the paths are drawn too."""
    view = open_page(chromium, page[0])

    def at(t: float, *, robot: bool = True) -> np.ndarray:
        view.evaluate(f"viewer.animator.pause(); viewer.animator.seek({t}); "
                      f"viewer.scene_tree.find(['meshcat', 'mmac']).object.visible = {str(robot).lower()}; "
                      "viewer.set_dirty(); 0")
        view.next_frames(3)
        return view.screenshot().astype(int)

    early, late, empty = at(0.25), at(0.9), at(0.9, robot=False)
    for shot in (early, late):
        drawn = (np.abs(shot - empty).max(-1) > 40).sum()
        assert drawn > 3000, f"the robot covers only {drawn} pixels"
    colors = replay.model_colors(3)
    (b1, _, g1), (b2, _, g2) = hue_counts(early, colors), hue_counts(late, colors)
    assert b1 > 2000 and g1 < b1 / 5, (b1, g1)  # model 1's colour (the path's other half is thin)
    assert g2 > 2000 and b2 < g2 / 5, (b2, g2)  # model 3's colour after the switch at 0.5 s
    assert (np.abs(early - late).max(-1) > 40).sum() > 1000  # the arm moved
    assert view.console_errors() == []


def test_page_legend_shows_the_model_labels_in_chromium(chromium, labelled_page):
    """Drawn, the status line and legend read the config's labels, as text (not markup)."""
    view = open_page(chromium, labelled_page[0])
    view.evaluate("viewer.animator.pause(); viewer.animator.seek(0.25); 0")
    text = view.wait_for("(s => s.indexOf('applied') >= 0 && s)(document.getElementById('mmac-status').textContent)")
    assert "applied: model 1 (0 kg)" in text
    assert "model 2 (1.5 kg)" in text and "model 3 (<b>2 kg</b>)" in text
    assert view.evaluate("document.querySelectorAll('#mmac-status span.active')[0].textContent") == "model 1 (0 kg)"
    assert view.console_errors() == []


def test_browser_helper_reports_page_errors(chromium, tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text("<script>console.error('boom'); undefined_function();</script>")
    view = chromium.open(bad.as_uri())
    errors = view.console_errors()
    assert any("boom" in e for e in errors) and any("undefined_function" in e for e in errors)
    with pytest.raises(BrowserError, match="raised"):
        view.evaluate("undefined_function()")
