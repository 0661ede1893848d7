"""Meshcat building blocks for :mod:`humanpred.viewer`: geometry of URDF models, sticks, paths, a floor grid,
an offline window that turns drawing commands into a self-contained page, and a live server bound to
127.0.0.1.

Coordinates are the reach frame (z up, x forward, y left, metres). meshcat's cylinders run along their
local y axis, URDF/coal cylinders along z; :func:`shape_geometry` hands back the fixed correction.
"""

from __future__ import annotations

import base64
import html
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from humanpred.errors import HumanPredError

# ---- colours (0xRRGGBB) ---------------------------------------------------------------------------
TRUTH_COLOR = 0x9A9A9A  # neutral grey: the ground-truth human
TRUTH_PATH_COLOR = 0x4D4D4D
PAST_PATH_COLOR = 0x111111
#: one per prediction, in order; distinct, saturated hues (none grey, none close to the robot's)
PREDICTION_COLORS = (0x1F6FE0, 0xE0302A, 0x1FA34A, 0xB030C0, 0xF08C10, 0x10A8C0)
TARGET_COLOR = 0xFFC400
ROBOT_COLOR = 0xE6DFCC  # warm white (a Panda), low saturation: never mistaken for a prediction
TABLE_COLOR = 0xB58B5A
GRID_COLOR = 0xC6D2E4
PREDICTION_OPACITY = 0.55


def css_color(color: int) -> str:
    return f"#{color:06x}"


def material(color: int, opacity: float = 1.0) -> mg.MeshPhongMaterial:
    return mg.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)


# ---- geometry -----------------------------------------------------------------------------------
_ROT_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # R_x(+90 deg)


def shape_geometry(obj: pin.GeometryObject) -> tuple[mg.Geometry, np.ndarray] | None:
    """meshcat geometry of a Pinocchio geometry object and the fixed (4, 4) transform it needs inside the
    object's frame; None for shapes meshcat cannot draw (or a mesh file that is missing)."""
    g = obj.geometry
    kind = type(g).__name__
    if kind == "Box":
        return mg.Box(list(2.0 * np.asarray(g.halfSide))), np.eye(4)
    if kind == "Sphere":
        return mg.Sphere(float(g.radius)), np.eye(4)
    if kind in ("Cylinder", "Capsule"):  # a capsule is drawn as its cylinder plus the caps' length
        length = 2.0 * float(g.halfLength) + (2.0 * float(g.radius) if kind == "Capsule" else 0.0)
        return mg.Cylinder(length, float(g.radius)), _ROT_Y_TO_Z
    path = Path(str(obj.meshPath))
    if path.is_file():
        loaders = {".stl": mg.StlMeshGeometry, ".obj": mg.ObjMeshGeometry, ".dae": mg.DaeMeshGeometry}
        loader = loaders.get(path.suffix.lower())
        if loader is not None:
            scale = np.diag(list(np.asarray(obj.meshScale, dtype=np.float64)) + [1.0])
            return loader.from_file(str(path)), scale
    return None


@dataclass
class GeometryModel:
    """A Pinocchio model with its geometry, ready to place: ``placements(q)`` -> {name: (4, 4)}."""

    model: pin.Model
    geom: pin.GeometryModel
    shapes: dict[str, tuple[mg.Geometry, np.ndarray]]

    @classmethod
    def from_urdf(cls, urdf: Path, package_dirs: Sequence[str] = (), kind: str = "visual",
                  skip_links: Iterable[str] = ()) -> GeometryModel:
        gtype = pin.GeometryType.COLLISION if kind == "collision" else pin.GeometryType.VISUAL
        model = pin.buildModelFromUrdf(str(urdf))
        geom = pin.buildGeomFromUrdf(model, str(urdf), gtype, package_dirs=list(package_dirs))
        skip = set(skip_links)
        shapes = {}
        for obj in geom.geometryObjects:
            if model.frames[obj.parentFrame].name in skip:
                continue
            s = shape_geometry(obj)
            if s is not None:
                shapes[obj.name] = s
        return cls(model, geom, shapes)

    def placements(self, q: np.ndarray) -> dict[str, np.ndarray]:
        data, gdata = self.model.createData(), self.geom.createData()
        pin.forwardKinematics(self.model, data, np.asarray(q, dtype=np.float64))
        pin.updateGeometryPlacements(self.model, data, self.geom, gdata)
        return {o.name: np.array(gdata.oMg[i].homogeneous) for i, o in enumerate(self.geom.geometryObjects)
                if o.name in self.shapes}

    def lowest_point(self, q: np.ndarray) -> float:
        """Lowest z (m) of the drawn shapes at q, from each shape's bounding box (boxes, cylinders, spheres)."""
        low = np.inf
        for name, M in self.placements(q).items():
            g = self.geom.geometryObjects[self.geom.getGeometryId(name)].geometry
            kind = type(g).__name__
            if kind == "Box":
                reach = float(np.abs(M[2, :3]) @ np.asarray(g.halfSide))
            elif kind in ("Cylinder", "Capsule"):
                axial = abs(M[2, 2]) * float(g.halfLength)
                reach = axial + float(g.radius) * (1.0 if kind == "Capsule" else np.sqrt(max(0.0, 1 - M[2, 2] ** 2)))
            elif kind == "Sphere":
                reach = float(g.radius)
            else:
                continue
            low = min(low, float(M[2, 3]) - reach)
        return float(low)

    def draw(self, vis: meshcat.Visualizer, color: int | None = None, opacity: float = 1.0,
             link_opacity: dict[str, float] | None = None) -> None:
        """One node per shape under ``vis`` (``vis/<name>`` placed by :meth:`placements`, the shape in
        ``vis/<name>/shape``). ``color`` None keeps the URDF materials; ``link_opacity`` overrides
        ``opacity`` for the shapes of the named links."""
        for name, (geometry, fixed) in self.shapes.items():
            obj = self.geom.geometryObjects[self.geom.getGeometryId(name)]
            link = self.model.frames[obj.parentFrame].name
            opacity_here = (link_opacity or {}).get(link, opacity)
            if color is None:
                rgba = np.asarray(obj.meshColor, dtype=np.float64)
                c = int(round(rgba[0] * 255)) << 16 | int(round(rgba[1] * 255)) << 8 | int(round(rgba[2] * 255))
                op = float(rgba[3]) * opacity_here
            else:
                c, op = color, opacity_here
            vis[name]["shape"].set_object(geometry, material(c, op))
            vis[name]["shape"].set_transform(fixed)


# ---- sticks, paths, grid ------------------------------------------------------------------------
def segment_transform(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(4, 4) placing a meshcat cylinder (axis y, centred) from a to b (length set by the geometry)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    d = b - a
    n = np.linalg.norm(d)
    y = d / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0, 0]) if abs(y[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(y, helper)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = 0.5 * (a + b)
    return T


def translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def draw_path(vis: meshcat.Visualizer, points: np.ndarray, color: int, opacity: float = 1.0,
              point_size: float = 0.008) -> None:
    """A polyline through (n, 3) points plus a dot at every point (WebGL draws lines 1 px wide)."""
    pts = np.asarray(points, dtype=np.float64).T.astype(np.float32)  # meshcat wants (3, n)
    if pts.shape[1] >= 2:
        vis["line"].set_object(mg.Line(mg.PointsGeometry(pts), mg.LineBasicMaterial(
            color=color, opacity=opacity, transparent=opacity < 1.0)))
    vis["dots"].set_object(mg.Points(mg.PointsGeometry(pts), mg.PointsMaterial(size=point_size, color=color)))


def draw_floor_grid(vis: meshcat.Visualizer, z: float, half_extent: float = 1.5, step: float = 0.25,
                    center: Sequence[float] = (0.4, 0.0)) -> None:
    """Grid lines on the floor plane z (m), ``step`` apart, around ``center`` (x, y)."""
    ticks = np.arange(-half_extent, half_extent + 1e-9, step)
    cx, cy = center
    segs = []
    for t in ticks:
        segs += [[cx + t, cy - half_extent, z], [cx + t, cy + half_extent, z]]
        segs += [[cx - half_extent, cy + t, z], [cx + half_extent, cy + t, z]]
    pts = np.array(segs, dtype=np.float32).T
    vis.set_object(mg.LineSegments(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=GRID_COLOR)))


# ---- offline window: drawing commands -> a self-contained page ----------------------------------
PAGE_TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title></head>
<body>
<div id="meshcat-pane"></div>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
</script>
<style>
body {{margin: 0;}}
#meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden;}}
#humanpred-legend {{position: absolute; left: 8px; top: 8px; font: 13px sans-serif; background: rgba(255,255,255,0.85);
  padding: 6px 9px; border-radius: 4px; pointer-events: none;}}
#humanpred-legend span.sw {{display: inline-block; width: 11px; height: 11px; margin-right: 5px;}}
</style>
{legend}
<script id="embedded-json"></script>
</body>
</html>
"""


def _command_js(data: bytes) -> str:
    # the same decoding as meshcat's own static page (a data: URL, never the network)
    return ('fetch("data:application/octet-binary;base64,{}").then(res => res.arrayBuffer())'
            ".then(buffer => viewer.handle_command_bytearray(new Uint8Array(buffer)));\n"
            ).format(base64.b64encode(data).decode("ascii"))


class OfflineWindow:
    """Stands in for meshcat's ViewerWindow without a server: keeps the scene tree the way meshcat's
    server does, and :meth:`get_scene` returns the page ``Visualizer.static_html()`` would."""

    def __init__(self, title: str = "humanpred", legend_html: str = "") -> None:
        self.tree = SceneTree()
        self.title = title
        self.legend_html = legend_html
        self.server_proc = None
        self.web_url = None

    def send(self, command: object) -> None:
        data = command.lower()
        cmd, packed = data["type"], umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        node = find_node(self.tree, path)
        if cmd == "set_transform":
            node.transform = packed
        elif cmd == "set_object":
            node.object, node.properties = packed, []
        elif cmd == "set_property":
            node.properties.append(packed)
        elif cmd == "set_animation":
            node.animation = packed
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = SceneTree()

    def get_scene(self) -> str:
        cmds = []
        for node in walk(self.tree):
            for blob in ([node.object] + list(node.properties) + [node.transform, node.animation]):
                if blob is not None:
                    cmds.append(_command_js(blob))
        js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
        return PAGE_TEMPLATE.format(title=html.escape(self.title), mainminjs=js, commands="".join(cmds),
                                    legend=self.legend_html)


def offline_visualizer(title: str = "humanpred", legend_html: str = "") -> meshcat.Visualizer:
    """A meshcat Visualizer that records into an :class:`OfflineWindow` (no server, no sockets)."""
    return meshcat.Visualizer(window=OfflineWindow(title, legend_html))


def legend_html(entries: Sequence[tuple[str, int]], note: str = "") -> str:
    rows = "".join(f'<div><span class="sw" style="background:{css_color(c)}"></span>{html.escape(t)}</div>'
                   for t, c in entries)
    extra = f'<div style="margin-top:4px;color:#555">{html.escape(note)}</div>' if note else ""
    return f'<div id="humanpred-legend">{rows}{extra}</div>'


# ---- live server bound to 127.0.0.1 -------------------------------------------------------------
# meshcat 0.3.2 binds its zmq socket to 127.0.0.1 but its tornado web server to every interface
# (app.listen(port) without an address); this runs meshcat's own server with the address fixed.
_SERVER_SCRIPT = """
import tornado.web
_listen = tornado.web.Application.listen
def _listen_local(self, port, address="127.0.0.1", **kw):
    return _listen(self, port, address="127.0.0.1", **kw)
tornado.web.Application.listen = _listen_local
import sys
sys.argv = sys.argv[:1]
from meshcat.servers.zmqserver import main
main()
"""


class ServerError(HumanPredError):
    """The meshcat server did not start."""


def start_local_server(timeout_s: float = 20.0) -> meshcat.Visualizer:
    """Start meshcat's server (web + zmq) on 127.0.0.1 only and connect a Visualizer to it.

    Stop it with :func:`stop_server`. ``vis.window.server_proc`` is the server process.
    """
    proc = subprocess.Popen([sys.executable, "-u", "-c", _SERVER_SCRIPT], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        zmq_url = None
        while zmq_url is None:
            line = proc.stdout.readline().decode("utf-8", "replace").strip()
            if not line and proc.poll() is not None:
                raise ServerError(f"the meshcat server exited with status {proc.returncode} before it listened "
                                  "(is meshcat installed in this Python?)")
            if line.startswith("zmq_url="):
                zmq_url = line.split("=", 1)[1]
        proc.stdout.readline()  # web_url=...
        window = meshcat.visualizer.ViewerWindow(zmq_url=zmq_url, start_server=False, server_args=[])
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    proc.stdout.close()
    window.server_proc = proc
    return meshcat.Visualizer(window=window)


def stop_server(vis: meshcat.Visualizer) -> None:
    """Kill the Visualizer's server process and reap it (meshcat 0.3.2's ``close`` does not work)."""
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
    if proc is not None:
        proc.wait()
    sock = getattr(vis.window, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)
