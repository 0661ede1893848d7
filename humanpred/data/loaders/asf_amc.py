"""Acclaim ASF (skeleton) / AMC (motion) files, e.g. HDM05 and CMU mocap, with forward kinematics.

FK (the Acclaim convention): every bone b has a rest direction ``d_b`` (unit, global at rest), a
length ``l_b`` and an ``axis`` (Euler angles, degrees, in the stated order) giving its local frame
``C_b``. With the AMC rotation ``M_b`` (the bone's dofs applied in the order listed by ``dof``), its
global rotation is ``G_b = G_parent C_b M_b C_b^-1`` and its tip is ``start_b + G_b d_b l_b``; a
bone starts at its parent's tip, the root's children at the root position. Euler angles of order
"XYZ" rotate about x first (``R = Rz Ry Rx``).

Joint names follow the HDM05 MATLAB parser, so the 31 joints compare one to one with its
``jointTrajectories``: ``"root"`` and, for every bone in depth-first order, its **tip** named
``"<parent>_@_<bone>"`` (e.g. the wrist centre, tip of bone ``rwrist``, is ``"rradius_@_rwrist"``).

Units and axes: ASF ``:units length L`` means file values / L are inches (the Acclaim / HDM05 / CMU
convention), so metres = value / L * 0.0254 (override with ``length_to_m``). ASF skeletons are Y up,
facing +Z, with +X to the actor's left; the clip's world (z up, x forward, y left) is
``world = (asf_z, asf_x, asf_y)``, a cyclic permutation (a proper rotation, handedness kept).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humanpred.data.clip import Y_UP_TO_WORLD, Clip
from humanpred.errors import ParseError

INCH_M = 0.0254
DEFAULT_FPS = 120.0
_ROT_DOFS = ("rx", "ry", "rz")
_TRANS_DOFS = ("tx", "ty", "tz")
# ASF (x, y, z) -> world (x forward, y left, z up) = (asf_z, asf_x, asf_y)
ASF_TO_WORLD = Y_UP_TO_WORLD

# HDM05 / CMU skeleton: canonical landmark -> joint name (bone tips, see module docstring)
HDM05_LANDMARKS = {
    "pelvis": "root",
    "thorax": "upperback_@_thorax",  # tip of thorax = start of lowerneck = base of the neck
    "shoulder": "thorax_@_rclavicle",  # tip of rclavicle = start of rhumerus
    "elbow": "rclavicle_@_rhumerus",  # tip of rhumerus
    "wrist": "rradius_@_rwrist",  # tip of rwrist = start of rhand
    "lhip": "root_@_lhipjoint",  # tip of lhipjoint = start of lfemur
    "rhip": "root_@_rhipjoint",
    "lshoulder": "thorax_@_lclavicle",
}


@dataclass
class Bone:
    """One ASF bone; ``direction`` (3,) unit, ``length`` in file units, ``axis`` degrees."""

    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dofs: list[str] = field(default_factory=list)
    line: int = 0


@dataclass
class Skeleton:
    """A parsed ASF file."""

    name: str
    bones: dict[str, Bone]
    children: dict[str, list[str]]
    root_order: list[str]
    root_axis_order: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    length_unit: float  # file value / length_unit = inches
    angle_unit: str  # "deg" or "rad"
    path: str = ""

    def dof_layout(self) -> dict[str, list[str]]:
        """Segment name -> its AMC channels in file order (root first)."""
        out = {"root": [d.lower() for d in self.root_order]}
        out.update({b.name: list(b.dofs) for b in self.bones.values() if b.dofs})
        return out

    def depth_first(self) -> list[tuple[str, str]]:
        """(parent, bone) pairs in depth-first order from the root, children in hierarchy order."""
        order: list[tuple[str, str]] = []
        stack = [("root", c) for c in reversed(self.children.get("root", []))]
        while stack:
            parent, bone = stack.pop()
            order.append((parent, bone))
            stack.extend((bone, c) for c in reversed(self.children.get(bone, [])))
        return order

    def joint_names(self) -> list[str]:
        return ["root"] + [f"{p}_@_{b}" for p, b in self.depth_first()]


# ---- parsing -------------------------------------------------------------------------------------
def _read_lines(path: Path) -> list[str]:
    if not path.is_file():
        raise ParseError(path, "no such file")
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise ParseError(path, f"cannot read the file ({exc})") from None
    if not text.strip():
        raise ParseError(path, "the file is empty", 1)
    return text.splitlines()


def _floats(path: Path, lineno: int, tokens: list[str], n: int | None, what: str) -> np.ndarray:
    if n is not None and len(tokens) != n:
        raise ParseError(path, f"{what}: expected {n} numbers, got {len(tokens)} ({' '.join(tokens)!r})", lineno)
    try:
        vals = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise ParseError(path, f"{what}: non-numeric value in {' '.join(tokens)!r}", lineno) from None
    if not np.all(np.isfinite(vals)):
        raise ParseError(path, f"{what}: non-finite value in {' '.join(tokens)!r}", lineno)
    return vals


def _axis_order(path: Path, lineno: int, token: str) -> str:
    order = token.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ParseError(path, f"axis order {token!r} is not a permutation of XYZ", lineno)
    return order


def parse_asf(path: str | os.PathLike[str]) -> Skeleton:
    """Parse an ASF skeleton file. Raises ParseError (file and line) on malformed input."""
    path = Path(path)
    lines = _read_lines(path)
    name = path.stem
    length_unit, angle_unit = 1.0, "deg"
    root_order = ["tx", "ty", "tz", "rx", "ry", "rz"]
    root_axis_order = "XYZ"
    root_pos = np.zeros(3)
    root_ori = np.zeros(3)
    bones: dict[str, Bone] = {}
    children: dict[str, list[str]] = {}
    section = ""
    bone: dict | None = None
    seen_bonedata = seen_hierarchy = False
    in_limits = False

    for lineno, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith(":"):
            if bone is not None:
                raise ParseError(
                    path, f"section {line.split()[0]!r} starts inside a bone block (missing 'end')", lineno
                )
            tokens = line.split()
            section = tokens[0][1:].lower()
            if section == "name" and len(tokens) > 1:
                name = tokens[1]
            elif section == "bonedata":
                seen_bonedata = True
            elif section == "hierarchy":
                seen_hierarchy = True
            continue
        tokens = line.split()
        key = tokens[0].lower()
        if section == "units":
            if key == "length":
                length_unit = float(_floats(path, lineno, tokens[1:], 1, "units length")[0])
                if length_unit <= 0:
                    raise ParseError(path, "units length must be positive", lineno)
            elif key == "angle":
                if len(tokens) != 2 or tokens[1].lower() not in ("deg", "rad"):
                    raise ParseError(path, f"units angle must be 'deg' or 'rad', got {line!r}", lineno)
                angle_unit = tokens[1].lower()
        elif section == "root":
            if key == "order":
                root_order = [t.lower() for t in tokens[1:]]
                bad = [t for t in root_order if t not in _ROT_DOFS + _TRANS_DOFS]
                if bad or len(set(root_order)) != len(root_order):
                    raise ParseError(
                        path, f"root order {' '.join(tokens[1:])!r} is not a set of TX TY TZ RX RY RZ", lineno
                    )
            elif key == "axis":
                if len(tokens) != 2:
                    raise ParseError(path, f"root axis: expected one token like XYZ, got {line!r}", lineno)
                root_axis_order = _axis_order(path, lineno, tokens[1])
            elif key == "position":
                root_pos = _floats(path, lineno, tokens[1:], 3, "root position")
            elif key == "orientation":
                root_ori = _floats(path, lineno, tokens[1:], 3, "root orientation")
        elif section == "bonedata":
            if key == "begin":
                if bone is not None:
                    raise ParseError(path, "'begin' inside a bone block (missing 'end')", lineno)
                bone = {"line": lineno, "dofs": []}
                in_limits = False
                continue
            if bone is None:
                raise ParseError(path, f"{tokens[0]!r} outside a begin/end bone block", lineno)
            if key == "end":
                bones_add = _finish_bone(path, bone)
                if bones_add.name in bones or bones_add.name == "root":
                    raise ParseError(path, f"bone {bones_add.name!r} defined twice", bone["line"])
                bones[bones_add.name] = bones_add
                bone = None
                continue
            if key == "limits":
                in_limits = True
            elif in_limits and tokens[0].startswith("("):
                pass  # continuation of limits
            else:
                in_limits = False
                if key == "name":
                    if len(tokens) != 2:
                        raise ParseError(path, f"bone name: expected one token, got {line!r}", lineno)
                    bone["name"] = tokens[1]
                elif key == "direction":
                    bone["direction"] = _floats(path, lineno, tokens[1:], 3, "bone direction")
                elif key == "length":
                    bone["length"] = float(_floats(path, lineno, tokens[1:], 1, "bone length")[0])
                    bone["length_line"] = lineno
                elif key == "axis":
                    if len(tokens) != 5:
                        raise ParseError(path, f"bone axis: expected 3 angles and an order, got {line!r}", lineno)
                    bone["axis"] = _floats(path, lineno, tokens[1:4], 3, "bone axis")
                    bone["axis_order"] = _axis_order(path, lineno, tokens[4])
                elif key == "dof":
                    dofs = [t.lower() for t in tokens[1:]]
                    bad = [t for t in dofs if t not in _ROT_DOFS]
                    if bad or len(set(dofs)) != len(dofs) or not dofs:
                        raise ParseError(
                            path,
                            f"dof {' '.join(tokens[1:])!r}: only distinct rx ry rz are supported for bones",
                            lineno,
                        )
                    bone["dofs"] = dofs
                # id, bodymass, cofmass, ...: ignored
        elif section == "hierarchy":
            if key in ("begin", "end"):
                continue
            parent, kids = tokens[0], tokens[1:]
            if parent != "root" and parent not in bones:
                raise ParseError(path, f"hierarchy names unknown bone {parent!r}", lineno)
            for k in kids:
                if k not in bones:
                    raise ParseError(path, f"hierarchy names unknown bone {k!r}", lineno)
            children.setdefault(parent, []).extend(kids)
    if bone is not None:
        raise ParseError(path, "file ends inside a bone block (truncated?)", bone["line"])
    if not seen_bonedata or not bones:
        raise ParseError(path, "no :bonedata section with bones; not an ASF file?", len(lines))
    if not seen_hierarchy or "root" not in children:
        raise ParseError(path, "no :hierarchy section starting at root (truncated?)", len(lines))
    # every bone reachable exactly once
    reached: list[str] = []
    stack = list(children.get("root", []))
    while stack:
        b = stack.pop()
        reached.append(b)
        if len(reached) > len(bones):
            raise ParseError(path, "the hierarchy has a cycle or a bone with two parents", len(lines))
        stack.extend(children.get(b, []))
    if len(set(reached)) != len(reached):
        raise ParseError(path, "the hierarchy lists a bone under two parents", len(lines))
    missing = sorted(set(bones) - set(reached))
    if missing:
        raise ParseError(path, f"bones not in the hierarchy: {', '.join(missing)}", len(lines))
    return Skeleton(
        name=name,
        bones=bones,
        children=children,
        root_order=root_order,
        root_axis_order=root_axis_order,
        root_position=root_pos,
        root_orientation=root_ori,
        length_unit=length_unit,
        angle_unit=angle_unit,
        path=str(path),
    )


def _finish_bone(path: Path, b: dict) -> Bone:
    for key in ("name", "direction", "length"):
        if key not in b:
            raise ParseError(path, f"bone block without {key!r}", b["line"])
    d = b["direction"]
    norm = float(np.linalg.norm(d))
    if b["length"] < 0:
        raise ParseError(path, f"bone {b['name']!r} has a negative length ({b['length']:g}); bone lengths are "
                         ">= 0 (the direction gives the way it points)", b.get("length_line", b["line"]))
    if b["length"] != 0 and norm == 0:
        raise ParseError(path, f"bone {b['name']!r} has a zero direction", b["line"])
    return Bone(
        name=b["name"],
        direction=d / norm if norm > 0 else d,
        length=b["length"],
        axis=b.get("axis", np.zeros(3)),
        axis_order=b.get("axis_order", "XYZ"),
        dofs=b["dofs"],
        line=b["line"],
    )


@dataclass
class Motion:
    """A parsed AMC file: per segment, (n_frames, n_dofs) values as in the file (degrees or radians)."""

    values: dict[str, np.ndarray]
    n_frames: int
    angle_unit: str
    path: str = ""


_INT_RE = re.compile(r"^\d+$")


def parse_amc(path: str | os.PathLike[str], skeleton: Skeleton) -> Motion:
    """Parse an AMC motion file against ``skeleton``.

    Every frame must give every segment that has dofs (``:FULLY-SPECIFIED``) with the skeleton's
    number of values. Raises ParseError (file and line) on an unknown bone, a wrong value count, a
    non-numeric value, a missing segment, an empty or truncated file.
    """
    path = Path(path)
    lines = _read_lines(path)
    layout = skeleton.dof_layout()
    angle_unit = skeleton.angle_unit
    frames: list[dict[str, list[float]]] = []
    frame_lines: list[int] = []
    current: dict[str, list[float]] | None = None

    def close_frame(lineno: int) -> None:
        if current is None:
            return
        missing = [s for s in layout if s not in current]
        if missing:
            raise ParseError(
                path,
                f"frame {len(frames)} (from line {frame_lines[-1]}) lacks {', '.join(missing)} (truncated?)",
                lineno,
            )
        frames.append(current)

    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith(":"):
            if frames or current is not None:
                raise ParseError(path, f"header keyword {line!r} after the first frame", lineno)
            kw = line.upper()
            if kw.startswith(":DEG"):
                angle_unit = "deg"
            elif kw.startswith(":RAD"):
                angle_unit = "rad"
            continue
        tokens = line.split()
        if len(tokens) == 1 and _INT_RE.match(tokens[0]):
            close_frame(lineno)
            current = {}
            frame_lines.append(lineno)
            continue
        if current is None:
            raise ParseError(path, f"{tokens[0]!r} before the first frame number", lineno)
        seg = tokens[0]
        if seg not in layout:
            if seg in skeleton.bones:
                raise ParseError(path, f"bone {seg!r} has no dofs in the skeleton but has values here", lineno)
            raise ParseError(path, f"unknown bone {seg!r} (not in {skeleton.path or 'the skeleton'})", lineno)
        if seg in current:
            raise ParseError(path, f"bone {seg!r} given twice in one frame", lineno)
        current[seg] = list(_floats(path, lineno, tokens[1:], len(layout[seg]), f"bone {seg!r}"))
    close_frame(len(lines))
    if not frames:
        raise ParseError(path, "no frames (empty or truncated AMC file)", len(lines))
    values = {
        seg: np.array([f[seg] for f in frames], dtype=np.float64).reshape(len(frames), len(dofs))
        for seg, dofs in layout.items()
    }
    return Motion(values=values, n_frames=len(frames), angle_unit=angle_unit, path=str(path))


# ---- forward kinematics --------------------------------------------------------------------------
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
        if d in _TRANS_DOFS:
            trans[:, _TRANS_DOFS.index(d)] += root_vals[:, j]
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


# ---- the loader ----------------------------------------------------------------------------------
_HDM05_RE = re.compile(r"^HDM_([a-z]+)_", re.IGNORECASE)
_FPS_RE = re.compile(r"_(\d+(?:\.\d+)?)$")


def actor_from_name(stem: str) -> str:
    """HDM05 actor code from a file stem: 'HDM_bd_grabHighR_001_120' -> 'bd' ('' if none)."""
    m = _HDM05_RE.match(stem)
    return m.group(1).lower() if m else ""


def fps_from_name(stem: str) -> float | None:
    """Frame rate from a trailing '_<fps>' in the stem ('..._120' -> 120.0), else None."""
    m = _FPS_RE.search(stem)
    if m:
        v = float(m.group(1))
        if 10 <= v <= 2000:
            return v
    return None


def _check_same_actor(asf_path: Path, amc_path: Path) -> None:
    """Refuse an HDM05 AMC of one actor with the skeleton of another (``HDM_bd.asf`` for ``HDM_mm_...``)."""
    motion_actor = actor_from_name(amc_path.stem)
    skeleton_actor = actor_from_name(asf_path.stem + "_")  # HDM_bd.asf -> bd
    if motion_actor and skeleton_actor and skeleton_actor != motion_actor:
        raise ParseError(amc_path, f"is a motion of actor {motion_actor!r} but the skeleton found is {asf_path.name} "
                         f"(actor {skeleton_actor!r}): bone lengths differ between actors; put HDM_{motion_actor}.asf "
                         "beside the AMC file (or in ../asf)")


def load_asf_amc(
    asf_path: str | os.PathLike[str],
    amc_path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    length_to_m: float | None = None,
    actor: str | None = None,
) -> Clip:
    """Load an ASF skeleton + AMC motion as a :class:`Clip` of the skeleton's joint positions.

    Args:
        asf_path, amc_path: the files (read as latin-1).
        fps: frame rate in Hz; default: from a ``_<fps>`` suffix of the AMC name (HDM05
            ``*_120.amc``), else 120 Hz (HDM05 and CMU). An explicit value always wins.
        length_to_m: metres per file length unit; default ``0.0254 / units_length`` (Acclaim inches).
        actor: subject label; default from an HDM05 name ``HDM_<actor>_...``, else the ASF stem.

    Returns a Clip with 1 + n_bones joints named as the HDM05 parser names them (see module
    docstring), ``channels`` the AMC values (degrees as in the file) named ``<segment>_<dof>``, and
    HDM05/CMU ``landmarks`` where the skeleton has those bones.
    """
    _check_same_actor(Path(asf_path), Path(amc_path))
    skel = parse_asf(asf_path)
    motion = parse_amc(amc_path, skel)
    pos, names = forward_kinematics(skel, motion)
    scale = length_to_m if length_to_m is not None else INCH_M / skel.length_unit
    pos = (pos * scale) @ ASF_TO_WORLD.T
    stem = Path(amc_path).stem
    if fps is None:
        fps = fps_from_name(stem) or DEFAULT_FPS
    if actor is None:
        actor = actor_from_name(stem) or actor_from_name(Path(asf_path).stem) or Path(asf_path).stem
    layout = skel.dof_layout()
    channels = np.concatenate([motion.values[s] for s in layout], axis=1)
    channel_names = [f"{s}_{d}" for s, dofs in layout.items() for d in dofs]
    landmarks = {k: v for k, v in HDM05_LANDMARKS.items() if v in names}
    return Clip(
        positions=pos,
        joint_names=names,
        fps=fps,
        name=stem,
        actor=actor,
        source=str(amc_path),
        channels=channels,
        channel_names=channel_names,
        landmarks=landmarks,
    )
