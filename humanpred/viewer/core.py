"""Meshcat viewer: the ground-truth human beside each prediction, animated, as a self-contained page or live.

A :class:`ViewerScene` holds one test window: the observed past (T, d), the true future (D, d), any
number of predictions (:class:`PredictionTrack`, (D, d) each) in the same representation, the target
and optionally a robot co-worker at a table. :func:`draw_scene` puts it into a meshcat Visualizer:

- joint-angle data: the URDF human (models/upper_body.urdf), the ground truth in neutral grey,
  each prediction its own coloured, semi-transparent model instance (``/humanpred/pred/<method>``);
- position-only data (``wrist``, ``arm``): a stick skeleton (spheres + cylinders) beside a faint
  neutral body for context;
- wrist, elbow and shoulder paths as lines with dots at every frame (the paper's Fig. 1): the observed past
  in black, the true future in dark grey, each prediction in its colour;
- the target as a small gold cube; GP uncertainty as translucent spheres along the predicted wrist path
  (radius = the wrist's standard deviation over sampled rollouts, clipped at 8 cm) and the sampled
  rollouts as faint lines;
- a floor grid, and a Franka Panda (example-robot-data, collision meshes) or a stick robot at a table;
- an animation at the data's frame rate: the past (predictions coincide with the truth), then the
  predicted futures beside the true one; meshcat's "Animations" controls play, pause and scrub it.

:func:`write_html` writes the page atomically (no server is started for it, no network is touched:
the meshcat JavaScript and every command are inlined); :func:`serve` runs meshcat's live server on
127.0.0.1 until Ctrl-C and then stops it. :mod:`humanpred.viewer.from_data` builds scenes from a
test Dataset and fitted predictors (``scene_from_predictors``, ``write_demo_page``: what ``humanpred demo`` calls).

Example:
    >>> scene = scene_from_predictors(test, {"vel_pred": fitted}, trajectory=0, horizon=30)
    >>> write_html(scene, "out/page.html")
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
from meshcat.animation import Animation

from humanpred._io import atomic_write_text
from humanpred.errors import InputError
from humanpred.representation import ARM_JOINTS, joint_positions
from humanpred.viewer.placement import BODY_ORIGINS, body_offset
from humanpred.viewer.scene import (
    PAST_PATH_COLOR,
    PREDICTION_COLORS,
    PREDICTION_OPACITY,
    ROBOT_COLOR,
    TABLE_COLOR,
    TARGET_COLOR,
    TRUTH_COLOR,
    TRUTH_PATH_COLOR,
    GeometryModel,
    draw_floor_grid,
    draw_path,
    legend_html,
    material,
    offline_visualizer,
    segment_transform,
    start_local_server,
    stop_server,
    translation,
)

__all__ = ["PredictionTrack", "ViewerScene", "draw_scene", "scene_html", "write_html", "serve", "wrist_path",
           "set_camera", "ROBOTS"]

ROBOTS = ("panda", "stick", "none")
RIGHT_ARM_LINKS = ("clavicle_r", "shoulder", "elbow", "wrist", "hand")
JOINT_RADIUS_M = 0.035
BONE_RADIUS_M = 0.018
TRUNK_OPACITY = 0.12  # of a prediction's body apart from its right arm
MIN_STD_RADIUS_M = 0.004
MAX_STD_RADIUS_M = 0.08  # spheres are clipped here so a wide GP does not hide the scene
# the shared workspace (reach frame, m): a table in front of the person, the robot across it
TABLE_CENTER = np.array([0.85, -0.1])
TABLE_SIZE = np.array([0.7, 1.1, 0.04])
TABLE_HEIGHT_M = 0.75  # above the floor
PANDA_Q = np.array([0.0, -0.6, 0.0, -2.2, 0.0, 1.7, 0.8, 0.02, 0.02])


@dataclass
class PredictionTrack:
    """One method's prediction of the window's future.

    Attributes:
        name: method name (legend, meshcat path ``/humanpred/pred/<name>``).
        states: (D, d) predicted states, the scene's representation.
        color: 0xRRGGBB; None picks the next of ``PREDICTION_COLORS``.
        wrist_std: (D,) standard deviation of the wrist (m) per step, drawn as spheres; or None.
        std_is_relative: wrist_std is only relative (e.g. a saved GP variance in normalised units):
            the spheres are scaled so the largest has radius 3 cm.
        samples: (n, D, d) sampled rollouts, drawn as faint wrist lines; or None.
    """

    name: str
    states: np.ndarray
    color: int | None = None
    wrist_std: np.ndarray | None = None
    std_is_relative: bool = False
    samples: np.ndarray | None = None


@dataclass
class ViewerScene:
    """One window to show. ``past`` (T, d), ``truth`` (D, d) or None, ``target`` (3,) or None, ``fps`` Hz."""

    representation: str
    fps: float
    past: np.ndarray
    truth: np.ndarray | None
    predictions: list[PredictionTrack] = field(default_factory=list)
    target: np.ndarray | None = None
    robot: str = "panda"
    title: str = "humanpred"
    body_origin: str = "pelvis"  # the reach frame's origin: "pelvis", or "shoulders" (data without a pelvis)

    def __post_init__(self) -> None:
        if self.body_origin not in BODY_ORIGINS:
            raise InputError(f"body_origin must be one of {', '.join(BODY_ORIGINS)}, got {self.body_origin!r}")
        if self.representation not in ("wrist", "arm", "joint_angles"):
            raise InputError(f"the viewer shows wrist, arm or joint_angles data, not {self.representation!r}")
        if self.robot not in ROBOTS:
            raise InputError(f"robot must be one of {', '.join(ROBOTS)}, got {self.robot!r}")
        self.past = np.atleast_2d(np.asarray(self.past, dtype=np.float64))
        d = self.past.shape[1]
        if self.truth is not None:
            self.truth = np.asarray(self.truth, dtype=np.float64)
            if self.truth.ndim != 2 or self.truth.shape[1] != d:
                raise InputError(f"truth has shape {self.truth.shape}; expected (D, {d}) like past")
        used = {p.color for p in self.predictions if p.color is not None}
        free = [c for c in PREDICTION_COLORS if c not in used]
        for p in self.predictions:
            p.states = np.asarray(p.states, dtype=np.float64)
            if p.states.ndim != 2 or p.states.shape[1] != d:
                raise InputError(f"prediction {p.name!r} has shape {p.states.shape}; expected (D, {d})")
            if p.color is None:
                p.color = free.pop(0) if free else PREDICTION_COLORS[len(used) % len(PREDICTION_COLORS)]
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"fps must be positive, got {self.fps!r}")

    @property
    def horizon(self) -> int:
        lengths = [len(p.states) for p in self.predictions] + ([len(self.truth)] if self.truth is not None else [])
        return max(lengths, default=0)


# ---- the human: URDF instances or stick skeletons -----------------------------------------------
class _Body:
    """Draws one human instance and places it for a state."""

    def __init__(self, representation: str, human: GeometryModel) -> None:
        self.rep = representation
        self.human = human
        self.bones: dict[str, float] = {}

    def draw(self, vis: meshcat.Visualizer, color: int, opacity: float, states: np.ndarray) -> None:
        if self.rep == "joint_angles":
            # a prediction's trunk mostly overlaps the truth's: keep it faint, its right arm clear
            faint = {} if opacity >= 1.0 else {f.name: TRUNK_OPACITY for f in self.human.model.frames
                                               if f.name not in RIGHT_ARM_LINKS}
            self.human.draw(vis, color, opacity, link_opacity=faint)
            return
        joints = joint_positions(self.rep, states)
        for j in joints:
            vis[j].set_object(mg.Sphere(JOINT_RADIUS_M), material(color, opacity))
        if self.rep == "arm":
            for a, b in zip(ARM_JOINTS[:-1], ARM_JOINTS[1:], strict=True):
                length = float(np.median(np.linalg.norm(joints[b] - joints[a], axis=-1)))
                self.bones[f"{a}-{b}"] = length
                vis[f"{a}-{b}"].set_object(mg.Cylinder(length, BONE_RADIUS_M), material(color, opacity))

    def transforms(self, state: np.ndarray) -> dict[str, np.ndarray]:
        if self.rep == "joint_angles":
            return self.human.placements(state)
        joints = {j: p.reshape(3) for j, p in joint_positions(self.rep, state[None]).items()}
        out = {j: translation(p) for j, p in joints.items()}
        for key in self.bones:
            a, b = key.split("-")
            out[key] = segment_transform(joints[a], joints[b])
        return out


def _human_models() -> tuple[GeometryModel, GeometryModel]:
    from humanpred.kinematics.model import default_urdf_path

    urdf = default_urdf_path()
    return GeometryModel.from_urdf(urdf), GeometryModel.from_urdf(urdf, skip_links=RIGHT_ARM_LINKS)


# ---- the robot co-worker ------------------------------------------------------------------------
def _robots_dir() -> Path | None:
    """example-robot-data's robots folder (installed by pip/cmeel under site-packages), or None."""
    for base in (Path(p) for p in sys.path if p):
        d = base / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    return None


def _draw_workspace(vis: meshcat.Visualizer, robot: str, floor_z: float) -> None:
    top = floor_z + TABLE_HEIGHT_M
    table = vis["workspace"]["table"]
    table.set_object(mg.Box(list(TABLE_SIZE)), material(TABLE_COLOR))
    table.set_transform(translation([TABLE_CENTER[0], TABLE_CENTER[1], top - TABLE_SIZE[2] / 2]))
    # the robot stands at the far edge of the table, facing the person (-x)
    base = np.eye(4)
    base[:3, :3] = np.diag([-1.0, -1.0, 1.0])
    base[:3, 3] = [TABLE_CENTER[0] + 0.5 * TABLE_SIZE[0] - 0.12, TABLE_CENTER[1], top]
    node = vis["workspace"]["robot"]
    if robot == "panda" and _draw_panda(node, base):
        return
    _draw_stick_robot(node, base)


def _draw_panda(node: meshcat.Visualizer, base: np.ndarray) -> bool:
    """The Franka Panda from example-robot-data (collision meshes: small STL); False if it cannot load."""
    robots = _robots_dir()
    if robots is None:
        return False
    urdf = robots / "panda_description" / "urdf" / "panda.urdf"
    try:
        gm = GeometryModel.from_urdf(urdf, package_dirs=[str(robots.parent.parent)], kind="collision")
    except (RuntimeError, ValueError, OSError):
        return False
    if len(gm.shapes) < 5:
        return False
    q = PANDA_Q[: gm.model.nq] if gm.model.nq <= len(PANDA_Q) else np.zeros(gm.model.nq)
    gm.draw(node, ROBOT_COLOR)
    for name, M in gm.placements(q).items():
        node[name].set_transform(base @ M)
    return True


def _draw_stick_robot(node: meshcat.Visualizer, base: np.ndarray) -> None:
    """A stand-in arm (base, two links, a gripper) when no robot meshes can be loaded."""
    pts = [np.array(p) for p in ([0, 0, 0], [0, 0, 0.33], [0.05, 0, 0.65], [0.35, 0, 0.55], [0.45, 0, 0.45])]
    world = [(base @ np.r_[p, 1.0])[:3] for p in pts]
    node["base"].set_object(mg.Cylinder(0.06, 0.09), material(ROBOT_COLOR))
    node["base"].set_transform(base @ translation([0, 0, 0.03]) @ np.array(
        [[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]]))
    for i, (a, b) in enumerate(zip(world[:-1], world[1:], strict=True)):
        node[f"link{i}"].set_object(mg.Cylinder(float(np.linalg.norm(b - a)), 0.04), material(ROBOT_COLOR))
        node[f"link{i}"].set_transform(segment_transform(a, b))
        node[f"joint{i}"].set_object(mg.Sphere(0.055), material(ROBOT_COLOR))
        node[f"joint{i}"].set_transform(translation(b))


# ---- the scene ----------------------------------------------------------------------------------
def wrist_path(rep: str, states: np.ndarray) -> np.ndarray:
    return joint_positions(rep, states)["wrist"]


def set_camera(vis: meshcat.Visualizer, focus: np.ndarray) -> None:
    """Point the scene's camera at ``focus`` (3,), reach frame (m): behind-right of the person."""
    # orbit target at the focus; camera behind-right of the person, looking at the arm and the table
    vis["/Cameras/default"].set_transform(translation(focus))
    offset = np.array([-0.9, -1.3, 0.7])  # reach frame (z up)
    # "rotated" is meshcat's y-up camera frame: (x, y, z)_three = (x, z, -y)_reach
    vis["/Cameras/default/rotated/<object>"].set_property("position", [offset[0], offset[2], -offset[1]])


def draw_scene(vis: meshcat.Visualizer, scene: ViewerScene, *, animate: bool = True, loop: bool = True,
               n_uncertainty_spheres: int = 10) -> None:
    """Draw ``scene`` into ``vis`` (everything under ``/humanpred`` plus the camera and background).

    The static pose is the last frame (the predictions' ends beside the true end); with ``animate`` an
    animation at ``scene.fps`` runs from the first observed frame to the end of the horizon (looping if
    ``loop``), controllable in meshcat's "Animations" panel.
    """
    vis["/Background"].set_property("top_color", [1.0, 1.0, 1.0])
    vis["/Background"].set_property("bottom_color", [0.90, 0.92, 0.95])
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    root = vis["humanpred"]
    rep = scene.representation
    human, context_body = _human_models()
    floor_z = human.lowest_point(human.model.referenceConfigurations["neutral"]
                                 if "neutral" in human.model.referenceConfigurations else np.zeros(human.model.nq))
    shift = body_offset(rep, scene.past, scene.body_origin, human.model)  # the body meets the data's arm
    floor_z += shift[2]
    draw_floor_grid(root["floor"], floor_z)
    if scene.robot != "none":
        _draw_workspace(root, scene.robot, floor_z)
    if rep != "joint_angles":  # a faint body as context for position-only data
        context_body.draw(root["context_body"], TRUTH_COLOR, 0.25)
        for name, M in context_body.placements(np.zeros(context_body.model.nq)).items():
            root["context_body"][name].set_transform(translation(shift) @ M)

    past, truth = scene.past, scene.truth
    D = scene.horizon
    last = past[-1:]
    truth_future = truth if truth is not None else np.repeat(last, D, axis=0)
    tracks: list[tuple[str, meshcat.Visualizer, _Body, np.ndarray]] = []
    body = _Body(rep, human)
    body.draw(root["truth"], TRUTH_COLOR, 1.0, np.vstack([past, truth_future]))
    tracks.append(("truth", root["truth"], body, np.vstack([past, _pad(truth_future, D)])))
    for p in scene.predictions:
        node = root["pred"][p.name]
        b = _Body(rep, human)
        b.draw(node, p.color, PREDICTION_OPACITY, np.vstack([past, p.states]))
        tracks.append((p.name, node, b, np.vstack([past, _pad(p.states, D)])))

    # paths (Fig. 1): wrist, elbow, shoulder
    paths = root["paths"]
    for j, pos in joint_positions(rep, past).items():
        draw_path(paths["past"][j], pos, PAST_PATH_COLOR)
    if truth is not None:
        for j, pos in joint_positions(rep, np.vstack([last, truth])).items():
            draw_path(paths["truth"][j], pos, TRUTH_PATH_COLOR)
    for p in scene.predictions:
        for j, pos in joint_positions(rep, np.vstack([last, p.states])).items():
            draw_path(paths[p.name][j], pos, p.color, point_size=0.01)
        _draw_uncertainty(root["uncertainty"][p.name], rep, p, last, n_uncertainty_spheres)

    if scene.target is not None:
        tgt = np.asarray(scene.target, dtype=np.float64).reshape(3)
        root["target"].set_object(mg.Box([0.05, 0.05, 0.05]), material(TARGET_COLOR))
        root["target"].set_transform(translation(tgt))

    # static pose = the last frame; then the animation
    for _, node, b, states in tracks:
        for rel, M in b.transforms(states[-1]).items():
            node[rel].set_transform(M)
    focus = np.mean(np.vstack([wrist_path(rep, past), wrist_path(rep, truth_future)]), axis=0)
    set_camera(vis, focus)
    if animate:
        anim = Animation(default_framerate=scene.fps)
        n_frames = len(tracks[0][3])
        for i in range(n_frames):
            with anim.at_frame(vis, i) as frame:
                for _, node, b, states in tracks:
                    rel_root = "/".join(node.path.entries[1:])  # below "meshcat"
                    for rel, M in b.transforms(states[i]).items():
                        frame[f"{rel_root}/{rel}"].set_transform(M)
        vis.set_animation(anim, play=True, repetitions=10_000 if loop else 1)


def _pad(states: np.ndarray, n: int) -> np.ndarray:
    """states (k, d) extended to n rows by holding the last one (a shorter prediction stays at its end)."""
    if len(states) >= n:
        return states[:n]
    return np.vstack([states, np.repeat(states[-1:], n - len(states), axis=0)])


def _draw_uncertainty(node: meshcat.Visualizer, rep: str, p: PredictionTrack, last: np.ndarray,
                      n_spheres: int) -> None:
    wrist = wrist_path(rep, p.states)
    if p.samples is not None:
        for k, s in enumerate(np.asarray(p.samples, dtype=np.float64)):
            draw_path(node[f"sample{k}"], wrist_path(rep, np.vstack([last, s])), p.color, opacity=0.25,
                      point_size=0.003)
    if p.wrist_std is None:
        return
    std = np.asarray(p.wrist_std, dtype=np.float64).reshape(-1)[: len(wrist)]
    if p.std_is_relative:
        std = 0.03 * std / max(float(std.max()), 1e-12)
    steps = np.unique(np.linspace(0, len(std) - 1, min(n_spheres, len(std))).round().astype(int))
    for k in steps:
        r = float(np.clip(std[k], MIN_STD_RADIUS_M, MAX_STD_RADIUS_M))
        node[f"std{k:03d}"].set_object(mg.Sphere(r), material(p.color, 0.12))
        node[f"std{k:03d}"].set_transform(translation(wrist[k]))


# ---- exports --------------------------------------------------------------------------------------
def _legend(scene: ViewerScene) -> str:
    entries = [("ground truth", TRUTH_COLOR), ("observed past", PAST_PATH_COLOR)]
    entries += [(p.name, p.color) for p in scene.predictions]
    if scene.target is not None:
        entries.append(("target", TARGET_COLOR))
    T, D = len(scene.past), scene.horizon
    note = f"{scene.representation}: {T} observed + {D} predicted frames at {scene.fps:g} Hz"
    return legend_html(entries, note)


def scene_html(scene: ViewerScene, *, legend: bool = True, animate: bool = True) -> str:
    """The self-contained page of ``scene`` (meshcat's static HTML; no server, no network)."""
    vis = offline_visualizer(scene.title, _legend(scene) if legend else "")
    draw_scene(vis, scene, animate=animate)
    return vis.static_html()


def write_html(scene: ViewerScene, path: str | os.PathLike[str], **options: Any) -> Path:
    """Write :func:`scene_html` to ``path`` atomically; returns the path."""
    return atomic_write_text(Path(path), scene_html(scene, **options))


def serve(scene: ViewerScene, *, announce: Callable[[str], None] = print,
          stop_after_s: float | None = None) -> int:
    """Show ``scene`` on meshcat's live server (127.0.0.1 only) until Ctrl-C (or SIGTERM, or
    ``stop_after_s``), then stop the server so that no process is left. Returns 0."""
    vis = start_local_server()
    previous = signal.getsignal(signal.SIGTERM)

    def _term(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, _term)
        draw_scene(vis, scene)
        announce(f"meshcat viewer at {vis.url()}  (server pid {vis.window.server_proc.pid}; Ctrl-C to stop)")
        t0 = time.monotonic()
        while stop_after_s is None or time.monotonic() - t0 < stop_after_s:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stop_server(vis)
        signal.signal(signal.SIGTERM, previous)
        announce("meshcat server stopped")
    return 0
