"""Symmetric banded matrices in LAPACK's lower band storage: the SQP's Gauss-Newton Hessian without the
n x n zeros ((u + 1) n entries for bandwidth u: with n = 1,800 and u = 142, 0.26 M instead of 3.2 M).

Storage: ``ab`` (u + 1, n) with ``ab[o, j] = H[j + o, j]`` (entries past the matrix end are zero), what
scipy.linalg.cholesky_banded(lower=True) factorises and BLAS dsbmv multiplies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import as_strided
from scipy.linalg import cholesky_banded
from scipy.linalg.blas import dsbmv

__all__ = ["SymBand", "band_blocks", "sum_gram_blocks", "add_coordinate_blocks"]


@dataclass
class SymBand:
    """A symmetric (n, n) matrix of bandwidth u, stored as ``ab`` (u + 1, n) (see the module docstring)."""

    ab: np.ndarray
    #: banded Cholesky factors by fixed set (see :meth:`cholesky`); cleared by every in-place change
    _factors: dict[bytes | None, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    @property
    def u(self) -> int:
        return self.ab.shape[0] - 1

    @property
    def n(self) -> int:
        return self.ab.shape[1]

    @classmethod
    def zeros(cls, n: int, u: int) -> SymBand:
        return cls(np.zeros((min(u, n - 1) + 1, n)))

    @classmethod
    def from_dense(cls, H: np.ndarray, u: int) -> SymBand:
        """The band of a symmetric H (n, n); entries beyond bandwidth u are dropped."""
        n = H.shape[0]
        ab = np.zeros((min(u, n - 1) + 1, n))
        for o in range(ab.shape[0]):
            ab[o, : n - o] = np.diagonal(H, -o)
        return cls(ab)

    def dense(self) -> np.ndarray:
        """The full (n, n) matrix."""
        n = self.n
        H = np.zeros((n, n))
        for o in range(self.ab.shape[0]):
            d = self.ab[o, : n - o]
            H[np.arange(o, n), np.arange(n - o)] = d
            H[np.arange(n - o), np.arange(o, n)] = d
        return H

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """H @ x for x (n,) (BLAS dsbmv)."""
        return dsbmv(self.u, 1.0, self.ab, np.asarray(x, dtype=np.float64), lower=1)

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        return self.matvec(x)

    def copy(self) -> SymBand:
        return SymBand(self.ab.copy())

    def diagonal(self) -> np.ndarray:
        return self.ab[0]

    def add_diagonal(self, v: float | np.ndarray) -> SymBand:
        """In place: H += diag(v) (v scalar or (n,)); returns self."""
        self.ab[0] += v
        self._factors.clear()
        return self

    def cholesky(self, fixed: np.ndarray | None = None) -> np.ndarray:
        """The lower banded Cholesky factor (scipy.linalg.cholesky_banded) of this matrix, or of
        :meth:`fixed` (``fixed``) when any variable is fixed; kept, so that the SQP's QPs that share a
        Hessian and a working set factorise it once. Raises scipy.linalg.LinAlgError if not positive definite."""
        key = fixed.tobytes() if fixed is not None and fixed.any() else None
        cb = self._factors.get(key)
        if cb is None:
            cb = cholesky_banded(self.ab if key is None else self.fixed(fixed).ab, lower=True)
            self._factors[key] = cb
        return cb

    def add_block(self, a: int, M: np.ndarray) -> SymBand:
        """In place: H[a : a + m, a : a + m] += M for a symmetric M (m, m), m - 1 <= u; returns self."""
        m = M.shape[0]
        self.ab[:m, a : a + m] += band_blocks(M[None])[0]
        self._factors.clear()
        return self

    def fixed(self, fixed: np.ndarray) -> SymBand:
        """A copy with the rows and columns of the ``fixed`` (n,) bool variables replaced by the identity's."""
        ab = self.ab.copy()
        idx = np.flatnonzero(fixed)
        ab[:, idx] = 0.0  # column j's entries below the diagonal: rows j + o
        o = np.arange(1, ab.shape[0])[:, None]
        j = idx[None, :] - o  # row idx's entries left of the diagonal: ab[o, idx - o]
        keep = j >= 0
        ab[np.broadcast_to(o, j.shape)[keep], j[keep]] = 0.0
        ab[0, idx] = 1.0
        return SymBand(ab)


def band_blocks(M: np.ndarray) -> np.ndarray:
    """Lower band forms of a batch of symmetric blocks M (G, m, m): B (G, m, m), B[k, o, j] = M[k, j + o, j]
    for j + o < m, else 0 (one strided view of a padded copy, no loop over the diagonals)."""
    G, m, _ = M.shape
    P = np.zeros((G + 1, m, m))
    P[:G] = M
    s = P.strides
    B = as_strided(P, shape=(G, m, m), strides=(s[0], s[1], s[1] + s[2]), writeable=False)
    return B * (np.add.outer(np.arange(m), np.arange(m)) < m)


def sum_gram_blocks(parts: list[tuple[np.ndarray, np.ndarray]], n_past: int, n_states: int, nf: int) -> SymBand:
    """sum_k J_k^T J_k of window residual Jacobians as one SymBand over the last ``n_states`` of a sequence of
    ``n_past + n_states`` states of ``nf`` coordinates each (the first ``n_past`` are dropped), without forming
    the J_k^T J_k (they would hold the upper block triangle too).

    Args:
        parts: (J, starts) pairs: J (G, r, w, nf) the Jacobians of G windows' r residuals w.r.t. the w
            consecutive states starts[k] .. starts[k] + w - 1 of the sequence; starts (G,) distinct within a pair.

    By block diagonals: with Q[s, t] = J_k[:, t] for the window k whose t-th state is s (zero where there is
    none), the block (s + o, s) of the sum is sum_t Q[s + o, t + o]^T Q[s, t], i.e. for each offset o one batched
    product over the states s of contraction length (w - o) r, written straight into state-block storage (no
    scatter of per-window blocks) and only for the variables' states s >= n_past: fewer, larger BLAS products
    than summing per-window blocks by slices.
    """
    if not parts:
        return SymBand.zeros(n_states * nf, nf - 1)
    w_max = max(J.shape[2] for J, _ in parts)
    S = n_past + n_states
    Hb = np.zeros((w_max, S, nf, nf))
    for J, starts in parts:
        G, r, w, _ = J.shape
        st = np.asarray(starts, dtype=int)
        Q = np.zeros((S, w, r, nf))  # Q[s, t] = J[k, :, t] for the window k with st[k] + t = s
        for t in range(w):
            Q[st + t, t] = J[:, :, t]
        for o in range(min(w, n_states)):
            m = n_states - o  # the variables' states s = n_past .. S - o - 1 as columns of the block (s + o, s)
            A = Q[n_past + o :, o:].reshape(m, (w - o) * r, nf)
            B = Q[n_past : S - o, : w - o].reshape(m, (w - o) * r, nf)
            Hb[o, n_past : S - o] += np.matmul(A.transpose(0, 2, 1), B)
    idx = _band_gather(n_states, nf, w_max, n_past)
    return SymBand(np.append(Hb.ravel(), 0.0)[idx])


@lru_cache(maxsize=32)
def _band_gather(n_states: int, nf: int, w: int, n_past: int) -> np.ndarray:
    """Flat indices into the state-block storage of :func:`sum_gram_blocks` (its last element: a zero)
    for every entry of the scalar lower band storage (u + 1, n), u = w nf - 1."""
    n, S = n_states * nf, n_past + n_states
    u = min(w * nf - 1, n - 1)
    o, j = np.arange(u + 1)[:, None], np.arange(n)[None, :]
    i = j + o
    p, c, q, r = j // nf, j % nf, i // nf, i % nf
    od = q - p
    idx = (((od * S + p + n_past) * nf + r) * nf) + c
    idx = np.where((i < n) & (od < w), idx, w * S * nf * nf)
    idx.flags.writeable = False
    return idx


def add_coordinate_blocks(H: SymBand, start: np.ndarray, blocks: np.ndarray, n_past: int, free: np.ndarray,
                          scale: np.ndarray) -> SymBand:
    """In place: H += the curvature of coordinate-wise time blocks (trajopt's ``CoordinateBlocks``) in the
    scaled free states Y = (X[:, free] - ref) / scale: blocks (G, d, w, w) over the states start[g] .. start[g]
    + w - 1 of a sequence whose first ``n_past`` states are not variables (their rows are dropped), coordinate j
    scaled by scale[j]^2 and dropped unless free[j]. H is over the variables' (state, free coordinate) pairs,
    state-major. Returns H."""
    G, d, w, _ = blocks.shape
    fpos = np.cumsum(free) - 1  # position of each free coordinate among the free ones
    nf = int(free.sum())
    t1, t2 = np.tril_indices(w)  # lower triangle: the later state is the row
    p1 = np.asarray(start)[:, None] + t1[None] - n_past  # (G, e) variable states
    p2 = np.asarray(start)[:, None] + t2[None] - n_past
    jj = np.flatnonzero(free)
    vals = blocks[:, jj][:, :, t1, t2] * (scale[jj] ** 2)[None, :, None]  # (G, nf, e)
    rows = p1[:, None, :] * nf + fpos[jj][None, :, None]
    cols = p2[:, None, :] * nf + fpos[jj][None, :, None]
    keep = (np.broadcast_to(p2[:, None, :], rows.shape) >= 0) & ((rows - cols) <= H.u)
    flat = (rows - cols)[keep] * H.n + cols[keep]  # into ab (u + 1, n): ab[o, j] = H[j + o, j]
    H.ab += np.bincount(flat, weights=vals[keep], minlength=H.ab.size).reshape(H.ab.shape)
    H._factors.clear()
    return H
