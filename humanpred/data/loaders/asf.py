"""Acclaim ASF skeleton files (HDM05, CMU): bones, their rest directions, lengths and axes, and the parser.

See :mod:`humanpred.data.loaders.asf_amc` for the conventions (units, axes, joint names) and the loader.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humanpred.errors import ParseError

#: the dofs of the AMC channels: rotations (bones and root) and translations (root only)
ROT_DOFS = ("rx", "ry", "rz")
TRANS_DOFS = ("tx", "ty", "tz")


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
def read_text_lines(path: Path) -> list[str]:
    """The lines of an ASF/AMC file (latin-1, as HDM05 writes them); ParseError if missing, unreadable or empty."""
    if not path.is_file():
        raise ParseError(path, "no such file")
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise ParseError(path, f"cannot read the file ({exc})") from None
    if not text.strip():
        raise ParseError(path, "the file is empty", 1)
    return text.splitlines()


def parse_floats(path: Path, lineno: int, tokens: list[str], n: int | None, what: str) -> np.ndarray:
    """``tokens`` as (n,) finite float64 numbers; ParseError naming ``what`` and the line otherwise."""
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


@dataclass
class _AsfState:
    """What parse_asf has read so far; each section's lines update it."""

    path: Path
    name: str
    length_unit: float = 1.0
    angle_unit: str = "deg"
    root_order: list[str] = field(default_factory=lambda: ["tx", "ty", "tz", "rx", "ry", "rz"])
    root_axis_order: str = "XYZ"
    root_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    root_orientation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bones: dict[str, Bone] = field(default_factory=dict)
    children: dict[str, list[str]] = field(default_factory=dict)
    bone: dict | None = None  # the open begin/end block of :bonedata
    in_limits: bool = False
    sections: set[str] = field(default_factory=set)


def parse_asf(path: str | os.PathLike[str]) -> Skeleton:
    """Parse an ASF skeleton file. Raises ParseError (file and line) on malformed input."""
    path = Path(path)
    lines = read_text_lines(path)
    st = _AsfState(path=path, name=path.stem)
    section = ""
    readers = {"units": _units_line, "root": _root_line, "bonedata": _bonedata_line, "hierarchy": _hierarchy_line}
    for lineno, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if line.startswith(":"):
            if st.bone is not None:
                raise ParseError(path, f"section {tokens[0]!r} starts inside a bone block (missing 'end')", lineno)
            section = tokens[0][1:].lower()
            st.sections.add(section)
            if section == "name" and len(tokens) > 1:
                st.name = tokens[1]
            continue
        if section in readers:
            readers[section](st, tokens, line, lineno)
    _check_complete(st, len(lines))
    return Skeleton(
        name=st.name,
        bones=st.bones,
        children=st.children,
        root_order=st.root_order,
        root_axis_order=st.root_axis_order,
        root_position=st.root_position,
        root_orientation=st.root_orientation,
        length_unit=st.length_unit,
        angle_unit=st.angle_unit,
        path=str(path),
    )


def _units_line(st: _AsfState, tokens: list[str], line: str, lineno: int) -> None:
    """``:units``: ``length L`` (file value / L = inches) and ``angle deg|rad``."""
    key = tokens[0].lower()
    if key == "length":
        st.length_unit = float(parse_floats(st.path, lineno, tokens[1:], 1, "units length")[0])
        if st.length_unit <= 0:
            raise ParseError(st.path, "units length must be positive", lineno)
    elif key == "angle":
        if len(tokens) != 2 or tokens[1].lower() not in ("deg", "rad"):
            raise ParseError(st.path, f"units angle must be 'deg' or 'rad', got {line!r}", lineno)
        st.angle_unit = tokens[1].lower()


def _root_line(st: _AsfState, tokens: list[str], line: str, lineno: int) -> None:
    """``:root``: the AMC order of its dofs, its axis order, rest position and orientation."""
    key, path = tokens[0].lower(), st.path
    if key == "order":
        st.root_order = [t.lower() for t in tokens[1:]]
        bad = [t for t in st.root_order if t not in ROT_DOFS + TRANS_DOFS]
        if bad or len(set(st.root_order)) != len(st.root_order):
            raise ParseError(path, f"root order {' '.join(tokens[1:])!r} is not a set of TX TY TZ RX RY RZ", lineno)
    elif key == "axis":
        if len(tokens) != 2:
            raise ParseError(path, f"root axis: expected one token like XYZ, got {line!r}", lineno)
        st.root_axis_order = _axis_order(path, lineno, tokens[1])
    elif key == "position":
        st.root_position = parse_floats(path, lineno, tokens[1:], 3, "root position")
    elif key == "orientation":
        st.root_orientation = parse_floats(path, lineno, tokens[1:], 3, "root orientation")


def _bonedata_line(st: _AsfState, tokens: list[str], line: str, lineno: int) -> None:
    """``:bonedata``: ``begin`` ... ``end`` blocks of one bone each; ``limits`` (and its continuation lines),
    ``id``, ``bodymass`` and the like are skipped."""
    key, path = tokens[0].lower(), st.path
    if key == "begin":
        if st.bone is not None:
            raise ParseError(path, "'begin' inside a bone block (missing 'end')", lineno)
        st.bone, st.in_limits = {"line": lineno, "dofs": []}, False
        return
    bone = st.bone
    if bone is None:
        raise ParseError(path, f"{tokens[0]!r} outside a begin/end bone block", lineno)
    if key == "end":
        finished = _finish_bone(path, bone)
        if finished.name in st.bones or finished.name == "root":
            raise ParseError(path, f"bone {finished.name!r} defined twice", bone["line"])
        st.bones[finished.name] = finished
        st.bone = None
        return
    if key == "limits" or (st.in_limits and tokens[0].startswith("(")):
        st.in_limits = True
        return
    st.in_limits = False
    if key == "name":
        if len(tokens) != 2:
            raise ParseError(path, f"bone name: expected one token, got {line!r}", lineno)
        bone["name"] = tokens[1]
    elif key == "direction":
        bone["direction"] = parse_floats(path, lineno, tokens[1:], 3, "bone direction")
    elif key == "length":
        bone["length"] = float(parse_floats(path, lineno, tokens[1:], 1, "bone length")[0])
        bone["length_line"] = lineno
    elif key == "axis":
        if len(tokens) != 5:
            raise ParseError(path, f"bone axis: expected 3 angles and an order, got {line!r}", lineno)
        bone["axis"] = parse_floats(path, lineno, tokens[1:4], 3, "bone axis")
        bone["axis_order"] = _axis_order(path, lineno, tokens[4])
    elif key == "dof":
        dofs = [t.lower() for t in tokens[1:]]
        if not dofs or any(t not in ROT_DOFS for t in dofs) or len(set(dofs)) != len(dofs):
            raise ParseError(path, f"dof {' '.join(tokens[1:])!r}: only distinct rx ry rz are supported for bones",
                             lineno)
        bone["dofs"] = dofs


def _hierarchy_line(st: _AsfState, tokens: list[str], line: str, lineno: int) -> None:
    """``:hierarchy``: ``parent child child ...`` lines between ``begin`` and ``end``."""
    if tokens[0].lower() in ("begin", "end"):
        return
    parent, kids = tokens[0], tokens[1:]
    for b in ([] if parent == "root" else [parent]) + kids:
        if b not in st.bones:
            raise ParseError(st.path, f"hierarchy names unknown bone {b!r}", lineno)
    st.children.setdefault(parent, []).extend(kids)


def _check_complete(st: _AsfState, n_lines: int) -> None:
    """ParseError unless the file closed its last bone block, has bones and a hierarchy from the root, and
    the hierarchy reaches every bone exactly once."""
    path = st.path
    if st.bone is not None:
        raise ParseError(path, "file ends inside a bone block (truncated?)", st.bone["line"])
    if "bonedata" not in st.sections or not st.bones:
        raise ParseError(path, "no :bonedata section with bones; not an ASF file?", n_lines)
    if "hierarchy" not in st.sections or "root" not in st.children:
        raise ParseError(path, "no :hierarchy section starting at root (truncated?)", n_lines)
    reached: list[str] = []
    stack = list(st.children.get("root", []))
    while stack:
        b = stack.pop()
        reached.append(b)
        if len(reached) > len(st.bones):
            raise ParseError(path, "the hierarchy has a cycle or a bone with two parents", n_lines)
        stack.extend(st.children.get(b, []))
    if len(set(reached)) != len(reached):
        raise ParseError(path, "the hierarchy lists a bone under two parents", n_lines)
    missing = sorted(set(st.bones) - set(reached))
    if missing:
        raise ParseError(path, f"bones not in the hierarchy: {', '.join(missing)}", n_lines)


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


