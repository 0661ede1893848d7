"""Meshcat viewer: scenes, the self-contained offline page, the live server."""

from __future__ import annotations

from humanpred.viewer.core import (  # noqa: F401
    BONE_RADIUS_M,
    JOINT_RADIUS_M,
    MAX_STD_RADIUS_M,
    MIN_STD_RADIUS_M,
    PANDA_Q,
    RIGHT_ARM_LINKS,
    ROBOTS,
    TABLE_CENTER,
    TABLE_HEIGHT_M,
    TABLE_SIZE,
    TRUNK_OPACITY,
    PredictionTrack,
    ViewerScene,
    draw_scene,
    scene_html,
    serve,
    write_html,
)
from humanpred.viewer.from_data import pick_start, scene_from_predictors, write_demo_page  # noqa: F401
from humanpred.viewer.scene import (  # noqa: F401
    PREDICTION_COLORS,
    TRUTH_COLOR,
    OfflineWindow,
    ServerError,
    offline_visualizer,
    start_local_server,
    stop_server,
)

__all__ = [
    "BONE_RADIUS_M",
    "JOINT_RADIUS_M",
    "MAX_STD_RADIUS_M",
    "MIN_STD_RADIUS_M",
    "PANDA_Q",
    "PredictionTrack",
    "RIGHT_ARM_LINKS",
    "ROBOTS",
    "TABLE_CENTER",
    "TABLE_HEIGHT_M",
    "TABLE_SIZE",
    "TRUNK_OPACITY",
    "ViewerScene",
    "draw_scene",
    "pick_start",
    "scene_from_predictors",
    "scene_html",
    "serve",
    "write_demo_page",
    "write_html",
    "OfflineWindow",
    "PREDICTION_COLORS",
    "TRUTH_COLOR",
    "ServerError",
    "offline_visualizer",
    "start_local_server",
    "stop_server",
]
