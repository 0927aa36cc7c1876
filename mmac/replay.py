"""Replay of a simulation result in a browser: a static HTML page, or a live viewer.

The scene (:mod:`mmac.replay_scene`) is drawn by Pinocchio's ``MeshcatVisualizer`` from
the URDF's own visual geometry (meshes found through the robot's package dirs, and only
from the robot's own tree; locked joints reduced the same way as :func:`mmac.load_robot`
does):

- the arm at q(t), its moving links coloured by the applied model σ(t): one colour
  per model (tab10; a neutral grey for σ = −1, a fixed controller);
- a translucent ghost at the desired configuration q_d(t) = q(t) − e(t) (drawn with
  the URDF's collision geometry when it has some: lighter than the visual meshes);
- the tool-tip paths, desired (grey) and actual (coloured by σ), at the last link's
  farthest point or a named frame;
- a floor grid at the base, the camera framing the workspace from above the horizon.

:func:`save_html` writes one self-contained page (meshcat's viewer, every command and
each mesh file once embedded, no server, works from ``file://``) that plays the run at
real-time speed, looping; :func:`serve` plays it live on a local server (loopback unless
a host is given), with the same status overlay.

Frames are sampled from ``result.t`` every 1/fps of simulated time (q linearly
interpolated, σ held), and the animation plays at fps frames per second, so playback
takes the simulated duration; the frames are never more than the recorded samples.
"""

from __future__ import annotations

import atexit
import contextlib
import html
import io
import json
import os
import shutil
import signal
import tempfile
import threading
import time
import webbrowser
from pathlib import Path

import meshcat
import numpy as np

from .errors import ConfigurationError, MmacError
from .files import write_text_atomic
from .replay_page import LIVE_OVERLAY, OVERLAY, OfflineWindow, hex_color, model_labels
from .replay_scene import (
    BACKGROUND,
    DESIRED_PATH,
    GHOST,
    MAX_FPS,
    MAX_FRAMES,
    NEUTRAL,
    ROOT,
    TAB10,
    Scene,
    as_result,
    build_scene,
    model_colors,
    robot_of,
)
from .results import SimulationResult
from .robot import Robot

__all__ = ["BACKGROUND", "DESIRED_PATH", "GHOST", "hex_color", "MAX_FPS", "MAX_FRAMES", "NEUTRAL", "ROOT", "TAB10", "Scene",
           "build_scene", "model_colors", "robot_of", "save_html", "serve"]


# ============================================================================ outputs
def save_html(result, path, *, robot: Robot | None = None, fps: float = 30, allow_outside_meshes: bool = False) -> Path:
    """Write the replay of ``result`` (a result or its file) as one self-contained HTML
    page at ``path``: it plays the run at real-time speed when opened, looping, offline
    (meshcat's viewer is embedded; no server, no network). Written atomically.

    Only meshes from the robot's own tree are embedded (the URDF's folder and the
    packages it names that contain it); another mesh file raises :class:`URDFError`
    naming it and its link, unless ``allow_outside_meshes``.

    Returns the path written.
    """
    result = as_result(result)
    scene = build_scene(None, result, robot, fps=fps, allow_outside_meshes=allow_outside_meshes)
    window = scene.viewer.window
    info = _overlay_info(result, scene.robot, scene.colors)
    info.update(t0=float(scene.t[0]), sigma=[[ts - float(scene.t[0]), s] for ts, s in scene.switch_times])
    window.overlay = OVERLAY.format(info=json.dumps(info))
    if len(scene.t) > 1:  # (a run of one sample is a still picture)
        scene.viewer.set_animation(scene.animation, play=True, repetitions=float("inf"))
    page = scene.viewer.static_html()
    return _write_page(Path(path), page)


def _overlay_info(result: SimulationResult, robot: Robot, colors) -> dict:
    """What the overlay of a page shows beside the scene: its title, each model's colour and
    name (the figures' names, :func:`~mmac.replay_page.model_labels`), the paths' colours."""
    return {
        "title": html.escape(f"{robot.name}: {result.info.get('case', '')} {result.info.get('scheme', '')}".strip(" :")),
        "colors": [hex_color(c) for c in colors],
        "labels": model_labels(result.info, len(colors)),
        "desired": hex_color(DESIRED_PATH),
        "neutral": hex_color(NEUTRAL),
    }


def _write_page(path: Path, text: str) -> Path:
    """The page written atomically through :func:`mmac.files.write_text_atomic` (never
    through a symlink nor over a non-regular file), its folder made first."""
    path = path.expanduser()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MmacError(f"{path.parent}: cannot create the folder of the replay page ({exc.strerror or exc})") from exc
    return write_text_atomic(path, text, what="replay page")


def serve(result, *, robot: Robot | None = None, fps: float = 30, loop: bool = False, open_browser: bool = False,
          wait_for_browser: bool = True, host: str = "127.0.0.1", allow_outside_meshes: bool = False) -> str:
    """Play the replay of ``result`` live on a local meshcat server.

    The server listens on ``host``: loopback unless told otherwise (``"0.0.0.0"`` or a
    machine's address opens it to the network, for a browser on another machine). Prints
    the page's URL once, opens it if ``open_browser``, waits until a browser is connected
    if ``wait_for_browser``, then plays the run in real time (wall-clock paced, late
    frames dropped), once or, with ``loop``, until interrupted (Ctrl-C). The page shows
    the status overlay of :func:`save_html` (time, applied model, legend), and says when
    the replay has ended; so does the terminal. The server is shut down on return.
    Returns the URL.
    """
    result = as_result(result)
    robot = robot_of(result, robot)
    if not isinstance(host, str) or not host or any(c.isspace() for c in host) or "/" in host:
        raise ConfigurationError(f"host: expected a host name or address such as '127.0.0.1', got {host!r}")
    main = threading.current_thread() is threading.main_thread()
    if main:  # a SIGTERM, too, ends in the ``finally`` that shuts the server down
        previous = signal.signal(signal.SIGTERM, _terminate)
    folder = tempfile.mkdtemp(prefix="mmac-live-")
    page = Path(folder) / "live.html"
    window = None
    try:
        page.write_text(_live_page(result, robot), encoding="utf-8")
        viewer = _live_viewer(host, page)
        window = viewer.window
        url = window.web_url
        scene = build_scene(viewer, result, robot, fps=fps, allow_outside_meshes=allow_outside_meshes)
        where = " (open to the network)" if host not in ("127.0.0.1", "localhost", "::1") else ""
        print(f"mmac replay: {url}{where}", flush=True)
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
        how = "played the run"
        try:
            while True:
                _play(scene)
                if not loop:
                    break
        except KeyboardInterrupt:
            how = "stopped (Ctrl-C)"
        _status(scene, float(scene.t[-1] - scene.t[0]), int(scene.sigma[-1]), "ended")
        print(f"mmac replay: {how} ({scene.t[-1] - scene.t[0]:.3g} s of simulated time); the server is stopped", flush=True)
        return url
    finally:
        if window is not None:
            _shutdown(window)
        shutil.rmtree(folder, ignore_errors=True)
        if main:
            signal.signal(signal.SIGTERM, previous)


def _live_viewer(host: str, page: Path) -> meshcat.Visualizer:
    """A meshcat Visualizer on a fresh :mod:`mmac.replay_server` listening on ``host``
    and serving ``page`` (meshcat's own server would listen on every interface)."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "mmac.replay_server", "--host", host, "--page", str(page)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parent.parent),
                                                          os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)},
    )
    lines = {}
    while len(lines) < 2:
        line = proc.stdout.readline().decode("utf-8", "replace").strip()
        if not line and proc.poll() is not None:
            err = proc.stderr.read().decode("utf-8", "replace").strip().splitlines()
            proc.stdout.close()
            proc.stderr.close()
            raise MmacError(f"the live replay server could not start on host {host!r}: {err[-1] if err else 'it exited'}")
        if "=" in line and line.split("=", 1)[0] in ("zmq_url", "web_url"):
            key, value = line.split("=", 1)
            lines[key] = value
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its own URL (the page without the overlay)
        viewer = meshcat.Visualizer(zmq_url=lines["zmq_url"])
    viewer.window.server_proc = proc
    viewer.window.web_url = lines["web_url"]
    atexit.register(_kill, proc)  # an interpreter that exits mid-replay leaves no server behind
    return viewer


def _kill(proc) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def _live_page(result: SimulationResult, robot: Robot) -> str:
    """The page of the live replay: meshcat's viewer, connected back to the server, with
    the overlay of :func:`save_html` fed by the status :func:`_status` sends."""
    N = max(int(result.info.get("N") or 0), int(np.max(np.asarray(result.sigma, int), initial=0)) + 1)
    info = _overlay_info(result, robot, model_colors(N))
    window = OfflineWindow(title=f"mmac replay (live): {robot.name}", overlay=LIVE_OVERLAY.format(info=json.dumps(info)))
    return window.get_scene()


def _status(scene: Scene, t: float, sigma: int, state: str) -> None:
    """Tell the live page the replay's time, applied model and state ("playing", "ended")."""
    # meshcat lower-cases property names: the page reads the object's "userdata"
    scene.viewer[f"{ROOT}/status"].set_property("userdata", [t, sigma, state])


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
        _status(scene, float(scene.t[k] - scene.t[0]), int(scene.sigma[k]), "playing")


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
