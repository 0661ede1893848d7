"""The tables of benchmarks/report.py: one function a table, from the parsed result files to a header and rows.

Each function takes ``read(stem) -> dict``, the parsed ``benchmarks/results/STEM.json``; :data:`TABLES` names them
with the files they read.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

Rows = tuple[list[str], list[list[str]]]  # header, rows


def metres(x: float) -> str:
    """An error in metres (or a ratio) with three decimals, four below 0.01."""
    return f"{x:.3f}" if abs(x) >= 0.01 else f"{x:.4f}"


def percent(x: float) -> str:
    return f"{100 * x:.0f} %"


def _ms(seconds: float) -> str:
    return f"{1000 * seconds:.1f}"


# ---- the paper's experiments ----

def _error_table(methods: Mapping[str, Any]) -> Rows:
    """Mean error ± SEM over windows per joint and the wrist's at the last step, one row a method."""
    head = ["method", "shoulder", "elbow", "wrist", "wrist, last step"]
    rows = []
    for method, entry in methods.items():
        if not isinstance(entry, Mapping) or "wrist" not in entry:
            continue
        cells = [method]
        for joint in ("shoulder", "elbow", "wrist"):
            s = entry[joint]
            sem = s["sd"] / math.sqrt(s["n_windows"]) if s["n_windows"] > 1 else 0.0
            cells.append(f"{s['mean']:.4f} ± {sem:.4f}")
        w = entry["wrist"]
        cells.append(f"{w['per_step_mean'][-1]:.4f} ± {w['per_step_sem'][-1]:.4f}")
        rows.append(cells)
    return head, rows


def _only_dataset(obj: Mapping[str, Any]) -> Mapping[str, Any]:
    return next(v for k, v in obj.items() if k != "config" and isinstance(v, Mapping))


def _claim(repro: Mapping[str, Any], start: str) -> tuple[dict[str, Any], dict[str, Any]]:
    claim = next(c for c in repro["claims"] if c["claim"].startswith(start))
    return claim, claim["evidence"][0]


def _left_out(results: Mapping[str, Any], mean: str) -> list[dict[str, Any]]:
    return [entry[mean] for test, entry in results.items() if test.startswith("left out") and mean in entry]


def paper_claims(r: Callable[[str], dict]) -> Rows:
    """The paper's claims on HDM05, one line each: in distribution (D = 30), on unseen motions, at 1 s."""
    repro, unseen, long = r("reproduce_hdm05"), r("generalisation_fit_wrist"), r("reach_1s_hdm05_grabHighR")
    rates = r("reach_1s_rates")
    rows = []
    for start, what in (("gp_multistep beats", "in distribution, 0.25 s: gp_multistep beats constant velocity"),
                        ("gp_trajopt beats", "in distribution, 0.25 s: gp_trajopt beats the straight line to the goal"),
                        ("joint-angle trajopt", "in distribution, 0.25 s: ja_trajopt improves the elbow")):
        claim, ev = _claim(repro, start)
        rows.append([what, f"{claim['joint']} {metres(ev['a_mean'])} vs {metres(ev['b_mean'])} m",
                     "yes" if ev["holds"] and ev["significant"] else "no"])
    folds = _left_out(unseen["results"]["wrist"], "default")
    multi = [f["gp_multistep/vel_pred"] for f in folds]
    opt = [f["gp_trajopt/lin_pred"] for f in folds]
    rows.append([f"unseen motions ({len(folds)} left-out classes): the GP no worse than its baseline",
                 f"gp_multistep / constant velocity {statistics.fmean(multi):.2f} (worst class {max(multi):.2f}), "
                 f"gp_trajopt / straight line {statistics.fmean(opt):.2f} ({max(opt):.2f})",
                 "yes" if max(multi) <= 1 and max(opt) <= 1 else "no"])
    a, b = long["results"]["ja_trajopt"]["wrist"]["mean"], long["results"]["lin_pred"]["wrist"]["mean"]
    paper = repro["reach_1s"]["paper"]
    rows.append(["1 s: ja_trajopt beats the straight line to the goal",
                 f"wrist {metres(a)} vs {metres(b)} m "
                 f"(paper {paper['ja_trajopt']['mean']} vs {paper['lin_pred']['mean']})",
                 "yes" if a < b else "no"])
    at30 = rates["results"]["30"]
    a, b = at30["ja_trajopt"]["wrist"]["mean"], at30["lin_pred"]["wrist"]["mean"]
    rows.append(["1 s with a 30 Hz model (30 steps): ja_trajopt beats the straight line to the goal",
                 f"wrist {metres(a)} vs {metres(b)} m, {at30['ja_trajopt']['wrist']['n_windows']} windows, "
                 f"median {at30['ja_trajopt']['time_s_median']:.2f} s a solve", "yes" if a < b else "no"])
    return ["claim", "HDM05 here", "holds"], rows


def demo(r: Callable[[str], dict]) -> Rows:
    return _error_table(_only_dataset(r("demo")))


def reproduce_hdm05(r: Callable[[str], dict]) -> Rows:
    return _error_table(r("reproduce_hdm05")["fig6_arm"]["hdm05_grabHighR (arm)"])


def reproduce_synthetic(r: Callable[[str], dict]) -> Rows:
    return _error_table(_only_dataset(r("reproduce_synthetic")["fig6_arm"]))


def reproduce_claims(r: Callable[[str], dict]) -> Rows:
    rows = []
    for stem in ("reproduce_hdm05", "reproduce_synthetic"):
        for claim in r(stem)["claims"]:
            for ev in claim["evidence"]:
                rows.append([claim["claim"], ev["dataset"], f"{claim['a']} {metres(ev['a_mean'])} vs {claim['b']} "
                             f"{metres(ev['b_mean'])}", f"{ev['paired_diff_mean']:.4f} ± {ev['paired_diff_sem']:.4f}",
                             str(ev["n_windows"]), "yes" if ev["holds"] else "no"])
    return ["claim", "data", "error (m)", "paired difference ± SEM", "windows", "holds"], rows


def reach_1s(r: Callable[[str], dict]) -> Rows:
    rows = []
    for stem, data in (("reach_1s_hdm05_grabHighR", "HDM05"), ("reach_1s_synthetic-reaches", "synthetic reaches")):
        for method, e in r(stem)["results"].items():
            rate = e.get("trajopt_success_rate")
            rows.append([data, method, metres(e["wrist"]["mean"]), metres(e["wrist"]["sd"]), metres(e["elbow"]["mean"]),
                         metres(e["shoulder"]["mean"]), "" if rate is None else percent(rate)])
    paper = r("reproduce_hdm05")["reach_1s"]["paper"]
    for method, e in paper.items():
        rows.append(["the paper", method, metres(e["mean"]), metres(e["sd"]), "", "", ""])
    head = ["data", "method", "wrist (m)", "wrist SD over clips", "elbow (m)", "shoulder (m)", "trajopt converged"]
    return head, rows



def reach_1s_rates(r: Callable[[str], dict]) -> Rows:
    """The 1 s study with models at each rate, side by side: per method wrist / elbow / shoulder (m), converged,
    median time a prediction; the paper's wrist beside."""
    res = r("reach_1s_rates")
    rates = sorted(res["results"], key=float, reverse=True)
    paper = res["paper"]
    counts = {k: f"{res['info'][k]['n_windows']} ({res['info'][k]['n_clips']})" for k in rates}
    rows = [["windows (clips)", *(c for k in rates for c in (counts[k], "", "")), ""]]
    for method in res["results"][rates[0]]:
        cells = [method]
        for k in rates:
            e = res["results"][k][method]
            rate = e.get("trajopt_success_rate")
            cells += [" / ".join(metres(e[j]["mean"]) for j in ("wrist", "elbow", "shoulder")),
                      "" if rate is None else percent(rate), f"{e['time_s_median']:.3g}"]
        cells.append(metres(paper[method]["mean"]) if method in paper else "")
        rows.append(cells)
    ratio = paper["ja_trajopt"]["mean"] / paper["lin_pred"]["mean"]
    rows.append(["ja_trajopt / lin_pred (wrist)",
                 *(c for k in rates for c in (f"{res['info'][k]['ja_trajopt_over_lin_pred_wrist']:.2f}", "", "")),
                 f"{ratio:.2f}"])
    head = ["method", *(c for k in rates for c in (f"{k} Hz: wrist / elbow / shoulder (m)", f"{k} Hz: converged",
                                                     f"{k} Hz: time median (s)")), "the paper: wrist (m)"]
    return head, rows

# ---- design decisions ----

def representation_choice(r: Callable[[str], dict]) -> Rows:
    res = r("representation_choice")
    n = max(row["training_size"] for row in res["rows"])
    one_d = {row["representation"]: row for row in res["rows"] if row["training_size"] == n}
    rows = [[f"the paper's 1-D data, {n} windows, {len(res['seeds'])} seeds (state error)",
             *(f"{one_d[k]['mean_error']:.4f} (SD {one_d[k]['sd_over_seeds']:.4f})" for k in ("absolute", "relative"))]]
    mocap: dict[tuple[str, str], dict[str, float]] = {}
    for row in res["mocap"]:
        mocap.setdefault((row["data"], row["representation"]), {})[row["gp_representation"]] = \
            row["mean_error_m"]["wrist"]
    rows += [[f"{data}, {rep} (wrist, m)", metres(v["absolute"]), metres(v["relative"])]
             for (data, rep), v in mocap.items()]
    return ["data", "absolute windows", "relative windows"], rows


def _generalisation(stem: str) -> Callable[[Callable[[str], dict]], Rows]:
    def table(r: Callable[[str], dict]) -> Rows:
        res = r(stem)
        means = res["config"]["means"].split(",")
        rows = []
        for rep, tests in res["results"].items():
            for test, entry in tests.items():
                rows.append([f"{rep}: {test}", *(_ratio_cell(entry.get(m)) for m in means)])
            folds = {m: _left_out(tests, m) for m in means}
            rows.append([f"{rep}: **mean over {len(folds[means[0]])} left-out classes (worst)**",
                         *(_mean_cell(folds[m]) for m in means)])
        return ["test", *(f"{m}: multistep / vel_pred, trajopt / lin_pred, 90 % coverage" for m in means)], rows
    return table


def _ratio_cell(e: Mapping[str, Any] | None) -> str:
    if e is None:
        return ""
    return (f"{e['gp_multistep/vel_pred']:.2f}, {e['gp_trajopt/lin_pred']:.2f}, "
            f"{percent(e['calibration']['coverage_90'])}")


def _mean_cell(folds: list[dict[str, Any]]) -> str:
    multi = [f["gp_multistep/vel_pred"] for f in folds]
    opt = [f["gp_trajopt/lin_pred"] for f in folds]
    cover = statistics.fmean(f["calibration"]["coverage_90"] for f in folds)
    return (f"{statistics.fmean(multi):.2f} ({max(multi):.2f}), {statistics.fmean(opt):.2f} ({max(opt):.2f}), "
            f"{percent(cover)}")


def _trajopt_speed(stem: str) -> Callable[[Callable[[str], dict]], Rows]:
    def table(r: Callable[[str], dict]) -> Rows:
        rows = []
        for e in r(stem)["results"]:
            for solver in ("sqp", "slsqp"):
                s = e.get(solver)
                if not s or not s.get("n"):
                    continue
                rows.append([e["data"], e["method"], str(e["N"]), str(e["D"]), solver, str(s["n"]),
                             f"{percent(s['converged'])} ({percent(s['strict'])})", f"{s['iter_median']:g}",
                             f"{s['time_median_s']:.3f}", f"{s['time_p95_s']:.3f}"])
        return ["data", "method", "GP windows N", "D", "solver", "windows", "converged (strict)",
                "iterations (median)", "time median (s)", "time p95 (s)"], rows
    return table


def trajopt_peers(r: Callable[[str], dict]) -> Rows:
    """Eq. (5) by the SQP and by IPOPT (CasADi, exact and limited-memory Hessian) from the same start."""
    rows = []
    for e in r("trajopt_peers")["rows"]:
        build = e["graph_build_s"] + e["solver_build_s"] if e["solver"] != "sqp" else 0.0
        stops = sorted({s.get("status", "stopping test met" if s["success"] else "not converged") for s in e["solves"]})
        converged = percent(e["success"]) if e["success"] else "not converged (" + ", ".join(stops) + ")"
        rows.append([e["data"], e["method"], str(e["N"]), str(e["D"]), e["solver"], str(e["n"]), converged,
                     f"{e['iter_median']:g}", f"{e['time_median_s']:.3g}", f"{e['time_ratio_to_sqp_median']:.3g}",
                     f"{e['cost_rel_to_sqp_min']:+.1e} / {e['cost_rel_to_sqp_max']:+.1e}", f"{build:.2f}"])
    return ["data", "method", "GP windows N", "D", "solver", "windows", "converged", "iterations (median)",
            "time median (s)", "x SQP (median)", "cost vs SQP (min / max, relative)", "graph + solver build (s)"], rows

def gp_speed(r: Callable[[str], dict]) -> Rows:
    rows = []
    for e in r("gp_speed")["lml_gradient"]:
        sk = e.get("sklearn_s")
        rows.append([str(e["N"]), _ms(e["ours_s"]), _ms(sk) if sk else f"({e.get('sklearn_skipped', 'skipped')})",
                     f"{e['speedup']:.0f}x" if sk else "", f"{e['ours_peak_mib']:.1f} / "
                     + (f"{e['sklearn_peak_mib']:.0f}" if sk else "-")])
    return ["N", "humanpred (ms)", "scikit-learn (ms)", "speed-up", "peak memory (MiB) humanpred / scikit-learn"], rows


def gp_rollout(r: Callable[[str], dict]) -> Rows:
    rows = [[str(e["N"]), _ms(e["gpdynamics_mean_only_s"]), _ms(e["gpdynamics_s"]), _ms(e["direct_loop_s"])]
            for e in r("gp_speed_rollout")["rollout"]]
    return ["training windows N", "mean only (ms)", "with variance (ms)", "per-step loop with variance (ms)"], rows


def sparse_gp_speed(r: Callable[[str], dict]) -> Rows:
    res = r("sparse_gp_speed")
    fit, vs, roll = res["fit"], res["vs_gpytorch"], res["rollout"]
    return ["quantity", "value"], [
        [f"fit on N = {fit['N']:,} windows, M = {fit['M']} (hyperparameters on {fit['n_subset']:,})",
         f"{fit['fit_s']:.1f} s (target {res['targets']['fit_s']:.0f} s)"],
        [f"bound + gradient at N = {vs['N']:,}, humanpred / GPyTorch SGPR",
         f"{vs['ours_s']:.2f} / {vs['gpytorch_s']:.2f} s ({vs['speedup']:.1f}x), "
         f"bounds equal to {vs['bound_rel_diff']:.1e}"],
        [f"D = {roll['steps']} rollout with variance (median)",
         f"{roll['rollout_ms']:.2f} ms (target {res['targets']['rollout_ms']:g} ms)"]]


# ---- online prediction, goal inference, clusters, bad input ----

GOAL_LIKELIHOODS = {"endpoint": "endpoint", "endpoint+cost": "endpoint + cost", "posterior": "cost",
                    "dragan": "cost with the onset term", "ray": "velocity ray", "nearest": "nearest goal"}


def goal_inference(r: Callable[[str], dict]) -> Rows:
    res = r("goal_inference")
    rows = []
    for data, label in (("hdm05", "HDM05 grabHighR"), ("synthetic-reaches", "synthetic reaches")):
        acc = res[data]["accuracy"]
        cells = []
        for key in GOAL_LIKELIHOODS:
            half = next(a for a in acc[key] if math.isclose(a["fraction"], 0.5))
            cells.append(f"{half['top1']:.2f} [{half['ci95'][0]:.2f}, {half['ci95'][1]:.2f}]")
        rows.append([f"{label} ({res[data]['n_test_reaches']} test reaches)", *cells])
    return ["data", *GOAL_LIKELIHOODS.values()], rows


def online_latency(r: Callable[[str], dict]) -> Rows:
    res = r("online_latency")
    rep = res["replay_ms"]
    stages = [("warm-started IK, a frame", rep["ik"]), ("ja_multistep rollout, D = 30", rep["rollout"]),
              (f"goal posterior refresh, {res['config']['goals']} goals", rep["goal_inference"]),
              ("the same with the full SQP per goal", res["trajopt_refresh_ms"])]
    one = res.get("one_second", {})
    for phase, what in (("approach", "on the approach"), ("after", "after the object is reached")):
        if "replan_ms" in one.get(phase, {}):
            stages.append((f"1 s eq. (5) warm re-plan {what} (ja_trajopt, 30 Hz model, D = 30)",
                           one[phase]["replan_ms"]))
    return ["stage", "p50 (ms)", "p99 (ms)", "samples"], [
        [name, f"{s['p50']:.2f}", f"{s['p99']:.2f}", str(s["n"])] for name, s in stages]


def replan_latency(r: Callable[[str], dict]) -> Rows:
    """Warm-started re-planning of the 1 s prediction against cold solves of the same windows."""
    res = r("replan_latency")
    rate, D = res["config"]["rate"], res["config"]["horizon"]
    rows = []
    for label, s in ((f"{rate:g} Hz, D = {D}", res["summary"]), ("120 Hz, D = 120", res.get("summary_120hz_d120"))):
        if not s or not s.get("n_replans"):
            continue
        for kind, t, it, ok, near in (
                ("warm re-plan (task tolerance)", "replan_time_s", "replan_iter", "replan_success",
                 "within_1mm_of_strict_cold"),
                ("warm re-plan, the whole call (problem, start and solve)", "replan_call_s", None, None, None),
                ("cold (task tolerance)", "cold_task_time_s", "cold_task_iter", None, "cold_task_within_1mm"),
                ("cold (strict)", "cold_strict_time_s", "cold_strict_iter", "cold_strict_success", None),
                ("cold (strict), a new Gauss-Newton model every iterate", "plain_time_s", "plain_iter", "plain_success",
                 None)):
            if t not in s:
                continue
            rows.append([label, kind, str(s["n_replans"] if kind.startswith("warm") else s["n_windows"]),
                         f"{_ms(s[t]['median'])} / {_ms(s[t]['p99'])}",
                         f"{s[it]['median']:.0f} / {s[it]['p99']:.0f}" if it else "",
                         percent(s[ok]) if ok else "", percent(s[near]) if near and near in s else ""])
        rows.append([label, "warm: another local optimum (cost lower / higher)", str(s["other_optimum"]), "", "",
                     "", f"{s['other_optimum_cost_lower']} / {s['other_optimum_cost_higher']}"])
        if "error_m" in s:
            rows.append([label, "wrist error against the observed future: warm / strict cold (on the other optima)",
                         str(s["n_replans"]), "", "", "",
                         f"{1e3 * s['error_m']:.0f} / {1e3 * s['cold_error_m']:.0f} mm "
                         f"({1e3 * s['other_optimum_error_m']:.0f} / {1e3 * s['other_optimum_cold_error_m']:.0f})"])
    return ["model, horizon", "solve", "solves", "time median / p99 (ms)", "iterations median / p99", "converged",
            "wrist within 1 mm of the strict cold solve"], rows


def replan_agreement(r: Callable[[str], dict]) -> Rows:
    """Where the re-plans' disagreement with the strict cold solve comes from (replan_latency.py --agreement)."""
    res = r("replan_latency")
    a, tol = res["summary"]["agreement"], f"task tolerance {res['config']['task_tol'] * 1e3:g} mm"
    it = lambda d: f"{d['median']:.0f} / {d['p99']:.0f}"  # noqa: E731
    return ["warm start from", "stopping test", "re-plans", "wrist within 1 mm of the strict cold solve",
            "iterations median / p99"], [
        ["the strict cold solution of the window before", "strict", str(a["n"]),
         f"{percent(a['anchored_strict_within_1mm'])} (the others: cost lower on "
         f"{a['anchored_strict_other_cost_lower']}, higher on {a['anchored_strict_other_cost_higher']})",
         it(a["anchored_strict_iter"])],
        ["the strict cold solution of the window before", tol, str(a["n"]), percent(a["anchored_task_within_1mm"]),
         it(a["anchored_task_iter"])],
        ["its own last solution: a chain of strict re-plans", "strict", str(a["n"]),
         percent(a["chain_strict_within_1mm"]), it(a["chain_strict_iter"])],
        ["its own last solution: the re-planner", tol, str(a["n"]), percent(a["replan_within_1mm"]),
         it(res["summary"]["replan_iter"])]]


def online_realtime(r: Callable[[str], dict]) -> Rows:
    res = r("online_latency")
    rows = []
    for key in ("realtime_default_worker", "realtime_process_worker", "realtime"):
        e = res[key]
        rows.append([f"`goal_worker=\"{e['goal_worker']}\"` ({e['goal_worker_kind']})",
                     f"{e['frames_late_over_one_period']} of {e['frames']}",
                     f"{e['stages_ms']['ik']['p50']:.2f} / {e['stages_ms']['ik']['p99']:.2f}",
                     f"{e['stages_ms']['rollout']['p99']:.2f}", f"{e['posterior_refresh_hz']:.1f}"])
    return ["goal worker", "frames late", "IK p50 / p99 (ms)", "rollout p99 (ms)", "posterior refreshes (Hz)"], rows


def scheduler_workers(r: Callable[[str], dict]) -> Rows:
    res = r("scheduler_workers")
    rows = []
    for run, best in res["best_ja_trajopt_s"].items():
        row = min((x for x in res["rows"] if x["run"] == run), key=lambda x: x["ja_trajopt_s"])
        same = all(x["same_results_as_first"] for x in res["rows"] if x["run"] == run)
        rows.append([run, f"{row['start_s']:.1f}", f"{best:.1f}", f"{row['cores_used']:.2f}",
                     f"{res['speed_up_vs_1_worker'][run]:.2f}", "yes" if same else "no"])
    return ["run", "cluster start (s)", f"{res['n_windows']} ja_trajopt windows (s)", "cores the run got",
            "speed-up vs 1 worker", "same results"], rows


def fuzz(r: Callable[[str], dict]) -> Rows:
    rows = []
    for parser, e in r("fuzz")["parsers"].items():
        c = e["counts"]
        rows.append([parser, f"{e['inputs']:,}", f"{c['ok']:,}", f"{c['humanpred_error']:,}",
                     str(c["other_exception"]), str(c["crash"]), str(c["hang"])])
    return ["parser", "mutated inputs", "read", "HumanPredError", "other exception", "crash", "hang"], rows


def stream_fuzz(r: Callable[[str], dict]) -> Rows:
    e = r("stream_fuzz")
    growth = e["rss_growth_mb"]
    return ["sequences", "seconds", "server exits", "tracebacks", "hangs (of probes)", "RSS growth after 100 (MB)",
            "target met"], [[f"{e['sequences']:,}", f"{e['seconds']:.0f}", "1" if e["server_exited_early"] else "0",
                             str(e["tracebacks"]), f"{e['hangs']} of {e['probes']}",
                             "-" if growth is None else f"{growth:.1f}", "yes" if e["target_met"] else "no"]]


def stream_latency(r: Callable[[str], dict]) -> Rows:
    res = r("stream_latency")
    rows = []
    for key, name in (("realtime", "120 Hz (real time)"), ("ten_times", "1200 Hz (10x)")):
        e = res[key]
        lag = e["lag_ms"] or {"p50": math.nan, "p99": math.nan}
        rows.append([name, f"{e['frames']:,}", f"{e['predictions']:,}", percent(e["ok_fraction"]), f"{e['skipped']:,}",
                     f"{lag['p50']:.1f}", f"{lag['p99']:.1f}", "-"])
    if "soak" in res:
        e = res["soak"]
        rows.append([f"soak, as fast as accepted ({e['frames'] / e['seconds']:.0f} Hz)", f"{e['frames']:,}", "-", "-",
                     "-", "-", "-", f"{e['rss_growth_mb']:.1f}"])
    stages = res["server_summary"]["latency_ms"]
    for stage in ("ik", "rollout", "goal_inference"):
        if stage in stages:
            rows.append([f"server stage: {stage}", "-", "-", "-", "-", f"{stages[stage]['p50']:.2f}",
                         f"{stages[stage]['p99']:.2f}", "-"])
    return ["frames sent at", "frames", "predictions", "ok", "skipped", "p50 (ms)", "p99 (ms)", "RSS growth (MB)"], rows


def stream_resample(r: Callable[[str], dict]) -> Rows:
    rows = [[f"{e['fps_in']:.0f} -> {e['fps_model']:.0f}", f"{e['lag_frames']:g} ({e['lag_ms']:.0f} ms)",
             str(e["context_frames"]), f"{e['rms_mm']:.3f}", f"{e['max_mm']:.3f}", f"{e['us_per_push']:.0f}"]
            for e in r("stream_resample")["rows"]]
    return ["input -> model (Hz)", "lag, model frames", "context, model frames", "RMS vs offline (mm)",
            "max (mm)", "CPU per sample (us)"], rows


@dataclass(frozen=True)
class Table:
    """A rendered table: the result files it reads (stems under benchmarks/results/) and how."""

    sources: tuple[str, ...]
    build: Callable[[Callable[[str], dict]], Rows]


_GEN = ("generalisation", "generalisation_sparse_wrist", "generalisation_sparse_arm",
        "generalisation_sparse_wrist_worst", "generalisation_sparse_wrist_guarded",
        "generalisation_sparse_arm_worst", "generalisation_sparse_arm_guarded", "generalisation_fit_wrist",
        "generalisation_fit_arm", "generalisation_fit_wrist_linear", "generalisation_fit_wrist_linear_folds8",
        "generalisation_fit_wrist_cv")
_TRAJOPT = ("trajopt_speed", "trajopt_speed_relative", "trajopt_speed_sparse", "trajopt_speed_d120")
TABLES: dict[str, Table] = {
    "paper_claims": Table(("reproduce_hdm05", "generalisation_fit_wrist", "reach_1s_hdm05_grabHighR",
                           "reach_1s_rates"),
                          paper_claims),
    "demo": Table(("demo",), demo),
    "reproduce_hdm05": Table(("reproduce_hdm05",), reproduce_hdm05),
    "reproduce_synthetic": Table(("reproduce_synthetic",), reproduce_synthetic),
    "reproduce_claims": Table(("reproduce_hdm05", "reproduce_synthetic"), reproduce_claims),
    "reach_1s": Table(("reach_1s_hdm05_grabHighR", "reach_1s_synthetic-reaches", "reproduce_hdm05"), reach_1s),
    "reach_1s_rates": Table(("reach_1s_rates",), reach_1s_rates),
    "representation_choice": Table(("representation_choice",), representation_choice),
    **{stem: Table((stem,), _generalisation(stem)) for stem in _GEN},
    **{stem: Table((stem,), _trajopt_speed(stem)) for stem in _TRAJOPT},
    "trajopt_peers": Table(("trajopt_peers",), trajopt_peers),
    "gp_speed": Table(("gp_speed",), gp_speed),
    "gp_rollout": Table(("gp_speed_rollout",), gp_rollout),
    "sparse_gp_speed": Table(("sparse_gp_speed",), sparse_gp_speed),
    "goal_inference": Table(("goal_inference",), goal_inference),
    "online_latency": Table(("online_latency",), online_latency),
    "online_realtime": Table(("online_latency",), online_realtime),
    "replan_latency": Table(("replan_latency",), replan_latency),
    "replan_agreement": Table(("replan_latency",), replan_agreement),
    "scheduler_workers": Table(("scheduler_workers",), scheduler_workers),
    "fuzz": Table(("fuzz",), fuzz),
    "stream_fuzz": Table(("stream_fuzz",), stream_fuzz),
    "stream_latency": Table(("stream_latency",), stream_latency),
    "stream_resample": Table(("stream_resample",), stream_resample),
}

