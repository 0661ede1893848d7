"""Figures, Markdown tables and the paper's claims for :func:`humanpred.evaluation.reproduce.reproduce`.

Everything is written atomically: PNGs by :mod:`humanpred.plots`, results.md by ``atomic_write_text``,
results.json by :func:`humanpred.evaluation.save_json`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from humanpred import plots
from humanpred.data.dataset import atomic_write_text
from humanpred.evaluation.report import results_markdown, save_json
from humanpred.representation import joint_positions

#: (claim, experiment, joint, method that should be better, method it should beat)
CLAIMS = (
    ("gp_multistep beats vel_pred", "fig6_arm", "wrist", "gp_multistep", "vel_pred"),
    ("gp_trajopt beats lin_pred", "fig6_arm", "wrist", "gp_trajopt", "lin_pred"),
    ("joint-angle trajopt improves the elbow over ja_multistep", "fig6_arm", "elbow", "ja_trajopt", "ja_multistep"),
    ("at 1 s the method (ja_trajopt) beats lin_pred", "reach_1s", "wrist", "ja_trajopt", "lin_pred"),
)


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def _datasets(experiment: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in experiment.items() if k not in ("config", "paper") and isinstance(v, Mapping)}


def compare(entry_a: Mapping[str, Any], entry_b: Mapping[str, Any], joint: str) -> dict[str, Any]:
    """Mean errors of two methods on the same windows and their paired difference (a - b) with its SEM."""
    a, b = entry_a[joint], entry_b[joint]
    diff = np.asarray(a["per_window_mean"]) - np.asarray(b["per_window_mean"])
    sem = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else 0.0
    return {"a_mean": a["mean"], "b_mean": b["mean"], "a_sd": a["sd"], "b_sd": b["sd"],
            "paired_diff_mean": float(diff.mean()), "paired_diff_sem": sem, "n_windows": int(len(diff)),
            "holds": bool(a["mean"] < b["mean"]),
            "significant": bool(len(diff) > 1 and abs(diff.mean()) > 2 * sem)}


def claims(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each of the paper's claims: whether it holds in this run (mean error of a < b), with the numbers.
    The first two claims are also checked on the Fig. 5 wrist/1-D sweeps at the largest training size."""
    out = []
    for text, exp, joint, a, b in CLAIMS:
        row: dict[str, Any] = {"claim": text, "experiment": exp, "joint": joint, "a": a, "b": b, "evidence": []}
        for name, res in _datasets(results.get(exp, {})).items():
            if a in res and b in res:
                row["evidence"].append({"dataset": name, **compare(res[a], res[b], joint)})
        if exp == "fig6_arm":
            for name, sweep in _datasets(results.get("fig5_training_size", {})).items():
                size = str(sweep["sizes"][-1])
                res = sweep["results"][size]
                j = next(k for k, v in res[a].items() if isinstance(v, Mapping)) if a in res else None
                if j is not None and b in res:
                    row["evidence"].append({"dataset": f"{name}, fig5 n={size}", **compare(res[a], res[b], j)})
        if exp == "reach_1s" and "horizon_s" in results.get(exp, {}).get("config", {}):
            row["horizon_s"] = results[exp]["config"]["horizon_s"]
        row["holds"] = row["evidence"][0]["holds"] if row["evidence"] else None
        out.append(row)
    return out


# ---- figures ---------------------------------------------------------------------------------------------
def write_figures(results: Mapping[str, Any], out: Path, fps: float, long_detail: Mapping[str, Any],
                  n_examples: int) -> list[str]:
    """All PNGs; returns their file names."""
    files = []
    for th in _datasets(results["fig4_theta"]).values():
        files.append(plots.plot_theta(np.asarray(th["theta"]), out / "fig4_theta.png", th["state_names"]))
    for name, sweep in _datasets(results["fig5_training_size"]).items():
        slug = _slug(name.split("(")[-1]) if "(" in name else _slug(name)
        files.append(plots.plot_training_size(sweep, out / f"fig5_training_size_{slug}.png"))
        for size in sorted({sweep["sizes"][0], sweep["sizes"][-1]}):
            res = sweep["results"][str(size)]
            files.append(plots.plot_per_step_error(res, out / f"fig5_per_step_{slug}_n{size}.png",
                                                   fps=fps, title=f"{name}: training size {size}"))
    for name, res in _datasets(results["fig6_arm"]).items():
        files.append(plots.plot_per_step_error(res, out / "fig6_arm_per_joint.png", fps=fps,
                                               joints=["shoulder", "elbow", "wrist"], title=f"{name}"))
    for name, res in _datasets(results["reach_1s"]).items():
        if not res:
            continue
        files.append(plots.plot_per_step_error(res, out / "reach_1s_per_step.png", fps=fps, joints=["wrist"],
                                               title=f"{name}: 1 s reaches, goal = reach end"))
        win = long_detail["windows"]
        past = joint_positions("arm", win.past)["wrist"]
        truth = long_detail["truth"]["wrist"]
        picks = np.unique(np.linspace(0, len(win) - 1, min(n_examples, len(win))).round().astype(int))
        for k, i in enumerate(picks):
            preds = {m: p["wrist"][i] for m, p in long_detail["predictions"].items() if m != "vel_pred"}
            files.append(plots.plot_predictions(past[i], truth[i], preds, out / f"fig7_reach_1s_example{k}.png",
                                                fps=fps, labels=["wrist x (m)", "wrist y (m)", "wrist z (m)"]))
    return [Path(f).name for f in files]


# ---- Markdown ---------------------------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return f"{x:.4f}"


def sweep_markdown(fig5: Mapping[str, Any]) -> str:
    lines = []
    for name, sweep in _datasets(fig5).items():
        sizes = sweep["sizes"]
        res = sweep["results"]
        methods = list(res[str(sizes[0])])
        joint = next(k for k, v in res[str(sizes[0])][methods[0]].items() if isinstance(v, Mapping))
        lines += [f"**{name}** (mean {joint} error ± SEM over windows, by GP training size)", "",
                  "| method | " + " | ".join(f"n={s}" for s in sizes) + " |", "|---" * (1 + len(sizes)) + "|"]
        for m in methods:
            cells = []
            for s in sizes:
                e = res[str(s)][m][joint]
                cells.append(f"{_fmt(e['mean'])} ± {_fmt(e['sd'] / np.sqrt(max(e['n_windows'], 1)))}")
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def long_markdown(reach: Mapping[str, Any]) -> str:
    cfg = reach["config"]
    lines = [f"1 s reaches: D = {cfg['frames_needed'] - cfg['history']} frames ({cfg['horizon_s']:.2f} s), goal = "
             f"the reach's end; {cfg['n_reaches_long_enough']} of {cfg['n_test_reaches']} test reaches have "
             f"T + D = {cfg['frames_needed']} frames, {cfg['n_windows_available']} windows available, "
             f"{cfg.get('n_windows', 0)} evaluated.", ""]
    for name, res in _datasets(reach).items():
        if not res:
            lines.append(f"**{name}**: skipped ({cfg.get('skipped', 'no windows')})")
            continue
        lines += [f"**{name}**", "", "| method | wrist mean (m) | wrist SD (m) | paper mean (m) | paper SD (m) | "
                  "trajopt success |", "|---|---|---|---|---|---|"]
        for m, e in res.items():
            p = reach.get("paper", {}).get(m, {})
            ok = e.get("trajopt_success_rate")
            lines.append(f"| {m} | {_fmt(e['wrist']['mean'])} | {_fmt(e['wrist']['sd'])} | "
                         f"{p.get('mean', '')} | {p.get('sd', '')} | {'' if ok is None else f'{ok:.0%}'} |")
    return "\n".join(lines + [""])


def claims_markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| claim | holds | evidence (mean error a vs b, paired difference ± SEM, windows) |", "|---|---|---|"]
    for r in rows:
        ev = "; ".join(f"{e['dataset']}{'' if 'fig5' in e['dataset'] else ' ' + r['joint']}: {r['a']} "
                       f"{_fmt(e['a_mean'])} vs {r['b']} {_fmt(e['b_mean'])}, diff {e['paired_diff_mean']:+.4f} ± "
                       f"{e['paired_diff_sem']:.4f}{' (significant)' if e['significant'] else ''}, "
                       f"n={e['n_windows']}" for e in r["evidence"])
        holds = {True: "yes", False: "no", None: "not tested"}[r["holds"]]
        claim = r["claim"] + (f" (here D = {r['horizon_s']:.2f} s)" if "horizon_s" in r else "")
        lines.append(f"| {claim} | {holds} | {ev or 'no data'} |")
    return "\n".join(lines + [""])


def trajopt_markdown(results: Mapping[str, Any]) -> str:
    lines = ["| experiment | method | trajopt success | solver errors | mean constraint violation | fit (s) | "
             "predict (s/window) |", "|---|---|---|---|---|---|---|"]
    for exp in ("fig6_arm", "reach_1s"):
        for _, res in _datasets(results[exp]).items():
            for m, e in res.items():
                ok = e.get("trajopt_success_rate")
                v = e.get("trajopt_max_violation_mean")
                err = e.get("trajopt_solver_errors", "")
                lines.append(f"| {exp} | {m} | {'' if ok is None else f'{ok:.0%}'} | {err} | "
                             f"{'' if v is None else f'{v:.3g}'} | {e['fit_time_s']:.1f} | "
                             f"{e['predict_time_s_per_window']:.3f} |")
    return "\n".join(lines + [""])


def markdown(results: Mapping[str, Any]) -> str:
    c = results["config"]
    fig6_cfg = results["fig6_arm"]["config"]
    th = next(iter(_datasets(results["fig4_theta"]).values()))
    theta = np.asarray(th["theta"])
    top = np.argsort(theta.sum(axis=0))[::-1][:5]
    t = c["timings"]
    parts = [
        f"# humanpred reproduce: {c['data']}{' (quick)' if c['quick'] else ''}", "",
        f"Seed {c['seed']}, {c['jobs']} job(s); wall time {t['total_s']:.0f} s (" +
        ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in t.items() if k != "total_s") + "). Errors in metres (1-D data: "
        "state units). T = {}, D = {} ({:.2f} s).".format(fig6_cfg["history"], fig6_cfg["horizon"],
                                                          fig6_cfg["horizon_s"]), "",
        "## Claims", "", claims_markdown(results["claims"]),
        "## Fig. 6: arm, per joint (mean ± SEM; last step ± SEM)", "",
        f"Split {fig6_cfg['split']}, GP training size {fig6_cfg['training_size']}; joint-angle methods mapped to "
        f"positions by FK and scored against the measured arm positions (FK residual of the data: "
        + ", ".join(f"{j} {v * 1000:.1f} mm" for j, v in fig6_cfg["joint_angle_fk_residual_m"].items()) + ").", "",
        results_markdown({k: v for k, v in results["fig6_arm"].items()}),
        "## 1 s reaches (the paper: ja_trajopt 0.078 m SD 0.061, lin_pred 0.087 m SD 0.045)", "",
        long_markdown(results["reach_1s"]),
        "## Fig. 5: training-size sweep", "", sweep_markdown(results["fig5_training_size"]),
        "## Trajectory optimisation and timings", "", trajopt_markdown(results),
        "## Fig. 4: Theta of the joint-angle GP", "",
        f"Theta {theta.shape[0]} x {theta.shape[1]}; largest total weight on "
        + ", ".join(f"{th['state_names'][j]} ({theta[:, j].sum():.3g})" for j in top)
        + f"; the latest step holds {theta[-1].sum() / max(theta.sum(), 1e-300):.0%} of the total.", "",
        "Figures: " + ", ".join(results.get("figures", [])), "",
    ]
    return "\n".join(parts)


def write_outputs(results: dict[str, Any], out: Path, fps: float, long_detail: Mapping[str, Any],
                  n_examples: int) -> None:
    """Figures, then claims, results.md and results.json (in that order: the JSON lists the figures)."""
    out.mkdir(parents=True, exist_ok=True)
    results["figures"] = write_figures(results, out, fps, long_detail, n_examples)
    results["claims"] = claims(results)
    atomic_write_text(out / "results.md", markdown(results))
    save_json(results, out / "results.json")
