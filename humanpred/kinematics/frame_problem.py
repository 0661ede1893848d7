"""One frame's IK least-squares problem and its bounded Levenberg-Marquardt solver (see :mod:`.ik`).

:class:`FrameProblem` is shared by :func:`humanpred.kinematics.ik.fit_ik` (offline, frame by frame) and
:class:`humanpred.online.reach_frame.StreamIK` (warm-started per frame of a stream, a real-time budget), so
that the stream's joint angles are those of the offline IK the models are trained on. Everything that does
not change within a frame is set up once (per problem, or per set of finite targets): the per-iteration
work is the model evaluation (:class:`~humanpred.kinematics.model.FrameKinematics`, the Jacobian of the free
columns only) and a few small numpy operations.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv

from humanpred.kinematics.model import FrameKinematics, HumanModel

__all__ = ["FrameProblem"]


def _slice_if_contiguous(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a run of consecutive indices (a view instead of a fancy-index copy)."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


class FrameProblem:
    """One frame's IK least-squares problem (weighted target positions, posture and smoothness rows) and its
    bounded Levenberg-Marquardt solver :meth:`solve_lm`; set a frame with :meth:`set_frame`. Shared by
    :func:`~humanpred.kinematics.ik.fit_ik` (offline) and :class:`humanpred.online.reach_frame.StreamIK`
    (warm-started per frame). The weights and ``free``, ``posture_rows``, ``posture_weight`` and
    ``smooth_weight`` are fixed at construction."""

    def __init__(self, model: HumanModel, ids: list[int], weights: np.ndarray, free: np.ndarray,
                 posture_rows: np.ndarray, posture_weight: float, smooth_weight: float) -> None:
        self.model, self.ids, self.w, self.free = model, ids, weights, free
        self.posture_rows = posture_rows  # positions within `free` of the regularised joints
        self.pw, self.sw = posture_weight, smooth_weight
        self.q = np.zeros(model.nq)
        self._x: np.ndarray | None = None
        # the solver's per-problem constants
        nf = free.size
        self._rows = _slice_if_contiguous(np.asarray(posture_rows, dtype=np.intp))
        self._free_posture = free[posture_rows]  # indices in q of the regularised joints
        self._pw2, self._sw2 = float(posture_weight) ** 2, float(smooth_weight) ** 2
        self._reg = np.full(nf, self._sw2)  # the diagonal of the posture and smoothness rows' J^T J
        self._reg[posture_rows] += self._pw2
        self._per_mask: dict[bytes, tuple[FrameKinematics, np.ndarray | None]] = {}
        self._gram_buffer = self._square_buffer(nf, "C")  # J^T W J + the regularisation, and its diagonal
        self._damped: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @staticmethod
    def _square_buffer(n: int, order: str) -> tuple[np.ndarray, np.ndarray]:
        A = np.empty((n, n), order=order)  # type: ignore[call-overload]
        return A, A.reshape(-1, order=order)[:: n + 1]  # (the diagonal: a view, the same in either order)

    def _damped_buffer(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """An (n, n) column-major buffer (LAPACK's layout: dposv works on it in place) and its diagonal."""
        got = self._damped.get(n)
        if got is None:
            got = self._damped[n] = self._square_buffer(n, "F")
        return got

    def set_frame(self, q_base: np.ndarray, target: np.ndarray, mask: np.ndarray,
                  q_ref: np.ndarray, q_prev: np.ndarray) -> None:
        self.q = q_base.copy()
        self.target, self.mask = target, mask
        self.ref = q_ref[self._free_posture]
        self.prev = q_prev[self.free]
        self._x = None

    def _eval(self, x: np.ndarray) -> None:
        if self._x is not None and np.array_equal(x, self._x):
            return
        self.q[self.free] = x
        P, J = self.model.positions_and_jacobians_at_ids(self.ids, self.q)
        m = self.mask
        w = self.w[m][:, None]
        r = [((P[m] - self.target[m]) * w).reshape(-1)]
        jac = [(J[m][:, :, self.free] * w[:, :, None]).reshape(-1, self.free.size)]
        nf = self.free.size
        if self.pw > 0 and self.posture_rows.size:
            r.append(self.pw * (x[self.posture_rows] - self.ref))
            jac.append(self.pw * np.eye(nf)[self.posture_rows])
        if self.sw > 0:
            r.append(self.sw * (x - self.prev))
            jac.append(self.sw * np.eye(nf))
        self._r, self._J = np.concatenate(r), np.vstack(jac)
        self._x = x.copy()

    def fun(self, x: np.ndarray) -> np.ndarray:
        self._eval(x)
        return self._r

    def jac(self, x: np.ndarray) -> np.ndarray:
        self._eval(x)
        return self._J

    def _for_mask(self, mask: np.ndarray) -> tuple[FrameKinematics, np.ndarray | None]:
        """The evaluator of the finite targets' frames (free columns) and their flattened squared weights
        (None when all are 1, which leaves the products unchanged), kept per mask."""
        key = mask.tobytes()
        got = self._per_mask.get(key)
        if got is None:
            ids = [i for i, k in zip(self.ids, mask, strict=True) if k]
            w2r = np.repeat(np.asarray(self.w, dtype=np.float64)[mask] ** 2, 3)  # (3k,)
            got = self._per_mask[key] = (self.model.frame_kinematics(ids, self.free),
                                         None if np.all(w2r == 1.0) else w2r)
        return got

    def solve_lm(self, x0: np.ndarray, lb: np.ndarray, ub: np.ndarray, max_nfev: int,
                 xtol: float = 1e-7, ftol: float = 1e-4, ftol_abs: float = 1e-11, mu0: float = 1e-6,
                 ) -> tuple[np.ndarray, bool, int]:
        """Bounded Levenberg-Marquardt on the normal equations: returns (x, converged, nfev).

        Variables at a bound whose gradient pushes outward are held there for the step; the others take
        the damped Gauss-Newton step, clipped into the bounds. Stops when the step is below ``xtol``
        (rad or m) or an accepted step lowers the cost (sum of squared residual rows, m^2) by less than
        ``ftol * cost + ftol_abs``: the near-redundant trunk directions need not converge further, since
        they barely change the positions, and the next frame's warm start carries on from there. ``mu0``: the
        starting damping; the final one is left in ``self.mu_`` (a stream starts each frame from the last),
        the unweighted target-position errors (finite targets, (k, 3), m) at the returned x in
        ``self.errors_``, and the configuration (the frame's ``q_base`` with x in the free joints) in ``self.q``.
        """
        kin, w2r = self._for_mask(self.mask)
        free, nf = self.free, self.free.size
        tgt = self.target[self.mask].reshape(-1)
        wref = self._sw2 * self.prev  # the regularisation's pull: J_reg^T r_reg = reg * x - wref
        wref[self._rows] += self._pw2 * self.ref
        q = self.q
        x = np.minimum(np.maximum(x0, lb), ub)  # np.clip's values, without its overhead
        q[free] = x
        P, J = kin.positions_and_jacobians(q)
        e = P.reshape(-1) - tgt
        cost = self._cost(x, e, w2r)
        mu, nfev, fresh, converged = float(mu0), 1, True, False
        while nfev < max_nfev:
            if fresh:  # the Gauss-Newton model at x: rebuilt after an accepted step only, not after a rejected one
                gn = self._gauss_newton(x, e, J, w2r, wref, lb, ub)
                if gn is None:  # every variable held at a bound
                    converged = True
                    break
                fresh = False
            step, sf = self._damped_step(gn, mu, x)
            # the Gauss-Newton model's decrease (x2: the cost has no 1/2): below the tolerance this step is the
            # last one, taken if it does not raise the cost (a minimum is not probed by raising the damping)
            last = -(2.0 * float(gn.g @ sf) + float(sf @ gn.H @ sf)) < ftol * cost + ftol_abs
            x_new = np.minimum(np.maximum(x + step, lb), ub)
            q[free] = x_new
            e_new = kin.positions(q).reshape(-1) - tgt
            nfev += 1
            cost_new = self._cost(x_new, e_new, w2r)
            if last:
                converged = True
                if cost_new <= cost:
                    x, e = x_new, e_new
                break
            if cost_new <= cost:
                # the step is below xtol when every |component| is (max(|step|) < xtol, NaN-safe)
                done = (cost - cost_new < ftol * cost + ftol_abs
                        or np.count_nonzero(np.abs(x_new - x) < xtol) == nf)
                x, cost, e = x_new, cost_new, e_new
                mu = max(mu / 4.0, 1e-9)
                if done:
                    converged = True
                    break
                P, J = kin.positions_and_jacobians(q)
                fresh = True
            else:
                mu *= 8.0
                if mu > 1e6:
                    converged = True  # no decrease possible: at a (bounded) minimum
                    break
        q[free] = x
        self.mu_, self.errors_ = mu, e.reshape(-1, 3)
        return x, converged, nfev

    def _cost(self, x: np.ndarray, e: np.ndarray, w2r: np.ndarray | None) -> float:
        """The sum of squared residual rows (m^2) at x, with e the flattened position errors (3k,)."""
        dp = x[self._rows] - self.ref
        c = float(e @ e) if w2r is None else float(e @ (w2r * e))
        c += self._pw2 * float(dp @ dp)
        if self._sw2:
            dx = x - self.prev
            c += self._sw2 * float(dx @ dx)
        return c

    # (np.count_nonzero rather than any/all/max: the same numbers at half the call overhead on these small
    # arrays. Products by @, not ndarray.dot / np.dot: those release the interpreter lock around BLAS, and with
    # a goal-inference thread running each release can cost the frame the 5 ms switch interval)
    def _gauss_newton(self, x: np.ndarray, e: np.ndarray, J: np.ndarray, w2r: np.ndarray | None,
                      wref: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> _GaussNewton | None:
        """The Gauss-Newton model at x restricted to the variables not held at a bound; None when all are held.

        J: (3k, nf), the free columns. WJ is a new array also for unit weights, since numpy's WJ.T @ J of one
        buffer takes BLAS syrk, whose rounding differs from the weighted case's gemm.
        """
        nf = self.free.size
        H, H_diag = self._gram_buffer
        WJ = J.copy(order="F") if w2r is None else w2r[:, None] * J
        g = WJ.T @ e + self._reg * x - wref
        np.matmul(WJ.T, J, out=H)
        H_diag += self._reg
        at_lb, at_ub = x <= lb, x >= ub
        held = None
        if np.count_nonzero(at_lb) or np.count_nonzero(at_ub):
            f = ~((at_lb & (g > 0)) | (at_ub & (g < 0)))  # not held at a bound
            n_f = np.count_nonzero(f)
            if not n_f:
                return None
            if n_f != nf:
                held = f
        if held is None:  # (H is not written to: the damped copy is)
            Hf, Hf_diag = self._damped_buffer(nf)
            return _GaussNewton(H, g, -g, 1.0 + H_diag, Hf, Hf_diag, None)
        fi = np.flatnonzero(held)
        H_gn, gf = H[fi[:, None], fi], g[fi]
        Hf, Hf_diag = self._damped_buffer(fi.size)
        # solving with -g gives -(H^-1 g) exactly: negation commutes with rounding
        return _GaussNewton(H_gn, gf, -gf, 1.0 + H_gn.diagonal(), Hf, Hf_diag, held)

    @staticmethod
    def _damped_step(gn: _GaussNewton, mu: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(step in all free variables, step in the unheld ones) of the damped model ``(H + mu D) s = -g``."""
        np.copyto(gn.damped, gn.H)
        diag = gn.damped_diag  # a view of the buffer's diagonal
        diag += mu * gn.damp
        _, sf, info = dposv(gn.damped, gn.neg_g, overwrite_a=1)  # Cholesky solve, in place in the buffer
        if info != 0:
            sf = -np.linalg.lstsq(gn.H + np.diag(mu * gn.damp), gn.g, rcond=None)[0]
        if gn.unheld is None:
            return sf, sf
        step = np.zeros_like(x)
        step[gn.unheld] = sf
        return step, sf


class _GaussNewton(NamedTuple):
    """The Gauss-Newton model of :meth:`FrameProblem.solve_lm` at one x, over the variables not held at a bound.

    H: J^T W J + the regularisation's diagonal; g the gradient (half of it: the cost has no 1/2), neg_g = -g;
    damp: the Levenberg-Marquardt scaling 1 + diag(H); damped / damped_diag: the column-major buffer of
    H + mu * damp and its diagonal; unheld: the mask of those variables in ``free`` (None: all of them).
    """

    H: np.ndarray
    g: np.ndarray
    neg_g: np.ndarray
    damp: np.ndarray
    damped: np.ndarray
    damped_diag: np.ndarray
    unheld: np.ndarray | None
