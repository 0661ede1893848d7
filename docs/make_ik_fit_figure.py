"""Make docs/ik_fit_hdm05.png: the IK fit of an HDM05 clip beside its mocap joint centres.

    python docs/make_ik_fit_figure.py   (needs the shared data; HUMANPRED_DATA, default ../shared/data)
"""
import os
from pathlib import Path

from humanpred.data import load_clips
from humanpred.data.mocap import reach_frame, to_reach_frame
from humanpred.kinematics.ik import fit_ik
from humanpred.kinematics.model import HumanModel
from humanpred.plots.figures import plot_pose_fit

DATA = Path(os.environ.get("HUMANPRED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
clips = load_clips(DATA / "hdm05_reach" / "grabHighR" / "HDM_mm_grabHighR_017_120.amc")
clip = clips[0]
origin, R, _ = reach_frame(clip, 0)
frames = ("pelvis", "thorax", "shoulder", "elbow", "wrist")
targets = {f: to_reach_frame(clip.landmark(f), origin, R) for f in frames}
model = HumanModel.load()
res = fit_ik(model, targets)
print(res.median_residual_mm())
k = 90
q = res.q[k]
mp = {f: model.frame_position(f, q) for f in frames}
ms = {f: targets[f][k] for f in frames}
title = f"{clip.name}, frame {k}: IK fit (blue) vs mocap (red)"
print(plot_pose_fit(mp, ms, Path(__file__).with_name("ik_fit_hdm05.png"), title=title))
