"""The ``humanpred data`` subcommands: ``info`` (what a data source holds) and ``convert`` (to a Dataset)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.cli.sources import add_override_fps, add_rate_arguments
from humanpred.data.rates import format_rate, fps_for_source
from humanpred.errors import HumanPredError
from humanpred.representation import MOCAP_REPRESENTATIONS

INFO_EXAMPLE = "humanpred data info ../shared/data/hdm05_reach --json hdm05_info.json"
CONVERT_EXAMPLE = "humanpred data convert ../shared/data/hdm05_reach --representation arm --out hdm05_arm.npz"


def data_info(path: str | Path, fps: float | None = None) -> dict[str, Any]:
    """Clips, frames, fps and reaches found at ``path``, overall and per actor (JSON-serialisable)."""
    from humanpred.data.gaps import fill_nan_gaps
    from humanpred.data.mocap import load_clips
    from humanpred.data.segmentation import segment_reaches

    clips = load_clips(path, fps=fps)
    per_clip = []
    actors: dict[str, dict[str, Any]] = {}
    for c in clips:
        reaches: list[dict[str, Any]] = []
        note = ""
        if "wrist" in c.landmarks:
            for piece in fill_nan_gaps(c, joints=[c.landmarks["wrist"]]):
                for r in segment_reaches(piece):
                    d = r.as_dict(c.fps)
                    for k in ("start", "end", "peak", "hold_end"):
                        d[k] += piece.start_frame
                    d["goal_height_m"] = float(r.goal[2])
                    reaches.append(d)
        else:
            note = "no wrist landmark"
        labelled = [s for s in c.segments if s[0].lower().startswith("reaching")]
        entry = {
            "name": c.name,
            "actor": c.actor,
            "frames": c.n_frames,
            "fps": c.fps,
            "duration_s": c.duration_s,
            "joints": c.n_joints,
            "nan_frames": int(np.sum(~np.all(np.isfinite(c.positions.reshape(c.n_frames, -1)), axis=1))),
            "reaches": reaches,
            "labelled_reaching_segments": len(labelled),
            "source": c.source,
        }
        if note:
            entry["note"] = note
        if c.source.lower().endswith(".bvh"):  # BVH names follow one of several schemes: say which was used
            from humanpred.data.loaders.names import naming_scheme

            entry["landmark_scheme"] = naming_scheme(c.joint_names)[0]
            entry["landmarks"] = dict(c.landmarks)
        per_clip.append(entry)
        a = actors.setdefault(c.actor, {"clips": 0, "frames": 0, "reaches": 0})
        a["clips"] += 1
        a["frames"] += c.n_frames
        a["reaches"] += len(reaches)
    return {
        "path": str(path),
        "n_clips": len(clips),
        "n_frames": int(sum(c.n_frames for c in clips)),
        "fps": sorted({c.fps for c in clips}),
        "n_actors": len(actors),
        "actors": actors,
        "n_reaches": int(sum(len(c["reaches"]) for c in per_clip)),
        "clips": per_clip,
    }


def format_info(info: dict[str, Any]) -> str:
    """A human-readable table of :func:`data_info`'s result."""
    lines = [
        f"{info['path']}: {info['n_clips']} clips, {info['n_frames']} frames, "
        f"fps {', '.join(format_rate(f) for f in info['fps'])}, {info['n_actors']} actors, {info['n_reaches']} reaches",
        "",
        f"{'actor':<10}{'clips':>6}{'frames':>9}{'reaches':>9}",
    ]
    for a, d in sorted(info["actors"].items()):
        lines.append(f"{a or '-':<10}{d['clips']:>6}{d['frames']:>9}{d['reaches']:>9}")
    lines += ["", f"{'clip':<34}{'frames':>7}  reaches (start-end frame, goal height m)"]
    for c in info["clips"]:
        rs = ", ".join(f"{r['start']}-{r['end']} ({r['goal_height_m']:.2f})" for r in c["reaches"])
        lines.append(f"{c['name']:<34}{c['frames']:>7}  {rs or c.get('note', 'none')}")
        if "landmark_scheme" in c:
            lm = ", ".join(f"{k}={v}" for k, v in c["landmarks"].items())
            lines.append(f"{'':<34}{'':>7}  landmarks ({c['landmark_scheme']} names): {lm or 'none'}")
    return "\n".join(lines)


def _refused(exc: HumanPredError) -> int:
    print(f"humanpred data: error: {exc}", file=sys.stderr)
    return 2


def cmd_info(args: argparse.Namespace) -> int:
    from humanpred._io import atomic_write_text, check_outputs

    try:
        check_outputs({"--json": args.json}, [args.path])
        info = data_info(args.path, fps=fps_for_source(args.path, args.fps, args.override_fps, args.path))
    except HumanPredError as exc:
        return _refused(exc)
    print(format_info(info))
    if args.json:
        atomic_write_text(args.json, json.dumps(info, indent=2))
        print(f"wrote {args.json}")
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    from humanpred._io import check_outputs
    from humanpred.data.mocap import build_dataset, load_clips
    from humanpred.data.resample import resample_dataset

    try:
        check_outputs({"--out": args.out}, [args.path])
        clips = load_clips(args.path, fps=fps_for_source(args.path, args.fps, args.override_fps, args.path))
        ds = build_dataset(
            clips,
            args.representation,
            reaches=not args.whole_clips,
            max_reaches=None if args.all_reaches else 1,
            margin_frames=args.margin,
            progress=args.progress,
        )
        if args.rate is not None:  # after the IK, which runs at the clips' own rate
            ds = resample_dataset(ds, args.rate)
        out = ds.save(args.out)
    except HumanPredError as exc:
        return _refused(exc)
    print(
        f"wrote {out}: {len(ds)} {ds.representation} trajectories (d={ds.dim}, {format_rate(ds.fps)}"
        f"{' resampled from ' + format_rate(clips[0].fps) if 'resample' in ds.meta else ''}) "
        f"from {len(clips)} clips, actors {', '.join(sorted(set(ds.actors)))}"
    )
    if "ik_median_residual_mm" in ds.meta:
        print(
            "IK median residual (mm): " + ", ".join(f"{k} {v:.1f}" for k, v in ds.meta["ik_median_residual_mm"].items())
        )
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``data`` (with ``info`` and ``convert``) on the CLI's subparsers; returns its parser."""
    fmt = argparse.RawDescriptionHelpFormatter
    data = subparsers.add_parser(
        "data",
        help="inspect and convert motion data (ASF/AMC, BVH, C3D, humoro HDF5, text/CSV)",
        description="Inspect and convert motion data (ASF/AMC, BVH, C3D, humoro HDF5, text/CSV).",
        epilog=f"examples:\n  {INFO_EXAMPLE}\n  {CONVERT_EXAMPLE}",
        formatter_class=fmt,
    )
    sub = data.add_subparsers(dest="data_command", metavar="{info,convert}")
    sub.required = True
    info = sub.add_parser(
        "info",
        help="clips, frames, fps and reaches found, per actor",
        description="List the clips at PATH with frames, fps and the reaches found, per actor.",
        epilog=f"example:\n  {INFO_EXAMPLE}",
        formatter_class=fmt,
    )
    info.add_argument("path", help="a data folder (e.g. HDM05 asf/ + AMC files) or a motion file")
    info.add_argument("--json", metavar="OUT", help="also write the result as JSON to OUT")
    info.add_argument("--fps", type=float, help="frame rate in Hz (required for text/CSV files)")
    add_override_fps(info)
    info.set_defaults(func=cmd_info)
    conv = sub.add_parser(
        "convert",
        help="build a wrist/arm/joint-angle dataset (.npz) from clips",
        description="Build a dataset in one representation (reach frame, one trajectory per reach) and save it.",
        epilog=f"example:\n  {CONVERT_EXAMPLE}",
        formatter_class=fmt,
    )
    conv.add_argument("path", help="a data folder or a motion file")
    conv.add_argument("--representation", required=True, choices=MOCAP_REPRESENTATIONS)
    conv.add_argument("--out", required=True, metavar="FILE.npz", help="output dataset file")
    conv.add_argument("--fps", type=float, help="frame rate in Hz (required for text/CSV files)")
    add_rate_arguments(conv)
    conv.add_argument("--whole-clips", action="store_true", help="one trajectory per clip, not per reach")
    conv.add_argument("--all-reaches", action="store_true", help="every reach of a clip, not only the first")
    conv.add_argument("--margin", type=int, default=0, help="frames added before onset and after reach end")
    conv.add_argument("--progress", action="store_true", help="show IK progress (joint_angles)")
    conv.set_defaults(func=cmd_convert)
    return data
