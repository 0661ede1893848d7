"""Eq. (5) in CasADi, solved by IPOPT, beside the structured SQP (humanpred.trajopt.solve) on the same problems.

The fitted exact GP is exported (training windows as encoded, normalised and centred, the ARD weights, alpha =
C^-1 Y, the inverse of the Cholesky factor of C for the variance, the encoding's normalisation, the prior mean's
affine map) and eq. (5) is written in CasADi symbols: the same decision variables (the scaled free states
Y = (X[:, free] - s_t) / u of :class:`humanpred.trajopt.TrajOptProblem`), the same mean, variance and
regularisation terms, the same goal (gp_trajopt on ``arm``: the wrist coordinates of the last state, a linear
equality). The graph is built once per (GP, horizon) with the window's past, its goal and its rollout as
parameters, so its construction (and CasADi's derivative generation) is timed apart from the solves.

Before any timing counts, the CasADi cost and gradient are compared with ``TrajOptProblem.cost_and_grad`` at
the start and at perturbed points of every window (relative agreement <= ``--agreement`` (1e-7), asserted).
Each window is then solved from the SQP's start (the bounded gp_multistep rollout) by the SQP (default options)
and by IPOPT with the exact AD Hessian and with ``hessian_approximation=limited-memory``, IPOPT stopping at the
SQP's own tolerances (its KKT bound of the window, constraint tolerance 1e-6) or at ``--max-ipopt-time``.
Reported per solver: iterations, time per solve, final cost against the SQP's, constraint violation, the
largest state difference to the SQP's solution, success.

    python benchmarks/trajopt_peers.py [--data PATH] [--size 300] [--horizons 30,120] [--windows 5]
        [--windows-long 3] [--max-ipopt-time 300] [--out benchmarks/results/trajopt_peers.json]
    python benchmarks/trajopt_peers.py --quick   (synthetic reaches, N = 40, D = 10, 2 windows)

Needs CasADi (``pip install humanpred[bench]``). Windows at D > 30 are the 1 s study's (whole test clips).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from humanpred._io import atomic_write_text
from humanpred.data.windows import make_windows
from humanpred.dynamics.encoding import resolve_window_encoding
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError, MissingDependencyError
from humanpred.evaluation.reproduce import dataset_label, load_reaches, resolve_data
from humanpred.evaluation.runner import standard_split
from humanpred.gp.exact import TrajectoryGP
from humanpred.trajopt import SQP, TrajOptProblem, solve
from humanpred.trajopt.optimality import kkt_residual, scaled_gradient, scaled_jacobian

sys.path.insert(0, str(Path(__file__).resolve().parent))  # trajopt_speed.py, also when loaded by path (tests)
import trajopt_speed as speed  # noqa: E402

METHOD = "gp_trajopt"  # state-space goal (linear); ja_trajopt's wrist goal needs the FK in CasADi symbols
SOLVERS = ("ipopt_exact", "ipopt_lbfgs")
ARGS_QUICK = {"data": ["synthetic-reaches"], "size": 40, "horizons": "10", "windows": 2, "windows_long": 2,
              "gp_iter": 5}


def _casadi() -> Any:
    try:
        import casadi
    except ImportError:
        raise MissingDependencyError("benchmarks/trajopt_peers.py needs CasADi: pip install 'humanpred[bench]' "
                                     "(or pip install casadi)") from None
    return casadi


@dataclass(frozen=True)
class GPExport:
    """What eq. (2), (3) of a fitted GPDynamics need, as plain arrays (T, d, N, F = T d; features f = t d + j).

    Attributes: ``relative`` (the window encoding), ``in_mean``, ``in_scale``, ``out_mean``, ``out_scale`` (d,),
    ``residual_weight`` (calibration's s), ``prior_A`` (d, F) and ``prior_b`` (d,) or None, ``mu`` (F,) the
    training windows' mean (normalised units), ``Zs`` (N, F) the centred training windows times sqrt(w),
    ``Zs_sq`` (N,) |Zs_i|^2, ``sqrt_w`` (F,), ``alpha`` (N, d) = C^-1 Y, ``L_inv`` (N, N) the
    inverse of C's Cholesky factor, ``alpha1``."""

    T: int
    d: int
    relative: bool
    in_mean: np.ndarray
    in_scale: np.ndarray
    out_mean: np.ndarray
    out_scale: np.ndarray
    residual_weight: float
    prior_A: np.ndarray | None  # noqa: N815 (the prior mean A w + b, as GPDynamics names it)
    prior_b: np.ndarray | None
    mu: np.ndarray
    Zs: np.ndarray
    Zs_sq: np.ndarray
    sqrt_w: np.ndarray
    alpha: np.ndarray
    L_inv: np.ndarray
    alpha1: float


def export_gp(dyn: GPDynamics) -> GPExport:
    """The fitted exact GP of ``dyn`` as :class:`GPExport` (InputError for a sparse GP or an unfitted model)."""
    from scipy.linalg import solve_triangular

    gp = dyn.gp_
    if not isinstance(gp, TrajectoryGP) or not gp.is_fitted:
        raise InputError(f"trajopt_peers exports a fitted exact GP (TrajectoryGP), got {type(gp).__name__}")
    T, d = dyn.history, dyn.dim_
    Xf = gp.X_train_.reshape(len(gp.X_train_), T * d)
    mu = Xf.mean(axis=0)
    sqrt_w = np.sqrt(gp.ard_weights())
    Zs = (Xf - mu) * sqrt_w
    prior = dyn.prior_
    return GPExport(
        T=T, d=d, relative=dyn.window_encoding == "relative", in_mean=dyn.in_mean_, in_scale=dyn.in_scale_,
        out_mean=dyn.out_mean_, out_scale=dyn.out_scale_, residual_weight=dyn.calibration_.residual_weight,
        prior_A=None if prior is None else prior.A.reshape(d, T * d), prior_b=None if prior is None else prior.b,
        mu=mu, Zs=Zs, Zs_sq=np.einsum("nf,nf->n", Zs, Zs), sqrt_w=sqrt_w,
        alpha=gp.alpha_, L_inv=solve_triangular(gp.L_, np.eye(len(Xf)), lower=True), alpha1=float(gp.alpha1_))


def gp_window_function(ex: GPExport) -> Any:
    """casadi.Function w (F,) -> (mean (d,), latent variance) of one window in state units: eqs. (2), (3)
    through the encoding and the prior as :class:`humanpred.dynamics.gp_next.GPNextState` (MX, dense products
    with the exported constants)."""
    ca = _casadi()
    T, d = ex.T, ex.d
    w = ca.MX.sym("w", T * d)
    last = w[(T - 1) * d :]
    rel = w - ca.repmat(last, T, 1) if ex.relative else w
    x = (rel - np.tile(ex.in_mean, T)) / np.tile(ex.in_scale, T)
    z = (x - ex.mu) * ex.sqrt_w
    d2 = ex.Zs_sq + ca.dot(z, z) - 2.0 * ca.mtimes(ca.DM(ex.Zs), z)  # |z_i - z|^2 expanded, as the GP's kernel
    k = ex.alpha1 * ca.exp(-0.5 * ca.fmax(d2, 0.0))  # eq. (1)
    y = ca.mtimes(ca.DM(ex.alpha.T), k)  # eq. (2), normalised
    mean = ex.out_mean + ex.out_scale * (ex.residual_weight * y)
    if ex.prior_A is not None:
        mean = mean + ca.mtimes(ca.DM(ex.prior_A), w) + ex.prior_b
    elif ex.relative:
        mean = mean + last
    var = ex.alpha1 - ca.sumsqr(ca.mtimes(ca.DM(ex.L_inv), k))  # eq. (3)
    return ca.Function("gp_next", [w], [mean, var])


@dataclass
class PeerNLP:
    """Eq. (5) of one (GP, horizon, goal coordinates) as a CasADi NLP over the scaled free states (D * nf,):
    parameters p = (past window (T d), goal target (g), the rollout's scaled free states (D * nf)).
    ``cost_grad`` evaluates (V, dV/dY) for a parameter vector; ``build_s`` is the graph's construction time."""

    nlp: dict[str, Any]
    cost_grad: Any
    n_y: int
    build_s: float


def build_nlp(pb: TrajOptProblem, ex: GPExport) -> PeerNLP:
    """The CasADi eq. (5) of problems shaped like ``pb`` (same dynamics, horizon, free coordinates, scale, gamma,
    regularisation and goal coordinates; no extra terms, no bounds)."""
    ca = _casadi()
    if pb.terms or pb.bounded or pb.goal is None or pb.model is not None:
        raise InputError("trajopt_peers builds eq. (5) with a state goal and no extra terms or bounds (gp_trajopt)")
    t0 = time.perf_counter()
    T, D, d = pb.T, pb.horizon, pb.dim
    free = np.flatnonzero(pb.free)
    nf, coords = len(free), pb.goal.constrained_coords(d)
    Yv, past, target = ca.MX.sym("Y", D * nf), ca.MX.sym("past", T * d), ca.MX.sym("goal", len(coords))
    Yroll = ca.MX.sym("Y_rollout", D * nf)
    Ym, Pm = ca.reshape(Yv, nf, D), ca.reshape(past, d, T)  # columns: steps (row-major flattening in numpy)
    P = np.zeros((d, nf))
    P[free, np.arange(nf)] = pb.scale[free]
    ref = Pm[:, T - 1]
    Xm = ca.repmat(ref, 1, D) + ca.mtimes(ca.DM(P), Ym)  # (d, D)
    S = ca.horzcat(Pm, Xm)
    W = ca.horzcat(*[ca.reshape(S[:, k : k + T], T * d, 1) for k in range(D)])  # window k, features t d + j
    M, V = gp_window_function(ex).map(D)(W)
    u = ca.repmat(ca.DM(pb.scale), 1, D)
    cost = ca.sumsqr((Xm - M) / u) + pb.gamma * ca.sum2(V)
    if pb.regularization > 0:
        dY = Ym - ca.reshape(Yroll, nf, D)
        cost = cost + pb.regularization * ca.sumsqr(ca.horzcat(dY[:, 0], dY[:, 1:] - dY[:, :-1]))
    g = Xm[coords.tolist(), D - 1] - target
    p = ca.vertcat(past, target, Yroll)
    cost_grad = ca.Function("cost_grad", [Yv, p], [cost, ca.gradient(cost, Yv)])
    return PeerNLP({"x": Yv, "p": p, "f": cost, "g": g}, cost_grad, D * nf, time.perf_counter() - t0)


def parameters(pb: TrajOptProblem) -> np.ndarray:
    """The NLP's parameter vector of problem ``pb``."""
    return np.concatenate([pb.window.ravel(), pb.goal.target, pb.to_scaled(pb.rollout).ravel()])


def check_agreement(pb: TrajOptProblem, peer: PeerNLP, rng: np.random.Generator, n_points: int, tol: float
                    ) -> dict[str, float]:
    """Cost and gradient (scaled states) of CasADi and ``pb`` at ``n_points`` points around the start, perturbed
    by N(0, 0.3^2) in units of the GP's output SD; AssertionError above relative ``tol`` (cost: |dV| / |V|,
    gradient: inf-norms). Not at the start itself: the rollout follows the GP mean, so its mean residuals and
    gradient there are the GP's rounding (an ill-conditioned C: ~1e-7 of the mean), which no two codes share."""
    p = parameters(pb)
    Y0 = pb.to_scaled(pb.initial_states())
    worst = {"cost_rel": 0.0, "grad_rel": 0.0}
    for _ in range(n_points):
        Y = Y0 + 0.3 * rng.standard_normal(Y0.shape)
        val, G = pb.cost_and_grad(pb.from_scaled(Y))
        g = scaled_gradient(pb, G)
        cv, cg = peer.cost_grad(Y.ravel(), p)
        worst["cost_rel"] = max(worst["cost_rel"], abs(float(cv) - val) / abs(val))
        worst["grad_rel"] = max(worst["grad_rel"], float(np.abs(np.asarray(cg).ravel() - g).max() / np.abs(g).max()))
    if worst["cost_rel"] > tol or worst["grad_rel"] > tol:
        raise AssertionError(f"CasADi eq. (5) differs from TrajOptProblem: {worst} > {tol:g}")
    return worst


# ---- solving ------------------------------------------------------------------------------------------------
def make_ipopt(peer: PeerNLP, solver: str, max_time: float, kkt_rtol: float, constraint_tol: float
               ) -> tuple[Any, float]:
    """IPOPT on ``peer`` (exact AD Hessian or limited-memory) and its construction time (s). The objective is
    divided by the parameter c = max(1, ||grad_Y V(X0)||_inf) and IPOPT's own scaling is off, so that its
    dual-infeasibility test ``tol`` = kkt_rtol is the SQP's stopping test; constr_viol_tol = the SQP's."""
    ca = _casadi()
    c = ca.MX.sym("c")
    nlp = {"x": peer.nlp["x"], "p": ca.vertcat(peer.nlp["p"], c), "f": peer.nlp["f"] / c, "g": peer.nlp["g"]}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_wall_time": float(max_time),
            "ipopt.max_iter": 3000, "ipopt.tol": kkt_rtol, "ipopt.constr_viol_tol": constraint_tol,
            "ipopt.nlp_scaling_method": "none"}
    if solver == "ipopt_lbfgs":
        opts["ipopt.hessian_approximation"] = "limited-memory"
    t0 = time.perf_counter()
    nlpsol = ca.nlpsol(solver, "ipopt", nlp, opts)
    return nlpsol, time.perf_counter() - t0


def kkt_at(pb: TrajOptProblem, X: np.ndarray) -> float:
    """The SQP's stationarity measure ||grad_Y L||_inf (least-squares multipliers) at states X (D, d)."""
    _, G = pb.cost_and_grad(X)
    A = scaled_jacobian(pb, pb.jacobians(X, pb.equalities()))
    C = scaled_jacobian(pb, pb.jacobians(X, pb.inequalities()))
    return kkt_residual(pb, X, scaled_gradient(pb, G), A, C, pb.residuals(X, pb.inequalities()))[0]


def ipopt_row(pb: TrajOptProblem, nlpsol: Any, sqp: Any) -> dict[str, Any]:
    """One IPOPT solve of ``pb`` from the SQP's start, scored as the SQP's result ``sqp`` is (humanpred's cost,
    violation and KKT residual at the returned states)."""
    from threadpoolctl import threadpool_limits

    Y0 = pb.to_scaled(pb.initial_states()).ravel()
    _, G0 = pb.cost_and_grad(pb.initial_states())
    c = max(1.0, float(np.abs(scaled_gradient(pb, G0)).max()))
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        sol = nlpsol(x0=Y0, p=np.append(parameters(pb), c), lbg=0.0, ubg=0.0)  # the goal: an equality
        wall = time.perf_counter() - t0
    st = nlpsol.stats()
    X = pb.from_scaled(np.asarray(sol["x"]).ravel())
    cost = pb.cost(X)
    kkt = kkt_at(pb, X)
    viol = max(pb.violation(X))
    return {"success": bool(st["success"]), "status": st["return_status"], "n_iter": int(st["iter_count"]),
            "time_s": wall, "times": {k[7:]: float(v) for k, v in st.items() if k.startswith("t_wall_nlp")},
            "cost": cost, "cost_rel_to_sqp": (cost - sqp.cost) / abs(sqp.cost), "violation": viol, "kkt": kkt,
            "meets_sqp_test": bool(kkt <= sqp.kkt_tolerance and viol <= SQP().constraint_tol),
            "max_state_diff_to_sqp": float(np.abs(X - sqp.states).max())}


def _windows(args: argparse.Namespace, reaches: dict[str, Any], test: Any, D: int) -> Any:
    """The test windows of horizon D: cut reaches up to D = 30, the 1 s study's onset windows beyond."""
    if D > 30:
        return speed._long_windows(reaches, METHOD, D, args.windows_long, args.seed)
    return make_windows(test.trajectories, speed.HISTORY, D, args.windows, args.seed)


def run_horizon(args: argparse.Namespace, dyn: GPDynamics, wins: Any, label: str) -> list[dict[str, Any]]:
    """Every window of ``wins`` by the SQP and both IPOPT modes: one summary row per solver, its solves in it."""
    D = wins.future.shape[1]
    problems = [speed._problem(dyn, METHOD, wins.past[b], wins.future[b]) for b in range(len(wins.past))]
    peer = build_nlp(problems[0], export_gp(dyn))
    rng = np.random.default_rng(args.seed)
    agreement = [check_agreement(pb, peer, rng, args.agreement_points, args.agreement) for pb in problems]
    print(f"{label} D={D}: CasADi agrees with TrajOptProblem to cost {max(a['cost_rel'] for a in agreement):.1e}, "
          f"gradient {max(a['grad_rel'] for a in agreement):.1e} (relative)", flush=True)
    sqp = [solve(pb) for pb in problems]
    solves: dict[str, list[dict[str, Any]]] = {"sqp": [speed._row(r) | {"cost_rel_to_sqp": 0.0} for r in sqp]}
    build = {"sqp": 0.0}
    for name in args.solvers.split(","):
        cap = args.max_ipopt_time if D > 30 else args.max_ipopt_time_short
        nlpsol, build[name] = make_ipopt(peer, name, cap, SQP().kkt_rtol, SQP().constraint_tol)
        solves[name] = [ipopt_row(pb, nlpsol, r) for pb, r in zip(problems, sqp, strict=True)]
    base = {"data": label, "method": METHOD, "N": dyn.n_windows_, "D": D, "n_var": peer.n_y,
            "graph_build_s": peer.build_s, "agreement": agreement, "load_average": list(os.getloadavg())}
    sqp_t = np.array([r["time_s"] for r in solves["sqp"]])
    rows = []
    for name, rs in solves.items():
        t = np.array([r["time_s"] for r in rs])
        rows.append(base | {"solver": name, "solver_build_s": build[name], "n": len(rs),
                            "success": float(np.mean([r["success"] for r in rs])),
                            "iter_median": float(np.median([r["n_iter"] for r in rs])),
                            "time_median_s": float(np.median(t)),
                            "time_ratio_to_sqp_median": float(np.median(t / sqp_t)),
                            "cost_rel_to_sqp_max": float(max(r["cost_rel_to_sqp"] for r in rs)),
                            "cost_rel_to_sqp_min": float(min(r["cost_rel_to_sqp"] for r in rs)),
                            "state_diff_to_sqp_max": float(max(r.get("max_state_diff_to_sqp", 0.0) for r in rs)),
                            "violation_max": float(max(r["violation"] for r in rs)), "solves": rs})
        print(_line(rows[-1]), flush=True)
    return rows


TABLE_HEAD = ("| data | N | D | solver | windows | success | iterations (median) | time median (s) | x SQP (median) "
              "| cost vs SQP (min / max rel.) | max abs(X - X_sqp) | max violation | build (s) |\n"
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def _line(r: dict[str, Any]) -> str:
    build = r["graph_build_s"] + r["solver_build_s"] if r["solver"] != "sqp" else 0.0
    return (f"| {r['data']} | {r['N']} | {r['D']} | {r['solver']} | {r['n']} | {r['success']:.0%} | "
            f"{r['iter_median']:.0f} | {r['time_median_s']:.3g} | {r['time_ratio_to_sqp_median']:.3g} | "
            f"{r['cost_rel_to_sqp_min']:+.1e} / {r['cost_rel_to_sqp_max']:+.1e} | {r['state_diff_to_sqp_max']:.1e} | "
            f"{r['violation_max']:.1e} | {build:.2f} |")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Every (data, horizon) of ``args``; the JSON is written after each horizon (a cut run keeps its rows)."""
    rows: list[dict[str, Any]] = []
    out = {"command": args.command, "config": _config(args), "rows": rows, "markdown": ""}
    for spec in args.data:
        label = dataset_label(resolve_data(spec))
        reaches = load_reaches(resolve_data(spec), args.seed)
        rep = speed.METHODS[METHOD]
        train, test, _ = standard_split(reaches[rep], args.seed)
        t0 = time.perf_counter()
        dyn = GPDynamics(history=speed.HISTORY, seed=args.seed, max_windows=args.size,
                         window_encoding=resolve_window_encoding(args.window_encoding, rep),
                         gp_options={"max_iter": args.gp_iter}).fit(train.trajectories)
        print(f"{label}: GP fitted on {dyn.n_windows_} windows in {time.perf_counter() - t0:.1f} s", flush=True)
        for D in (int(h) for h in args.horizons.split(",")):
            rows += run_horizon(args, dyn, _windows(args, reaches, test, D), label)
            out["markdown"] = "\n".join([TABLE_HEAD, *map(_line, rows)])
            atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    print(out["markdown"])
    print(f"wrote {args.out}")
    return out


def _config(args: argparse.Namespace) -> dict[str, Any]:
    import casadi

    keys = ("data", "size", "horizons", "windows", "windows_long", "solvers", "max_ipopt_time",
            "max_ipopt_time_short", "agreement", "agreement_points", "gp_iter", "window_encoding", "seed", "quick")
    return {**{k: getattr(args, k) for k in keys}, "method": METHOD, "history": speed.HISTORY,
            "sqp": "humanpred.trajopt.solve(problem) (SQP defaults)", "casadi": casadi.__version__,
            "ipopt_options": {"tol": SQP().kkt_rtol, "constr_viol_tol": SQP().constraint_tol,
                              "nlp_scaling_method": "none", "objective_scale": "1 / max(1, ||grad_Y V(X0)||_inf)"},
            "machine": platform.platform(), "cpu_count": os.cpu_count(), "load_average_start": list(os.getloadavg()),
            "command": args.command}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", help="a reach folder or synthetic-reaches (repeat; default hdm05)")
    ap.add_argument("--size", type=int, default=300, help="GP training windows N")
    ap.add_argument("--horizons", default="30,120", help="D, comma-separated (D > 30: the 1 s study's windows)")
    ap.add_argument("--windows", type=int, default=5, help="test windows at D <= 30")
    ap.add_argument("--windows-long", type=int, default=3, help="test windows at D > 30")
    ap.add_argument("--solvers", default=",".join(SOLVERS), help=f"IPOPT modes among {', '.join(SOLVERS)}")
    ap.add_argument("--max-ipopt-time", type=float, default=300.0, help="IPOPT wall-time cap per solve at D > 30 (s)")
    ap.add_argument("--max-ipopt-time-short", type=float, default=120.0, help="the same at D <= 30 (s)")
    ap.add_argument("--agreement", type=float, default=1e-7, help="largest relative cost / gradient difference")
    ap.add_argument("--agreement-points", type=int, default=3, help="perturbed points per window checked")
    ap.add_argument("--gp-iter", type=int, default=30, help="hyperparameter optimiser iterations")
    ap.add_argument("--window-encoding", default="absolute", choices=["absolute", "relative", "auto"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="synthetic reaches, N = 40, D = 10, 2 windows (tests)")
    ap.add_argument("--out", default=os.path.join("benchmarks", "results", "trajopt_peers.json"))
    args = ap.parse_args(argv)
    args.command = shlex.join(["python", "benchmarks/trajopt_peers.py", *(sys.argv[1:] if argv is None else argv)])
    if args.quick:
        for k, v in ARGS_QUICK.items():
            setattr(args, k, v)
    args.data = args.data or ["hdm05"]
    bad = set(args.solvers.split(",")) - set(SOLVERS)
    if bad:
        ap.error(f"--solvers: unknown {sorted(bad)}; valid: {', '.join(SOLVERS)}")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    _casadi()
    return run(parse_args(argv))


if __name__ == "__main__":
    main()
