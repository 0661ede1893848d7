"""The live viewer of ``humanpred stream --serve``: the observed arm, the current prediction and the candidate
goals, updated while the stream runs (meshcat's server on 127.0.0.1 only, :func:`scene.start_local_server`).

Each candidate goal is a sphere whose radius grows with its posterior probability (``MIN_GOAL_RADIUS_M`` at
0 to ``MAX_GOAL_RADIUS_M`` at 1); the most probable goal is gold (the target colour of the offline viewer),
the others violet. The arm (shoulder, elbow, wrist of the newest observed state) is a stick figure in the
ground-truth grey, the observed wrist path black, the predicted wrist path blue. Coordinates are the reach
frame. The building blocks are :mod:`humanpred.viewer.scene`'s.
"""

from __future__ import annotations

from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np

from humanpred.representation import ARM_JOINTS, joint_positions
from humanpred.viewer.core import set_camera
from humanpred.viewer.scene import (
    PAST_PATH_COLOR,
    PREDICTION_COLORS,
    TARGET_COLOR,
    TRUTH_COLOR,
    draw_floor_grid,
    draw_path,
    material,
    segment_transform,
    start_local_server,
    stop_server,
    translation,
)

MIN_GOAL_RADIUS_M = 0.02
MAX_GOAL_RADIUS_M = 0.09
OTHER_GOAL_COLOR = PREDICTION_COLORS[3]  # violet
PREDICTION_COLOR = PREDICTION_COLORS[0]  # blue
JOINT_RADIUS_M = 0.03
BONE_RADIUS_M = 0.015
FLOOR_Z_M = -1.0  # the reach frame's origin is the pelvis, about a metre above the floor


def goal_radius(p: float) -> float:
    """Sphere radius (m) of a goal with posterior probability p."""
    return MIN_GOAL_RADIUS_M + (MAX_GOAL_RADIUS_M - MIN_GOAL_RADIUS_M) * float(np.clip(p, 0.0, 1.0))


class LiveView:
    """A meshcat scene updated with every Prediction.

    Args:
        representation: the model's (``wrist``, ``arm``, ``joint_angles``).
        goals: (K, 3) candidate goals (reach frame) or None.
        vis: a Visualizer to draw into (default: a new local server, stopped by :meth:`close`).
        human_model: HumanModel for joint-angle states (default the bundled one).
    """

    def __init__(self, representation: str, goals: Any = None, vis: meshcat.Visualizer | None = None,
                 human_model: Any = None) -> None:
        self.representation, self.human_model = representation, human_model
        self.own_server = vis is None
        self.vis = start_local_server() if vis is None else vis
        self.root = self.vis["humanpred_live"]
        self.root.delete()
        draw_floor_grid(self.root["floor"], FLOOR_Z_M)
        self._map: int | None = None
        self._k = 0
        self._past: list[np.ndarray] = []
        for j in ARM_JOINTS:
            self.root["arm"][j].set_object(mg.Sphere(JOINT_RADIUS_M), material(TRUTH_COLOR))
        self.set_goals(goals)
        focus = np.array([0.25, -0.15, 0.2]) if goals is None else np.asarray(goals, float).reshape(-1, 3).mean(0)
        set_camera(self.vis, 0.5 * focus)

    @property
    def url(self) -> str:
        return self.vis.url()

    def set_goals(self, goals: Any, posterior: np.ndarray | None = None) -> None:
        """(Re)draw the goal spheres; a uniform posterior when none is given."""
        node = self.root["goals"]
        if goals is None:
            node.delete()
            self._k = 0
            return
        g = np.asarray(goals, dtype=np.float64).reshape(-1, 3)
        if len(g) != self._k:
            node.delete()
            self._k, self._map = len(g), None
        p = np.full(len(g), 1.0 / len(g)) if posterior is None else np.asarray(posterior, float)
        best = int(np.argmax(p)) if posterior is not None else -1
        for i, gi in enumerate(g):
            if best != self._map or i >= self._k or posterior is None:
                color = TARGET_COLOR if i == best else OTHER_GOAL_COLOR
                node[f"g{i}"].set_object(mg.Sphere(1.0), material(color, opacity=0.9))
            T = translation(gi)
            T[:3, :3] *= goal_radius(p[i])
            node[f"g{i}"].set_transform(T)
        self._map = best

    def update(self, prediction: Any, goals: Any = None) -> None:
        """Draw one Prediction: the arm of its newest observed state, the paths, the goal spheres."""
        if not prediction.ok:
            return
        last = joint_positions(self.representation, prediction.window[-1:], self.human_model)
        pts = {j: last[j][0] for j in ARM_JOINTS if j in last}
        for j, p in pts.items():
            self.root["arm"][j].set_transform(translation(p))
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist")):
            if a in pts and b in pts:
                length = float(np.linalg.norm(pts[b] - pts[a]))
                bone = self.root["arm"][f"{a}_{b}"]
                bone.set_object(mg.Cylinder(max(length, 1e-3), BONE_RADIUS_M), material(TRUTH_COLOR))
                bone.set_transform(segment_transform(pts[a], pts[b]))
        self._past = (self._past + [pts["wrist"]])[-240:]
        draw_path(self.root["past"], np.array(self._past), PAST_PATH_COLOR)
        draw_path(self.root["prediction"], prediction.joints["wrist"], PREDICTION_COLOR)
        if goals is not None:
            self.set_goals(goals, prediction.goal_posterior)

    def close(self) -> None:
        """Stop the server this view started (a given Visualizer is left alone)."""
        if self.own_server:
            stop_server(self.vis)
