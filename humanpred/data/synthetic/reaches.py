"""Synthetic right-arm reaches: the built-in default data (``--data synthetic-reaches``).

Each reach starts from a rest posture (standing, arm hanging at the side, elbow slightly flexed), holds
briefly, moves the wrist along a minimum-jerk path (Flash & Hogan 1985,
x(t) = x0 + (xf - x0)(10 tau^3 - 15 tau^4 + 6 tau^5), with a small sideways bow so the paths are not all
straight) to a random reachable target in front of the body, and holds again. The wrist path is turned into
joint angles of :class:`~humanpred.kinematics.HumanModel` by fast differential IK with a posture term
(:func:`humanpred.kinematics.tracking.track_frame`: arm, clavicle and, a little, torso move; the pelvis stays
at the origin),
so the joint angles are smooth in time. Forearm pronation and wrist flexion, which do not move the wrist,
follow their own minimum-jerk profiles to random final values.

The three representations come from the same joint trajectories: ``"joint_angles"`` (17 URDF joints, no
noise), ``"wrist"`` (wrist position in the reach frame) and ``"arm"`` (shoulder, elbow, wrist in pelvis
coordinates; here the pelvis frame is the reach frame), the positions by forward kinematics plus Gaussian
noise of ``noise_m`` per coordinate. Goals are the noise-free wrist position at the last frame.

Simulated subjects s1..s5 differ in height (and thus arm segment lengths, Winter's fractions 0.186 H and
0.146 H, through the model's two length joints); the trunk geometry is the model's (H = 1.75 m).
Standard split: test actors s4, s5.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from humanpred.data.dataset import Dataset
from humanpred.errors import InputError, UnknownNameError
from humanpred.kinematics.model import ARM_FRAMES, HumanModel
from humanpred.kinematics.tracking import track_frame

__all__ = ["synthetic_reaches", "rest_posture", "SUBJECT_HEIGHTS", "TEST_ACTORS", "minimum_jerk"]

#: Simulated subjects and their body heights (m).
SUBJECT_HEIGHTS = {"s1": 1.75, "s2": 1.62, "s3": 1.88, "s4": 1.70, "s5": 1.81}
TEST_ACTORS = ["s4", "s5"]
MODEL_HEIGHT = 1.75  # the bundled model's H (m)
UPPER_ARM_FRACTION, FOREARM_FRACTION = 0.186, 0.146  # Winter (2009), fractions of H
# target box in the reach frame (m): forward, lateral (y left, so negative = right side), up from the pelvis
TARGET_BOX = ((0.30, 0.60), (-0.45, 0.10), (0.10, 0.60))
MAX_REACH_FRACTION = 0.9  # of the shoulder-wrist length: targets stay clear of the straight-arm singularity
MIN_TRAVEL_M = 0.25
HOLD_S = (0.10, 0.25)  # still phases before and after the movement
ARM_JOINTS = ("clavicle_elevation_r", "clavicle_protraction_r", "shoulder_flexion_r", "shoulder_abduction_r",
              "shoulder_rotation_r", "elbow_flexion_r")
TORSO_JOINTS = ("torso_flexion", "torso_lateral_bending", "torso_axial_rotation")
# per-step damping (m^2/rad^2): the larger, the less a joint takes part in the movement
JOINT_DAMPING = {"torso_flexion": 2e-2, "torso_lateral_bending": 5e-2, "torso_axial_rotation": 2e-2,
                 "clavicle_elevation_r": 5e-3, "clavicle_protraction_r": 5e-3}
# posture weights (m/rad): pull towards the reach's rest posture; strong on the trunk, which leans a little
POSTURE_WEIGHTS = {"torso_flexion": 0.04, "torso_lateral_bending": 0.1, "torso_axial_rotation": 0.04,
                   "clavicle_elevation_r": 0.02, "clavicle_protraction_r": 0.02}
GENERATOR_VERSION = 1

_REPS = ("wrist", "arm", "joint_angles")


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Flash & Hogan's normalised position profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau in [0, 1]."""
    tau = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def rest_posture(model: HumanModel) -> np.ndarray:
    """(nq,) rest posture: standing, right arm hanging at the side, elbow flexed ~30 deg, hand beside the
    thigh (palm facing it), default segment lengths."""
    q = model.neutral()
    for name, value in (("shoulder_flexion_r", 0.12), ("shoulder_abduction_r", 0.08),
                        ("shoulder_rotation_r", 0.15), ("elbow_flexion_r", 0.5)):
        q[model.joint_index(name)] = value
    return q


@functools.lru_cache(maxsize=1)
def _default_model() -> HumanModel:
    return HumanModel.load()


def _sample_target(
    rng: np.random.Generator, shoulder: np.ndarray, wrist0: np.ndarray, reach: float
) -> np.ndarray:
    for _ in range(1000):
        p = np.array([rng.uniform(*b) for b in TARGET_BOX])
        near = np.linalg.norm(p - shoulder) <= MAX_REACH_FRACTION * reach
        if near and np.linalg.norm(p - wrist0) >= MIN_TRAVEL_M:
            return p
    raise InputError("could not sample a reachable target; the model's arm is too short for TARGET_BOX")


@functools.lru_cache(maxsize=8)
def _generate(urdf: str, n_reaches: int, seed: int, fps: float, duration_s: tuple[float, float]) -> tuple:
    model = _default_model() if urdf == "" else HumanModel.load(urdf)
    rng = np.random.default_rng(seed)
    actors = list(SUBJECT_HEIGHTS)
    # per-subject segment-length offsets (m): Winter's fractions of height, plus a little individuality
    offsets = {}
    for a in actors:
        dh = SUBJECT_HEIGHTS[a] - MODEL_HEIGHT
        offsets[a] = (UPPER_ARM_FRACTION * dh + rng.normal(0, 0.005),
                      FOREARM_FRACTION * dh + rng.normal(0, 0.005))
    i_ua, i_fa = model.length_indices
    i_pro, i_wf = model.joint_index("pronation_r"), model.joint_index("wrist_flexion_r")
    free = list(TORSO_JOINTS) + list(ARM_JOINTS)
    Qs, labels, paths = [], [], []
    for i in range(n_reaches):
        actor = actors[i % len(actors)]
        q0 = rest_posture(model)
        q0[i_ua], q0[i_fa] = offsets[actor]
        for name, sd in (("shoulder_flexion_r", 0.05), ("shoulder_abduction_r", 0.03),
                         ("elbow_flexion_r", 0.1)):
            q0[model.joint_index(name)] += rng.normal(0, sd)
        q0 = model.clip_to_limits(q0)
        lengths = model.segment_lengths(q0)
        shoulder = model.frame_position("shoulder", q0)
        w0 = model.frame_position("wrist", q0)
        target = _sample_target(rng, shoulder, w0, lengths["upper_arm"] + lengths["forearm"])
        dur = rng.uniform(*duration_s)
        n_hold0, n_hold1 = (int(round(rng.uniform(*HOLD_S) * fps)) for _ in range(2))
        n_move = max(int(round(dur * fps)), 2)
        s = minimum_jerk(np.linspace(0.0, 1.0, n_move))
        # path: minimum-jerk line plus a sideways bow, zero at both ends
        d = target - w0
        side = np.cross(d, rng.normal(size=3))
        side /= np.linalg.norm(side)
        bow = rng.normal(0.0, 0.02) * np.sin(np.pi * s)
        move = w0 + s[:, None] * d + bow[:, None] * side
        path = np.vstack([np.repeat(w0[None], n_hold0, 0), move, np.repeat(move[-1:], n_hold1, 0)])
        Q = track_frame(model, "wrist", path, q0, free_joints=free, joint_weights=JOINT_DAMPING,
                        posture_weight=POSTURE_WEIGHTS, q_posture=q0)
        # pronation and wrist flexion: their own minimum-jerk profiles (they do not move the wrist)
        prof = np.concatenate([np.zeros(n_hold0), s, np.ones(n_hold1)])
        Q[:, i_pro] = q0[i_pro] + prof * (rng.uniform(0.2, 1.2) - q0[i_pro])
        Q[:, i_wf] = q0[i_wf] + prof * (rng.uniform(-0.3, 0.3) - q0[i_wf])
        Qs.append(model.clip_to_limits(Q))
        labels.append(actor)
        paths.append(path)
    arm = [model.frame_positions_in_pelvis(Q, ARM_FRAMES) for Q in Qs]
    wrist = [model.frame_positions(Q, ("wrist",))[:, 0] for Q in Qs]
    track_err = float(max(np.linalg.norm(w - p, axis=1).max() for w, p in zip(wrist, paths, strict=True)))
    return model, Qs, arm, wrist, labels, offsets, track_err


def synthetic_reaches(
    n_reaches: int = 60,
    seed: int = 0,
    representation: str = "joint_angles",
    fps: float = 120.0,
    noise_m: float = 0.002,
    duration_s: tuple[float, float] = (0.8, 1.4),
    model: HumanModel | None = None,
) -> Dataset:
    """Seeded synthetic reaching dataset (see the module docstring).

    Args:
        n_reaches: number of reaches (spread over subjects s1..s5 in turn).
        seed: random seed; the same seed gives the same reaches in every representation.
        representation: "joint_angles" (17), "wrist" (3) or "arm" (9: shoulder, elbow, wrist xyz).
        fps: frame rate (Hz).
        noise_m: standard deviation (m) of the Gaussian noise on positions (wrist and arm only).
        duration_s: range (s) of the movement duration, holds of 0.1-0.25 s come on top.
        model: the HumanModel (default: the bundled one).

    Returns:
        Dataset with goals (wrist position (3,) at reach end, noise-free), actors, names, and meta
        (source "synthetic-reaches", seed, test_actors, subject heights, segment lengths, ...).
    """
    if representation not in _REPS:
        raise UnknownNameError("representation", representation, _REPS)
    if int(n_reaches) < 1:
        raise InputError(f"n_reaches must be >= 1, got {n_reaches}")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be positive, got {fps}")
    if not noise_m >= 0:
        raise InputError(f"noise_m must be >= 0, got {noise_m}")
    lo, hi = (float(x) for x in duration_s)
    if not 0 < lo <= hi:
        raise InputError(f"duration_s must be (min, max) with 0 < min <= max, got {duration_s}")
    urdf = "" if model is None else str(Path(model.urdf_path).resolve())
    m, Qs, arm, wrist, labels, offsets, track_err = _generate(
        urdf, int(n_reaches), int(seed), float(fps), (lo, hi)
    )
    noise_rng = np.random.default_rng([int(seed), 1])
    goals = [w[-1].copy() for w in wrist]
    if representation == "joint_angles":
        trajs = [Q.copy() for Q in Qs]
        state_names = list(m.joint_names)
    elif representation == "wrist":
        trajs = [w + noise_rng.normal(0.0, noise_m, w.shape) if noise_m > 0 else w.copy() for w in wrist]
        state_names = ["wrist_x", "wrist_y", "wrist_z"]
    else:
        trajs = [a.reshape(len(a), 9) + (noise_rng.normal(0.0, noise_m, (len(a), 9)) if noise_m > 0 else 0.0)
                 for a in arm]
        state_names = [f"{j}_{c}" for j in ARM_FRAMES for c in "xyz"]
    default = m.default_segment_lengths()
    meta = {
        "source": "synthetic-reaches",
        "generator_version": GENERATOR_VERSION,
        "seed": int(seed),
        "n_reaches": int(n_reaches),
        "noise_m": float(noise_m) if representation != "joint_angles" else 0.0,
        "duration_s": [lo, hi],
        "test_actors": list(TEST_ACTORS),
        "subject_heights_m": dict(SUBJECT_HEIGHTS),
        "segment_lengths_m": {
            a: {"upper_arm": default["upper_arm"] + o[0], "forearm": default["forearm"] + o[1]}
            for a, o in offsets.items()
        },
        "max_tracking_error_m": track_err,
        "frame": "reach frame (z up, x forward, y left, pelvis at the origin)",
        "urdf": m.urdf_path.name,
    }
    return Dataset(
        representation=representation, trajectories=trajs, fps=float(fps), state_names=state_names,
        goals=goals, actors=list(labels), names=[f"reach_{i:03d}" for i in range(len(trajs))], meta=meta,
    )
