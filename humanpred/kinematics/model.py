"""The human upper-body model in Pinocchio: named frames, forward kinematics, frame Jacobians.

:class:`HumanModel` wraps the bundled URDF ``models/upper_body.urdf`` (17 DOF = 12 revolute +
5 prismatic joints, the paper's "12 joint angles and 5 translations"; joint table in
``models/README.md``). Its world is the *reach frame*: z up, x forward, y left; at
q = :meth:`HumanModel.neutral` (all zeros) the person stands with both arms hanging, pelvis at the origin
facing +x.

This module is a leaf: it imports nothing of humanpred but :mod:`humanpred.errors` and :mod:`humanpred._validation`.

:class:`FrameKinematics` (from :meth:`HumanModel.frame_kinematics`) evaluates a fixed set of frames'
positions and position Jacobians (optionally of some columns only) for the IK's inner loop.

Example:
    >>> m = HumanModel.load()
    >>> q = m.neutral()
    >>> m.frame_position("wrist", q)          # (3,) metres, reach frame
    >>> m.frame_jacobian("wrist", q)          # (3, 17), d position / dq, LOCAL_WORLD_ALIGNED
"""

from __future__ import annotations

import importlib.resources
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from humanpred._validation import as_float_array
from humanpred.errors import InputError, ModelFileError, ModelStructureError, ParseError, UnknownNameError

__all__ = ["HumanModel", "FrameKinematics", "REQUIRED_FRAMES", "ARM_FRAMES", "EXPECTED_NQ", "default_urdf_path"]

#: Frames other code relies on (DESIGN.md) plus the thorax IK target.
REQUIRED_FRAMES = ("pelvis", "thorax", "shoulder", "elbow", "wrist")
#: The joint centres of the paper's "arm" representation, in its order.
ARM_FRAMES = ("shoulder", "elbow", "wrist")
#: 12 revolute + 5 prismatic joints.
EXPECTED_NQ = 17
EXPECTED_REVOLUTE = 12
EXPECTED_PRISMATIC = 5
#: The two prismatic segment-length joints (offsets in metres from the default lengths).
LENGTH_JOINTS = ("upper_arm_length_r", "forearm_length_r")


URDF_NAME = "upper_body.urdf"


def default_urdf_path() -> Path:
    """Path of the bundled ``upper_body.urdf``.

    The one copy lives in the repository's top-level ``models/`` and is installed as the package data
    ``humanpred.models`` (pyproject.toml maps it); in a source checkout that is not installed, the
    repository's ``models/`` is used directly.
    """
    try:
        resource = importlib.resources.files("humanpred.models").joinpath(URDF_NAME)
        path = Path(str(resource))
        if path.is_file():
            return path
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parents[2] / "models" / URDF_NAME


def _joint_kind(joint: pin.JointModel) -> str:
    name = joint.shortname()
    if "Prismatic" in name or name.startswith("JointModelP"):
        return "prismatic"
    if "Revolute" in name or name.startswith("JointModelR"):
        return "revolute"
    return name


class HumanModel:
    """The upper-body URDF in Pinocchio (model and data kept apart).

    Attributes:
        urdf_path: the URDF file.
        model, data: ``pinocchio.Model`` and its ``pinocchio.Data`` (workspace of this object).
        nq: number of generalised coordinates (17).
        joint_names: URDF joint names in the order of q.
        joint_types: "revolute" or "prismatic" per coordinate.
        lower, upper: (nq,) joint limits (rad for revolute, m for prismatic).
        frame_names: all Pinocchio frame names (links and joints of the URDF).
    """

    def __init__(self, model: pin.Model, urdf_path: Path, *, check: bool = True) -> None:
        self.model = model
        self.data = model.createData()
        self.urdf_path = Path(urdf_path)
        self.frame_names: list[str] = [f.name for f in model.frames]
        self._frame_ids: dict[str, int] = {}
        for i, f in enumerate(model.frames):
            # a link (BODY) frame wins over a joint frame of the same name
            if f.name not in self._frame_ids or f.type == pin.FrameType.BODY:
                self._frame_ids[f.name] = i
        joints = list(model.joints)[1:]
        self.joint_names: list[str] = list(model.names)[1:]
        self.joint_types: list[str] = [_joint_kind(j) for j in joints]
        if check:
            self._check_structure(joints)
        self.nq = int(model.nq)
        self._idx_q: dict[str, int] = {n: int(j.idx_q) for n, j in zip(self.joint_names, joints, strict=True)}
        self.lower = np.array(model.lowerPositionLimit, dtype=np.float64)
        self.upper = np.array(model.upperPositionLimit, dtype=np.float64)
        self._pelvis_id = self._frame_ids.get("pelvis")
        self._kinematics: dict[tuple[tuple[int, ...], tuple[int, ...] | None], FrameKinematics] = {}

    def copy(self) -> HumanModel:
        """A model sharing this one's (read-only) Pinocchio model with its own ``pinocchio.Data``, i.e. its own
        kinematics buffers: what a second thread evaluating kinematics at the same time needs (Pinocchio's
        functions write into the Data they are given)."""
        return HumanModel(self.model, self.urdf_path, check=False)

    # ---- construction -----------------------------------------------------------------------
    @classmethod
    def load(cls, urdf_path: str | os.PathLike[str] | None = None) -> HumanModel:
        """Load a URDF (default: the bundled upper-body model) and check it is the expected model.

        Raises:
            ModelFileError: the file does not exist.
            ParseError: the file is not a URDF Pinocchio can read.
            ModelStructureError: frames pelvis/thorax/shoulder/elbow/wrist missing, or not 17 DOF
                (12 revolute + 5 prismatic, one coordinate each).
        """
        path = default_urdf_path() if urdf_path is None else Path(urdf_path)
        if not path.is_file():
            raise ModelFileError(f"{path}: no such URDF file (omit urdf_path to use the bundled model)")
        try:
            text = path.read_text(encoding="utf-8")
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError, UnicodeDecodeError) as exc:
            raise ParseError(path, f"not a readable URDF ({type(exc).__name__}: {exc})") from None
        return cls(model, path)

    def _check_structure(self, joints: list[pin.JointModel]) -> None:
        problems: list[str] = []
        missing = [f for f in REQUIRED_FRAMES if f not in self._frame_ids]
        if missing:
            problems.append(f"missing frames {missing} (links named {list(REQUIRED_FRAMES)} are required)")
        n_rev = sum(t == "revolute" for t in self.joint_types)
        n_pri = sum(t == "prismatic" for t in self.joint_types)
        multi = [n for n, j in zip(self.joint_names, joints, strict=True) if j.nq != 1]
        if self.model.nq != EXPECTED_NQ or n_rev != EXPECTED_REVOLUTE or n_pri != EXPECTED_PRISMATIC or multi:
            problems.append(
                f"has {self.model.nq} DOF ({n_rev} revolute, {n_pri} prismatic"
                + (f", multi-DOF joints {multi}" if multi else "")
                + f"); expected {EXPECTED_NQ} = {EXPECTED_REVOLUTE} revolute + {EXPECTED_PRISMATIC} prismatic"
            )
        missing_len = [j for j in LENGTH_JOINTS if j not in self.joint_names]
        if missing_len and not problems:
            problems.append(f"missing segment-length joints {missing_len}")
        if problems:
            raise ModelStructureError(
                f"{self.urdf_path}: not the humanpred upper-body model: " + "; ".join(problems)
                + " (use the bundled models/upper_body.urdf as a template)"
            )

    # ---- names and coordinates ----------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        """(nq,) rest posture: standing, arms hanging, pelvis at the origin, default segment lengths."""
        return np.zeros(self.nq)

    def joint_index(self, name: str) -> int:
        """Index in q of the joint ``name``; UnknownNameError lists the joint names."""
        try:
            return self._idx_q[name]
        except KeyError:
            raise UnknownNameError("joint", name, self.joint_names) from None

    def frame_id(self, frame: str) -> int:
        """Pinocchio frame id of ``frame``; UnknownNameError lists the frame names."""
        try:
            return self._frame_ids[frame]
        except (KeyError, TypeError):
            raise UnknownNameError("frame", str(frame), self.frame_names) from None

    @property
    def length_indices(self) -> list[int]:
        """Indices in q of the two segment-length joints (upper arm, forearm)."""
        return [self.joint_index(n) for n in LENGTH_JOINTS]

    def default_segment_lengths(self) -> dict[str, float]:
        """Segment lengths (m) at zero length offset: shoulder-elbow and elbow-wrist distances (computed once:
        they are fixed by the URDF; the IK of a stream asks for them at every calibration frame)."""
        if getattr(self, "_default_lengths", None) is None:
            q = self.neutral()
            s, e, w = (self.frame_position(f, q) for f in ARM_FRAMES)
            self._default_lengths = (float(np.linalg.norm(e - s)), float(np.linalg.norm(w - e)))
        upper, fore = self._default_lengths
        return {"upper_arm": upper, "forearm": fore}

    def segment_lengths(self, q: np.ndarray) -> dict[str, float]:
        """Segment lengths (m) at configuration q (default length + offset)."""
        q = self._check_q(q)
        d = self.default_segment_lengths()
        iu, if_ = self.length_indices
        return {"upper_arm": d["upper_arm"] + float(q[iu]), "forearm": d["forearm"] + float(q[if_])}

    def clip_to_limits(self, q: np.ndarray) -> np.ndarray:
        """q clipped into [lower, upper]."""
        return np.clip(np.asarray(q, dtype=np.float64), self.lower, self.upper)

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = as_float_array("q", q, 1, f"({self.nq},) in the order of joint_names")
        if q.shape != (self.nq,):
            raise InputError(f"q has shape {q.shape}; expected ({self.nq},) in the order of joint_names")
        return q

    def _check_traj(self, Q: np.ndarray) -> np.ndarray:
        Q = as_float_array("Q", Q, (1, 2), f"(n_frames, {self.nq})")  # NaN message: "first at index (frame, j)"
        if Q.ndim == 1 and Q.shape == (self.nq,):
            Q = Q[None]
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise InputError(f"Q has shape {Q.shape}; expected (n_frames, {self.nq})")
        return Q

    # ---- kinematics ---------------------------------------------------------------------------
    def frame_position(self, frame: str, q: np.ndarray) -> np.ndarray:
        """(3,) position of ``frame`` in the world (reach frame) at configuration q (nq,)."""
        fid = self.frame_id(frame)
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return np.array(pin.updateFramePlacement(self.model, self.data, fid).translation)

    def frame_placement(self, frame: str, q: np.ndarray) -> np.ndarray:
        """(4, 4) homogeneous transform of ``frame`` in the world at configuration q."""
        fid = self.frame_id(frame)
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return np.array(pin.updateFramePlacement(self.model, self.data, fid).homogeneous)

    def frame_jacobian(self, frame: str, q: np.ndarray) -> np.ndarray:
        """(3, nq) d(frame position in world)/dq at q: the linear rows of the LOCAL_WORLD_ALIGNED Jacobian."""
        fid = self.frame_id(frame)
        q = self._check_q(q)
        J = pin.computeFrameJacobian(self.model, self.data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array(J[:3])

    def positions_and_jacobians(
        self, frames: Sequence[str], q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions (k, 3) and position Jacobians (k, 3, nq) of k frames at q, in one kinematics pass."""
        return self.positions_and_jacobians_at_ids(self.frame_ids(frames), self._check_q(q))

    def frame_ids(self, frames: Sequence[str]) -> list[int]:
        """Pinocchio frame ids of ``frames`` (checked once, for the unchecked ``*_at_ids`` inner-loop calls)."""
        return [self.frame_id(f) for f in frames]

    def check_q(self, q: np.ndarray) -> np.ndarray:
        """q as a finite float64 (nq,) vector, else InputError."""
        return self._check_q(q)

    def frame_kinematics(self, ids: Sequence[int], columns: Sequence[int] | None = None) -> FrameKinematics:
        """A :class:`FrameKinematics` for frame ids (from :meth:`frame_ids`) and Jacobian ``columns`` (indices
        in q; default all): the preallocated inner-loop evaluator behind :meth:`positions_and_jacobians_at_ids`
        and :meth:`positions_at_ids`. Kept per (ids, columns) on this model, so asking again is cheap."""
        key = (tuple(ids), None if columns is None else tuple(columns))
        fk = self._kinematics.get(key)
        if fk is None:
            if len(self._kinematics) >= 256:  # bounded: ids subsets (NaN masks) and column sets are few in practice
                self._kinematics.clear()
            fk = self._kinematics[key] = FrameKinematics(self, ids, columns)
        return fk

    def positions_and_jacobians_at_ids(self, ids: Sequence[int], q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (k, 3) and position Jacobians (k, 3, nq) (LOCAL_WORLD_ALIGNED) of frame ids at q.

        No input checks: for IK and tracking inner loops; ``ids`` from :meth:`frame_ids`, q a finite (nq,)
        float64 vector (e.g. from :meth:`check_q`). Use :meth:`positions_and_jacobians` otherwise. Returns new
        arrays; :meth:`frame_kinematics` evaluates into reused buffers, and for a subset of the columns.
        """
        P, J = self.frame_kinematics(ids).positions_and_jacobians(q)
        return P.copy(), J.reshape(len(P), 3, -1).copy()

    def positions_at_ids(self, ids: Sequence[int], q: np.ndarray) -> np.ndarray:
        """Positions (k, 3) of frame ids at q; no input checks (see :meth:`positions_and_jacobians_at_ids`)."""
        return self.frame_kinematics(ids).positions(q).copy()

    def frame_positions(self, Q: np.ndarray, frames: Sequence[str] = ARM_FRAMES) -> np.ndarray:
        """Batch FK over a trajectory: Q (n, nq) -> (n, len(frames), 3) positions in the world."""
        if isinstance(frames, str):
            frames = (frames,)
        ids = [self.frame_id(f) for f in frames]
        Q = self._check_traj(Q)
        out = np.empty((Q.shape[0], len(ids), 3))
        for i, q in enumerate(Q):
            out[i] = self.positions_at_ids(ids, q)
        return out

    def frame_positions_in_pelvis(self, Q: np.ndarray, frames: Sequence[str] = ARM_FRAMES) -> np.ndarray:
        """Batch FK in pelvis coordinates: Q (n, nq) -> (n, len(frames), 3), p_pelvis = R^T (p - o)."""
        if isinstance(frames, str):
            frames = (frames,)
        ids = [self.frame_id(f) for f in frames]
        Q = self._check_traj(Q)
        pid = self.frame_id("pelvis")
        out = np.empty((Q.shape[0], len(ids), 3))
        model, data = self.model, self.data
        for i, q in enumerate(Q):
            pin.forwardKinematics(model, data, q)
            M = pin.updateFramePlacement(model, data, pid)
            R, o = np.array(M.rotation), np.array(M.translation)
            P = np.array([pin.updateFramePlacement(model, data, fid).translation for fid in ids])
            out[i] = (P - o) @ R
        return out

    def __repr__(self) -> str:
        return f"HumanModel({self.urdf_path.name!r}, nq={self.nq})"


class FrameKinematics:
    """World positions (k, 3) and position Jacobians (3k, len(columns)) of k fixed frames: the inner-loop
    evaluator of IK and tracking (get one from :meth:`HumanModel.frame_kinematics`).

    Everything per call is precomputed here: the frames' position rows are live views into the Pinocchio
    ``data.oMf`` placements, and ``data.J`` (the world-frame joint Jacobians of ``computeJointJacobians``,
    also a live view) holds per column the spatial velocity (v, w) at the world origin, so that frame k's
    position moves with ``v - p_k x w`` (computed in Pinocchio's operation order: bit for bit its
    ``getFrameJacobian(LOCAL_WORLD_ALIGNED)`` linear rows), masked by the joints that support the frame. The
    views stay valid because this object keeps the model's ``pinocchio.Data`` (whose sizes a fixed model
    never changes) and evaluates with it.

    The returned arrays are buffers of this object, overwritten by its next call: copy what you keep. No
    input checks (q a finite (nq,) float64 vector, as for :meth:`HumanModel.positions_and_jacobians_at_ids`).
    """

    def __init__(self, model: HumanModel, ids: Sequence[int], columns: Sequence[int] | None = None) -> None:
        pm, self._model, self._data = model.model, model.model, model.data
        self.ids = [int(i) for i in ids]
        k = len(self.ids)
        self.columns = np.arange(model.nq) if columns is None else np.asarray(columns, dtype=np.intp)
        # the views; updateFramePlacements refreshes data.oMf in place, computeJointJacobians data.J
        oMf = self._data.oMf
        self._views = [oMf[i].translation for i in self.ids]
        self._J_world = self._data.J
        support = np.zeros((k, model.nq))
        for r, fid in enumerate(self.ids):
            for j in pm.supports[pm.frames[fid].parentJoint]:
                if j > 0:
                    joint = pm.joints[j]
                    support[r, joint.idx_v: joint.idx_v + joint.nv] = 1.0
        nc = self.columns.size
        # v - p x w per frame and column (v, w: the rows of data.J), in Pinocchio's own operation order, so
        # that the result is bit for bit its getFrameJacobian(LOCAL_WORLD_ALIGNED). Worked on transposed,
        # (nc, 3k) blocks, each contiguous (numpy's broadcasting and strided loops cost microseconds at this
        # size): W = [w_z,w_x,w_y | w_y,w_z,w_x | v] and Pe = [p_y,p_z,p_x | p_z,p_x,p_y] per frame row.
        self._J_flat = self._J_world.T.reshape(-1)  # a view: data.J is column-major (6, nv)
        rows = np.stack([np.tile(r, k) for r in ([5, 3, 4], [4, 5, 3], [0, 1, 2])])  # (3, 3k)
        self._w_idx = 6 * self.columns[None, :, None] + rows[:, None, :]  # (3, nc, 3k) into _J_flat
        comp = np.stack([(3 * np.arange(k)[:, None] + np.array(c)).reshape(-1) for c in ([1, 2, 0], [2, 0, 1])])
        self._p_idx = np.ascontiguousarray(np.broadcast_to(comp[:, None, :], (2, nc, 3 * k)))  # into positions
        self._support_T = np.ascontiguousarray(np.repeat(support[:, self.columns], 3, axis=0).T)  # (nc, 3k)
        # the Jacobian is handed out as (3k, nc) in column-major order, the layout of a J[:, :, columns] index,
        # so that the BLAS products of its callers round as on a plain column selection
        self._J_T = np.empty((nc, 3 * k))
        self._P = np.empty((k, 3))
        self._P_flat = self._P.reshape(-1)

    def _read_positions(self) -> np.ndarray:
        np.concatenate(self._views, out=self._P_flat)
        return self._P

    def positions(self, q: np.ndarray) -> np.ndarray:
        """(k, 3) frame positions at q (a buffer: see the class docstring)."""
        pin.framesForwardKinematics(self._model, self._data, q)
        return self._read_positions()

    def positions_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (k, 3) and the Jacobian (3k, len(columns)) of the flattened positions at q: rows 3r..3r+2
        are frame r's x, y, z; columns are ``columns`` (buffers: see the class docstring)."""
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)  # also runs forward kinematics
        pin.updateFramePlacements(model, data)
        P = self._read_positions()
        JT = self._J_T
        W = self._J_flat.take(self._w_idx)  # (take(out=) is slower at this size than a new array)
        Pe = self._P_flat.take(self._p_idx)
        np.multiply(W[:2], Pe, out=Pe)
        np.subtract(Pe[0], Pe[1], out=JT)  # p x w
        np.subtract(W[2], JT, out=JT)
        np.multiply(JT, self._support_T, out=JT)
        return P, JT.T
