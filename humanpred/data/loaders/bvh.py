"""BVH (Biovision hierarchy) files: the skeleton is read with bvhio, the motion checked and FK'd here.

bvhio (``readAsBvh(path, loadKeyFrames=False)``) parses the HIERARCHY section, the frame count and
the frame time; the MOTION lines are then read here so that a wrong number of values or a
non-numeric value is reported with its line. FK follows the BVH convention: a joint's local
transform is its OFFSET (replaced by its position channels where it has them) and the rotation
channels in the order listed (``Zrotation Xrotation Yrotation`` -> ``R = Rz Rx Ry``, intrinsic);
``global = parent_global * local``.

Joints: every JOINT/ROOT origin, plus each End Site as ``<joint>_end``.

Units and axes: ``units`` names the file's length unit or gives metres per file unit
(:mod:`humanpred.data.loaders.units`). BVH files do not state their unit; by default it is found from the
arm's length (centimetres, the most common BVH unit, when that gives a person's arm; else the one unit that
does, e.g. the CMU conversions' 1/0.45 inch, with a warning; an implausible size is refused with the
``units`` that would fit). ``axes``: ``"auto"`` (default) finds the up axis and the handedness from the
rest pose (:func:`humanpred.data.loaders.axes.detect_axes`: pelvis to neck is up, right to left shoulder is
left, a toe in front of its foot is forward), falling back to ``"y_up"`` when the skeleton lacks those
joints; ``"y_up"`` (the usual BVH convention, Y up, facing +Z, +X to the actor's left) maps to the world
(z up, x forward, y left) by ``world = (z, x, y)``; ``"z_up"`` keeps the file's axes; or a (3, 3) matrix
from file to world.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from humanpred.data.clip import Clip
from humanpred.data.loaders.bvh_names import CMU_EXAMPLE_BONES, Joint, skeleton_axes, skeleton_units
from humanpred.data.loaders.landmark_map import LandmarkMap, apply_landmarks
from humanpred.data.loaders.names import naming_scheme
from humanpred.data.loaders.units import Units, metres_per_unit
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


def _check_header_lines(path: Path, header: list[str]) -> None:
    """Check the HIERARCHY lines ourselves, so that an error names its own line (bvhio's line numbers
    can be off by several lines): OFFSET with 3 finite numbers, CHANNELS with its count and known names,
    balanced braces, ROOT/JOINT with a name, Frames and Frame Time numbers."""
    depth = 0
    for i, raw in enumerate(header, start=1):
        toks = raw.split()
        if not toks:
            continue
        key = toks[0].upper()
        if key == "OFFSET":
            vals = toks[1:]
            try:
                nums = [float(v) for v in vals]
            except ValueError:
                raise ParseError(path, f"OFFSET needs 3 numbers, got {' '.join(vals)!r}", i) from None
            if len(nums) != 3 or not all(np.isfinite(nums)):
                raise ParseError(path, f"OFFSET needs 3 finite numbers, got {' '.join(vals)!r}", i)
        elif key == "CHANNELS":
            try:
                n = int(toks[1])
            except (IndexError, ValueError):
                raise ParseError(path, f"CHANNELS needs a count, got {raw.strip()!r}", i) from None
            names = toks[2:]
            if n != len(names):
                raise ParseError(path, f"CHANNELS {n} lists {len(names)} channels", i)
            unknown = [c for c in names if c not in _CHANNELS]
            if unknown:
                raise ParseError(path, f"unknown channel {unknown[0]!r} (known: {', '.join(_CHANNELS)})", i)
        elif key in ("ROOT", "JOINT") and len(toks) < 2:
            raise ParseError(path, f"{toks[0]} without a joint name", i)
        elif key == "FRAMES:":
            if len(toks) != 2 or not toks[1].isdigit():
                raise ParseError(path, f"'Frames:' needs a whole number, got {raw.strip()!r}", i)
        elif key == "FRAME" and len(toks) > 1 and toks[1].upper() == "TIME:":
            try:
                ft = float(toks[2])
            except (IndexError, ValueError):
                raise ParseError(path, f"'Frame Time:' needs a number, got {raw.strip()!r}", i) from None
            if not (np.isfinite(ft) and ft > 0):
                raise ParseError(path, f"Frame Time must be a positive number of seconds, got {toks[2]}", i)
        depth += raw.count("{") - raw.count("}")
        if depth < 0:
            raise ParseError(path, "'}' without a matching '{'", i)
        if key == "MOTION" and depth != 0:
            raise ParseError(path, f"MOTION inside the hierarchy: {depth} '{{' not closed", i)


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


#: one JOINT/ROOT of the hierarchy: name, parent index (-1: the root), OFFSET (3,), channels in file order
_Joint = Joint
#: one End Site: ``<joint>_end``, the index of its joint, OFFSET (3,)
_End = tuple[str, int, np.ndarray]


def load_bvh(
    path: str | os.PathLike[str],
    *,
    units: Units = None,
    axes: str | np.ndarray = "auto",
    landmarks: LandmarkMap = None,
    fps: float | None = None,
    name: str | None = None,
    actor: str = "",
) -> Clip:
    """Load a BVH file as a Clip of joint (and end-site) positions.

    Args:
        path: the .bvh file.
        units: a unit name (``"cm"``, ``"inch"``, ...) or metres per file unit
            (:func:`~humanpred.data.loaders.units.metres_per_unit`); default None: detected from the arm's
            length in the rest pose (centimetres when plausible, else the one unit that fits, with a warning
            that says so; ParseError naming the ``units`` that would fit when none does). An explicit value
            is used as given.
        axes: "auto", "y_up", "z_up" or a (3, 3) file-to-world matrix (see module docstring).
        landmarks: landmark -> joint name entries put over the naming scheme's
            (:mod:`~humanpred.data.loaders.landmark_map`: a dict, ``"wrist=RHand,..."`` or a file).
        fps: override the frame rate; default 1 / Frame Time from the file.
        name, actor: clip labels (default name: the file stem).

    ``channels`` holds the raw MOTION values (degrees, file units) named ``<joint>_<channel>``.
    ``landmarks`` follow the file's naming scheme (:func:`humanpred.data.loaders.names.naming_scheme`),
    with ``landmarks`` put over it. ``provenance`` records the scheme, the unit and the axes used.
    Raises ParseError naming file and line for malformed input, MissingDependencyError without bvhio.
    """
    try:
        import bvhio
    except ImportError:  # pragma: no cover - bvhio is a core dependency
        raise MissingDependencyError("load_bvh needs bvhio: pip install bvhio") from None
    scale = metres_per_unit(units)
    path = Path(path)
    lines, start = _read_lines(path)
    _check_header_lines(path, lines[:start])
    container = _read_header(bvhio, path, lines[:start])
    joints, ends = _with_header_names(lines[:start], *_skeleton(path, container.Root))
    names_j = [j[0] for j in joints]
    scheme, found = naming_scheme(names_j)
    landmarks_used = apply_landmarks(names_j + [e[0] for e in ends], found, landmarks, path)
    unit_how = "given"
    if scale is None:
        scale, unit_how = skeleton_units(path, joints, landmarks_used, scheme)
    rot, axes_how = skeleton_axes(path, axes, joints, landmarks_used)
    n_channels = sum(len(c) for _, _, _, c in joints)
    data = _read_motion(path, lines, start, n_channels, int(container.FrameCount))
    if fps is None:
        frame_time = float(container.FrameTime)
        if not frame_time > 0:
            raise ParseError(path, f"Frame Time must be positive, got {frame_time}", start)
        fps = 1.0 / frame_time
    names, positions, ch_names = _forward_kinematics(joints, ends, data)
    positions = positions * scale @ rot.T
    return Clip(
        positions=positions,
        joint_names=names,
        fps=fps,
        name=name or path.stem,
        actor=actor,
        source=str(path),
        channels=data,
        channel_names=ch_names,
        landmarks=landmarks_used,
        provenance={"format": "BVH", "scheme": scheme, "landmarks": dict(landmarks_used),
                    "landmarks_given": sorted(set(landmarks_used.items()) - set(found.items())),
                    "metres_per_unit": scale, "unit": unit_how, "axes": axes_how, "fps": float(fps)},
    )


def _read_lines(path: Path) -> tuple[list[str], int]:
    """The file's lines and the index (0-based) of its first motion line; ParseError for a missing, empty or
    headless file."""
    if not path.is_file():
        raise ParseError(path, "no such file")
    text = path.read_text(encoding="utf-8", errors="replace")
    if not text.strip():
        raise ParseError(path, "the file is empty", 1)
    lines = text.splitlines()
    if not any(ln.strip().startswith("Frame Time") for ln in lines):
        raise ParseError(
            path, "no 'Frame Time' line: the HIERARCHY/MOTION header is incomplete (truncated?)", len(lines)
        )
    return lines, _motion_start_line(lines)


def _skeleton(path: Path, root) -> tuple[list[_Joint], list[_End]]:
    """The joints of bvhio's hierarchy in depth-first order (parents first) and their End Sites."""
    joints: list[_Joint] = []
    ends: list[_End] = []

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

    walk(root, -1)
    return joints, ends


def _with_header_names(header: list[str], joints: list[_Joint], ends: list[_End]) -> tuple[list[_Joint], list[_End]]:
    """The joints and end sites named as the ROOT/JOINT lines write them: bvhio keeps only a name's first word,
    which merges names with spaces (3ds Max Biped's ``Bip01 R UpperArm``)."""
    names = [" ".join(t.split()[1:]) for t in header if t.split()[:1] in (["ROOT"], ["JOINT"])]
    if len(names) != len(joints):
        return joints, ends
    joints = [(nm, p, off, ch) for nm, (_, p, off, ch) in zip(names, joints, strict=True)]
    return joints, [(f"{joints[i][0]}_end", i, off) for _, i, off in ends]


def _read_motion(path: Path, lines: list[str], start: int, n_channels: int, n_frames: int) -> np.ndarray:
    """The MOTION values (n_frames, n_channels) from line ``start`` on; ParseError naming the line of a wrong
    value count or a non-numeric value, and for a frame count that differs from ``Frames:``."""
    rows = []
    for i in range(start, len(lines)):
        toks = lines[i].split()
        if not toks:
            continue
        if len(toks) != n_channels:
            raise ParseError(path, f"frame {len(rows)}: {len(toks)} values, the hierarchy has {n_channels} channels",
                             i + 1)
        try:
            rows.append([float(t) for t in toks])
        except ValueError:
            raise ParseError(path, f"frame {len(rows)}: non-numeric value", i + 1) from None
    if len(rows) != n_frames:
        raise ParseError(path, f"'Frames: {n_frames}' but {len(rows)} motion lines (truncated file?)", len(lines))
    if n_frames == 0:
        raise ParseError(path, "no frames", len(lines))
    return np.array(rows, dtype=np.float64)


def _forward_kinematics(joints: list[_Joint], ends: list[_End],
                        data: np.ndarray) -> tuple[list[str], np.ndarray, list[str]]:
    """BVH FK (module docstring): (joint and end-site names, positions (n_frames, n, 3) in file units and
    axes, channel names ``<joint>_<channel>``)."""
    n = data.shape[0]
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
    return names, np.stack(pos, axis=1), ch_names


def write_example_bvh(path: str | os.PathLike[str], metres_per_unit: float = 0.01, n_frames: int = 150,
                      fps: float = 120.0, *, names: Mapping[str, str] | None = None,
                      file_axes: np.ndarray | None = None) -> Path:
    """Write a BVH of :data:`bvh_names.CMU_EXAMPLE_BONES` (``metres_per_unit`` file units) whose right arm
    (``RightArm``, rotation about up) swings from the side to the front in 0.5 s (min-jerk) from frame 20,
    then holds: one reach. For tests and the fuzzing harness. Returns the path.

    Args:
        names: CMU joint name -> the name to write (another scheme's names; unnamed joints keep theirs).
        file_axes: (3, 3) signed permutation from the BVH convention (Y up, +X left, facing +Z) to the axes
            written (default identity); a determinant of -1 writes a mirrored (left-handed) file.
    """
    path = Path(path)
    rename = dict(names or {})
    axes_m = np.eye(3) if file_axes is None else np.asarray(file_axes, dtype=np.float64)
    children: dict[str | None, list[tuple]] = {}
    for bone in CMU_EXAMPLE_BONES:
        children.setdefault(bone[1], []).append(bone)
    lines, order = ["HIERARCHY"], []

    def emit(bone: tuple, depth: int) -> None:
        name, parent, off = bone
        pad = "  " * depth
        order.append(name)
        chans = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if parent is None else \
            "3 Zrotation Xrotation Yrotation"
        lines.extend([f"{pad}{'ROOT' if parent is None else 'JOINT'} {rename.get(name, name)}", f"{pad}{{",
                      f"{pad}  OFFSET " + " ".join(f"{v / metres_per_unit:.6f}" for v in axes_m @ np.array(off)),
                      f"{pad}  CHANNELS {chans}"])
        for child in children.get(name, []):
            emit(child, depth + 1)
        if name not in children:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 0 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(CMU_EXAMPLE_BONES[0], 0)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {1 / fps:.8f}"]
    s = np.clip((np.arange(n_frames) - 20) / (0.5 * fps), 0, 1)
    swing = 90 * (10 * s**3 - 15 * s**4 + 6 * s**5)  # degrees about up: from the side to the front
    # a rotation about e by t, written in axes P, is a rotation about P e by det(P) t
    up_file = axes_m @ np.array([0.0, 1.0, 0.0])
    k = int(np.argmax(np.abs(up_file)))
    sign = float(np.sign(up_file[k]) * np.sign(np.linalg.det(axes_m)))
    slot = {"Z": 0, "X": 1, "Y": 2}["XYZ"[k]]  # the channel order Zrotation Xrotation Yrotation
    hips = axes_m @ np.array(CMU_EXAMPLE_BONES[0][2]) / metres_per_unit
    for f in range(n_frames):
        vals: list[float] = []
        for name in order:
            if name == "Hips":
                vals += [*hips, 0.0, 0.0, 0.0]
            elif name == "RightArm":
                rot = [0.0, 0.0, 0.0]
                rot[slot] = sign * float(swing[f])
                vals += rot
            else:
                vals += [0.0, 0.0, 0.0]
        lines.append(" ".join(f"{v:.5f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")
    return path
