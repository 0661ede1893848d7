"""Acclaim ASF skeleton files (HDM05, CMU): bones, their rest directions, lengths and axes, and the parser.

See :mod:`humanpred.data.loaders.asf_amc` for the conventions (units, axes, joint names) and the loader.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humanpred.errors import ParseError

_ROT_DOFS = ("rx", "ry", "rz")
_TRANS_DOFS = ("tx", "ty", "tz")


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


