"""BVH (Biovision hierarchy) files: the skeleton is read with bvhio, the motion checked and FK'd here.

bvhio (``readAsBvh(path, loadKeyFrames=False)``) parses the HIERARCHY section, the frame count and
the frame time; the MOTION lines are then read here so that a wrong number of values or a
non-numeric value is reported with its line. FK follows the BVH convention: a joint's local
transform is its OFFSET (replaced by its position channels where it has them) and the rotation
channels in the order listed (``Zrotation Xrotation Yrotation`` -> ``R = Rz Rx Ry``, intrinsic);
``global = parent_global * local``.

Joints: every JOINT/ROOT origin, plus each End Site as ``<joint>_end``.

Units and axes: ``scale`` is metres per file unit, default 0.01 (centimetres, the most common BVH
unit; pass ``scale=0.0254`` for inches or 1.0 for metres: BVH files do not state their unit). ``axes``:
``"y_up"`` (default: the usual BVH convention, Y up, facing +Z, +X to the actor's left) maps
to the world (z up, x forward, y left) by ``world = (z, x, y)``; ``"z_up"`` keeps the file's axes;
or a (3, 3) matrix from file to world.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from humanpred.data.clip import Clip, axes_rotation
from humanpred.data.loaders.text import guess_landmarks
from humanpred.errors import MissingDependencyError, ParseError

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


def _rot(axis: str, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    m = {
        "X": [[o, z, z], [z, c, -s], [z, s, c]],
        "Y": [[c, z, s], [z, o, z], [-s, z, c]],
        "Z": [[c, -s, z], [s, c, z], [z, z, o]],
    }[axis]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


def _motion_start_line(lines: list[str]) -> int:
    """Index (0-based) of the first motion data line (after 'Frame Time:')."""
    for i, line in enumerate(lines):
        if line.strip().startswith("Frame Time"):
            return i + 1
    return len(lines)


_SENTINEL = "__humanpred_end_of_header__"


def _read_header(bvhio, path: Path, header: list[str]):
    """bvhio's parse of the header lines. bvhio loops forever at an unexpected end of file, so it
    reads a copy of the header followed by sentinel lines, which make it raise instead."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "header.bvh"
        copy.write_text("\n".join(header + [_SENTINEL] * 64) + "\n", encoding="utf-8")
        try:
            return bvhio.readAsBvh(str(copy), loadKeyFrames=False)
        except SyntaxError as exc:
            info = exc.args[1] if len(exc.args) > 1 and isinstance(exc.args[1], tuple) else None
            line = info[1] if info and len(info) > 1 else None
            if line is not None and line > len(header):
                raise ParseError(path, f"bad BVH header, ends early: {exc.args[0]}", len(header)) from None
            raise ParseError(path, f"bad BVH hierarchy: {exc.args[0]}", line) from None
        except (IndexError, ValueError, UnboundLocalError, AttributeError, TypeError) as exc:
            raise ParseError(path, f"bad BVH header ({type(exc).__name__}: {exc})") from None


def load_bvh(
    path: str | os.PathLike[str],
    *,
    scale: float = 0.01,
    axes: str | np.ndarray = "y_up",
    fps: float | None = None,
    name: str | None = None,
    actor: str = "",
) -> Clip:
    """Load a BVH file as a Clip of joint (and end-site) positions.

    Args:
        path: the .bvh file.
        scale: metres per file unit (default 0.01: centimetres).
        axes: "y_up", "z_up" or a (3, 3) file-to-world matrix (see module docstring).
        fps: override the frame rate; default 1 / Frame Time from the file.
        name, actor: clip labels (default name: the file stem).

    ``channels`` holds the raw MOTION values (degrees, file units) named ``<joint>_<channel>``.
    Raises ParseError naming file and line for malformed input, MissingDependencyError without bvhio.
    """
    try:
        import bvhio
    except ImportError:  # pragma: no cover - bvhio is a core dependency
        raise MissingDependencyError("load_bvh needs bvhio: pip install bvhio") from None
    path = Path(path)
    if not path.is_file():
        raise ParseError(path, "no such file")
    text = path.read_text(encoding="utf-8", errors="replace")
    if not text.strip():
        raise ParseError(path, "the file is empty", 1)
    lines = text.splitlines()
    start = _motion_start_line(lines)
    if not any(ln.strip().startswith("Frame Time") for ln in lines):
        raise ParseError(
            path, "no 'Frame Time' line: the HIERARCHY/MOTION header is incomplete (truncated?)", len(lines)
        )
    container = _read_header(bvhio, path, lines[:start])
    # layout of the skeleton
    joints: list[tuple[str, int, np.ndarray, list[str]]] = []  # name, parent index, offset, channels
    ends: list[tuple[str, int, np.ndarray]] = []

    def walk(j, parent: int) -> None:
        idx = len(joints)
        for ch in j.Channels:
            if ch not in _CHANNELS:
                raise ParseError(path, f"joint {j.Name!r}: unknown channel {ch!r}")
        joints.append((j.Name, parent, np.array(j.Offset, dtype=np.float64), list(j.Channels)))
        if not j.Children:
            ends.append((f"{j.Name}_end", idx, np.array(j.EndSite, dtype=np.float64)))
        for c in j.Children:
            walk(c, idx)

    walk(container.Root, -1)
    n_ch = sum(len(c) for _, _, _, c in joints)
    rows = []
    for i in range(start, len(lines)):
        toks = lines[i].split()
        if not toks:
            continue
        if len(toks) != n_ch:
            raise ParseError(path, f"frame {len(rows)}: {len(toks)} values, the hierarchy has {n_ch} channels", i + 1)
        try:
            rows.append([float(t) for t in toks])
        except ValueError:
            raise ParseError(path, f"frame {len(rows)}: non-numeric value", i + 1) from None
    n_frames = int(container.FrameCount)
    if len(rows) != n_frames:
        raise ParseError(path, f"'Frames: {n_frames}' but {len(rows)} motion lines (truncated file?)", len(lines))
    if n_frames == 0:
        raise ParseError(path, "no frames", len(lines))
    data = np.array(rows, dtype=np.float64)
    frame_time = float(container.FrameTime)
    if fps is None:
        if not frame_time > 0:
            raise ParseError(path, f"Frame Time must be positive, got {frame_time}", start)
        fps = 1.0 / frame_time

    # forward kinematics
    n = n_frames
    g_rot: list[np.ndarray] = []
    g_pos: list[np.ndarray] = []
    col = 0
    ch_names = []
    for name_j, parent, offset, chans in joints:
        local_pos = np.tile(offset, (n, 1))
        local_rot = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        for ch in chans:
            v = data[:, col]
            col += 1
            ch_names.append(f"{name_j}_{ch}")
            if ch.endswith("position"):
                local_pos[:, "XYZ".index(ch[0])] = v
            else:
                local_rot = local_rot @ _rot(ch[0], np.deg2rad(v))
        if parent < 0:
            g_rot.append(local_rot)
            g_pos.append(local_pos)
        else:
            g_rot.append(g_rot[parent] @ local_rot)
            g_pos.append(g_pos[parent] + np.einsum("nij,nj->ni", g_rot[parent], local_pos))
    names = [j[0] for j in joints]
    pos = list(g_pos)
    for end_name, parent, offset in ends:
        names.append(end_name)
        pos.append(g_pos[parent] + g_rot[parent] @ offset)
    positions = np.stack(pos, axis=1) * scale
    positions = positions @ axes_rotation(axes, path).T
    return Clip(
        positions=positions,
        joint_names=names,
        fps=fps,
        name=name or path.stem,
        actor=actor,
        source=str(path),
        channels=data,
        channel_names=ch_names,
        landmarks=guess_landmarks(names),
    )
