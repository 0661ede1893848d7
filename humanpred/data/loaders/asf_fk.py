"""Forward kinematics of an ASF skeleton driven by AMC motion (the CMU / HDM05 conventions): joint positions
in the file's Y-up frame, before the loader turns them into the world frame."""

from __future__ import annotations

import numpy as np

from humanpred.data.loaders.amc import Motion
from humanpred.data.loaders.asf import TRANS_DOFS, Skeleton


def _rot(axis: str, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation about 'x', 'y' or 'z' by ``angle`` (radians, any shape)."""
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    if axis == "x":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


def _euler(order: str, angles_rad: np.ndarray) -> np.ndarray:
    """Rotation for Euler angles given per axis x, y, z, applied in ``order`` (first axis first)."""
    r = np.eye(3)
    for ax in order.lower():
        r = _rot(ax, angles_rad["xyz".index(ax)]) @ r
    return r


def _dof_rotation(dofs: list[str], vals_rad: np.ndarray) -> np.ndarray:
    """(n, 3, 3): the dofs applied in listed order, first dof first. vals_rad (n, len(dofs))."""
    n = vals_rad.shape[0]
    r = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    for j, d in enumerate(dofs):
        r = _rot(d[1], vals_rad[:, j]) @ r
    return r


def forward_kinematics(skeleton: Skeleton, motion: Motion) -> tuple[np.ndarray, list[str]]:
    """Joint positions in ASF axes and file length units: ((n_frames, n_joints, 3), joint names)."""
    n = motion.n_frames
    to_rad = np.pi / 180.0 if motion.angle_unit == "deg" else 1.0
    ax_rad = np.pi / 180.0 if skeleton.angle_unit == "deg" else 1.0
    root_vals = motion.values["root"]
    trans = np.tile(skeleton.root_position, (n, 1))
    rot_dofs, rot_cols = [], []
    for j, d in enumerate(skeleton.root_order):
        if d in TRANS_DOFS:
            trans[:, TRANS_DOFS.index(d)] += root_vals[:, j]
        else:
            rot_dofs.append(d)
            rot_cols.append(j)
    c_root = _euler(skeleton.root_axis_order, skeleton.root_orientation * ax_rad)
    m_root = _dof_rotation(rot_dofs, root_vals[:, rot_cols] * to_rad) if rot_dofs else np.eye(3)
    g = {"root": c_root @ m_root @ c_root.T * np.ones((n, 1, 1))}
    tip = {"root": trans}
    out = [trans]
    for parent, name in skeleton.depth_first():
        b = skeleton.bones[name]
        c = _euler(b.axis_order, b.axis * ax_rad)
        if b.dofs:
            local = c @ _dof_rotation(b.dofs, motion.values[name] * to_rad) @ c.T
            g[name] = g[parent] @ local
        else:
            g[name] = g[parent]
        tip[name] = tip[parent] + g[name] @ (b.direction * b.length)
        out.append(tip[name])
    return np.stack(out, axis=1), skeleton.joint_names()


