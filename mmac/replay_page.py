"""The replay's web page: meshcat's viewer embedded in one self-contained HTML file.

:class:`OfflineWindow` stands in for meshcat's server: it keeps the scene tree the way
the server does, each mesh file once, and writes the page (:data:`PAGE`) that replays
the commands, with the status overlay (:data:`OVERLAY` for a saved page,
:data:`LIVE_OVERLAY` for the live one, which connects back to its server).
:class:`MeshVisualizer` is Pinocchio's MeshcatVisualizer loading meshes so that the
replay can colour them.
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import html
import json
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk
from pinocchio.visualize import MeshcatVisualizer

from .errors import MmacError


def hex_color(rgb) -> str:
    return "#" + "".join(f"{round(255 * float(c)):02x}" for c in rgb[:3])


def model_labels(info, N: int) -> list[str]:
    """The names the page's legend and status line give models 1..N, HTML-escaped: the
    figures' (:func:`mmac.labels.model_name`), "model 1 (0 kg)" for a labelled model."""
    from .labels import model_name

    return [html.escape(model_name(info, k)) for k in range(N)]


class MeshFile(mg.MeshGeometry):
    """A mesh file's contents as a meshcat geometry, under its current type name
    (``mg.MeshGeometry`` sends the deprecated "_meshfile", which the viewer warns about)."""

    def lower(self, object_data):
        return {**super().lower(object_data), "type": "_meshfile_geometry"}


class MeshVisualizer(MeshcatVisualizer):
    """Pinocchio's MeshcatVisualizer, with Collada meshes sent as plain geometry so that
    each body is one mesh with one material whose colour the replay can set (meshcat's
    viewer keeps the .dae file's own materials otherwise)."""

    def loadMeshFromFile(self, geometry_object):
        if Path(geometry_object.meshPath).suffix.lower() == ".dae":
            return MeshFile(Path(geometry_object.meshPath).read_text(encoding="utf-8", errors="replace"), "dae")
        obj = super().loadMeshFromFile(geometry_object)
        return MeshFile(obj.contents, obj.mesh_format) if isinstance(obj, mg.MeshGeometry) else obj


class OfflineWindow:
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
        self.meshes: dict[str, tuple[str, bytes]] = {}  # id -> (format, file contents), each mesh file once

    def _share_meshes(self, data: dict) -> None:
        """Replace the contents of every mesh file in a set_object command by a reference
        into :attr:`meshes`: the arm, the ghost and links that use the same file then
        carry it once in the page (the page puts the contents back before the viewer
        parses the command)."""
        for geometry in data.get("object", {}).get("geometries", []):
            if geometry.get("type") != "_meshfile_geometry" or not isinstance(geometry.get("data"), (str, bytes)):
                continue
            raw = geometry["data"].encode("utf-8") if isinstance(geometry["data"], str) else geometry["data"]
            key = hashlib.sha256(raw).hexdigest()[:16]
            self.meshes.setdefault(key, (str(geometry.get("format", "")), raw))
            geometry["data"] = "mmac-mesh:" + key

    def send(self, command) -> None:
        data = command.lower()
        kind = data["type"]
        if kind == "set_object":
            self._share_meshes(data)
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
        meshes = ",\n".join(
            f"{json.dumps(key)}: [{json.dumps(fmt)}, {json.dumps(base64.b64encode(gzip.compress(raw, 6, mtime=0)).decode('ascii'))}]"
            for key, (fmt, raw) in self.meshes.items()
        )
        return PAGE.format(title=html.escape(self.title), meshcat_js=js, commands=commands, meshes=meshes, overlay=self.overlay)


PAGE = """<!DOCTYPE html>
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
#mmac-status .line {{ display: inline-block; width: 16px; height: 2px; margin: 0 3px 3px 8px; }}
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
  // every mesh file once, gzipped: [format, base64]; set_object commands refer to them as "mmac-mesh:<id>"
  var meshes = {{
{meshes}
  }};
  var commands = [
{commands}
  ];
  function inflate(b64) {{
    var stream = new Blob([bytes(b64)]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Response(stream).arrayBuffer().then(function (buffer) {{ return new Uint8Array(buffer); }});
  }}
  var files = {{}};
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {{
    var geometries = (cmd.type === "set_object" && cmd.object && cmd.object.geometries) || [];
    for (var i = 0; i < geometries.length; i++) {{
      var g = geometries[i];
      if (typeof g.data === "string" && g.data.indexOf("mmac-mesh:") === 0) g.data = files[g.data.slice(10)];
    }}
    handle(cmd);
  }};
  if (Object.keys(meshes).length && typeof DecompressionStream === "undefined") {{
    document.getElementById("mmac-status").textContent = "This browser cannot unpack the page's meshes "
      + "(it needs DecompressionStream: Chrome 80, Firefox 113, Safari 16.4 or later).";
    return;
  }}
  Promise.all(Object.keys(meshes).map(function (key) {{
    return inflate(meshes[key][1]).then(function (raw) {{
      // text formats (dae, obj) go to their loaders as strings, stl as bytes
      files[key] = meshes[key][0] === "stl" ? raw : new TextDecoder("utf-8").decode(raw);
    }});
  }})).then(function () {{
    for (var i = 0; i < commands.length; i++) viewer.handle_command_bytearray(bytes(commands[i]));
    window.mmacLoaded = true;
  }});
}})();
{overlay}
</script>
</body>
</html>
"""

#: The legend both overlays draw under their status line: each model's colour and name
#: (the applied one bold), the desired ghost and the two tool paths. ``info`` holds the
#: colours and the names (:func:`model_labels`).
LEGEND = """  function label(s) { return s < 0 ? "fixed controller" : (info.labels || [])[s] || "model " + (s + 1); }
  function legend(s) {
    var h = "";
    for (var k = 0; k < info.colors.length; k++)
      h += '<span class="swatch" style="background:' + info.colors[k] + '"></span><span'
        + (k === s ? ' class="active"' : "") + ">" + label(k) + "</span>";
    return h + '<span class="swatch" style="background:rgba(140,140,153,0.5)"></span>desired (ghost)'
      + '<span class="line" style="background:' + info.desired + '"></span>desired tool path'
      + '<span class="line" style="background:' + (s < 0 ? info.neutral : info.colors[s]) + '"></span>actual tool path';
  }
"""

OVERLAY = """(function () {{
  var info = {info};
  var el = document.getElementById("mmac-status");
{legend}  function draw() {{
    var t = viewer.animator.actions.reduce(function (m, a) {{ return Math.max(m, a.time); }}, 0);
    var s = info.sigma[0][1];
    for (var i = 0; i < info.sigma.length; i++) if (info.sigma[i][0] <= t + 1e-9) s = info.sigma[i][1];
    var h = info.title + " &nbsp; t = " + (info.t0 + t).toFixed(2) + " s &nbsp; applied: <b>" + label(s) + "</b><br>";
    el.innerHTML = h + legend(s);
    requestAnimationFrame(draw);
  }}
  draw();
}})();""".replace("{legend}", LEGEND.replace("{", "{{").replace("}", "}}"))


LIVE_OVERLAY = """(function () {{
  var info = {info};
  var el = document.getElementById("mmac-status");
  var closed = false;
{legend}  try {{ viewer.connect(); viewer.connection.addEventListener("close", function () {{ closed = true; }}); }}
  catch (e) {{ closed = true; }}
  function draw() {{
    var node = viewer.scene_tree.find(["meshcat", "mmac", "status"]);
    var data = node && node.object && node.object.userdata;
    var st = Array.isArray(data) && data.length === 3 ? {{t: data[0], sigma: data[1], state: data[2]}} : null;
    var h = info.title + " &nbsp; ";
    if (!st) h += closed ? "<b>not connected</b> (the server has stopped)" : "waiting for the replay ...";
    else {{
      h += "t = " + st.t.toFixed(2) + " s &nbsp; applied: <b>" + label(st.sigma) + "</b>";
      if (st.state === "ended" || closed) h += " &nbsp; <b>replay ended</b>" + (closed ? " (the server has stopped)" : "");
    }}
    h += "<br>";
    var s = st ? st.sigma : 0;
    el.innerHTML = h + legend(s);
    requestAnimationFrame(draw);
  }}
  draw();
}})();""".replace("{legend}", LEGEND.replace("{", "{{").replace("}", "}}"))
