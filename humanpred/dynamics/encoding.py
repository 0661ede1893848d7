"""Window encodings: how a window of past states becomes a model input, shared by the GP and the LSTM.

Two encodings (the setting ``window_encoding``):

- ``"absolute"`` (the paper): the input is the window as it is; the reference state is 0.
- ``"relative"``: the input is the window minus its last state s_t (the reference), so a model learns the
  motion, not where it happens; the output is added back to s_t.

Both are followed by per-dimension normalisation (mean and standard deviation over the training windows,
the standard deviation floored at :data:`STD_FLOOR`), so models always see unit-scale inputs and outputs.
Every map is affine in the window, so the gradients trajectory optimisation needs pass through them exactly
(:meth:`WindowEncoding.input_gradient`).

Shapes: windows (B, T, d) in state units (metres, radians); outputs (B, d).
"""

from __future__ import annotations

import numpy as np

from humanpred.errors import InputError, UnknownNameError

WINDOW_ENCODINGS = ("absolute", "relative")
STD_FLOOR = 1e-8  # normalisation floor for constant dimensions (e.g. segment lengths), in state units


def resolve_window_encoding(window_encoding: str, representation: str) -> str:
    """The one "auto" rule: absolute for the 1-D synthetic ``state`` data, relative for mocap.

    Chosen by benchmarks/representation_choice.py (results/representation_choice.json): on the paper's
    synthetic data relative rollouts drift (they cannot know the level the splines live at); on reaches
    relative windows generalise across where the arm is. Any other value is checked and returned as it is.
    """
    if window_encoding == "auto":
        return "absolute" if representation == "state" else "relative"
    check_window_encoding(window_encoding)
    return window_encoding


def check_window_encoding(window_encoding: str) -> str:
    """``window_encoding`` if it is one of :data:`WINDOW_ENCODINGS`, else UnknownNameError listing them."""
    if window_encoding not in WINDOW_ENCODINGS:
        raise UnknownNameError("window encoding", str(window_encoding), WINDOW_ENCODINGS)
    return window_encoding


class WindowEncoding:
    """The affine map between windows / next states in state units and normalised model inputs / outputs.

    input  x = (w - r(w) - in_mean) / in_scale                (B, T, d)
    output y = (s_{t+1} - r(w) - out_mean) / out_scale        (B, d)

    with r(w) the reference state (0 for absolute, s_t for relative).

    Args:
        kind: ``"absolute"`` or ``"relative"``.
        normalize: per-dimension standardisation; False keeps means 0 and scales 1.
        center_outputs: subtract the mean output (False: outputs are only scaled, by their root mean
            square; used when a prior mean function already predicts the output).

    Learned in :meth:`fit`: ``in_mean_``, ``in_scale_``, ``out_mean_``, ``out_scale_`` (d,).
    """

    def __init__(self, kind: str = "absolute", normalize: bool = True, center_outputs: bool = True) -> None:
        self.kind = check_window_encoding(kind)
        self.normalize = bool(normalize)
        self.center_outputs = bool(center_outputs)

    def reference(self, windows: np.ndarray) -> np.ndarray:
        """The reference state subtracted from inputs and added to outputs: (B, d)."""
        if self.kind == "relative":
            return windows[:, -1, :]
        return np.zeros((windows.shape[0], windows.shape[2]))

    def time_matrix(self, T: int) -> np.ndarray:
        """E (T, T) with relative_windows(w)[t] = sum_u E[t, u] w[u] for each coordinate: the identity for
        absolute windows; I - 1 e_{T-1}^T for relative ones (their last row is zero)."""
        E = np.eye(T)
        if self.kind == "relative":
            E[:, -1] -= 1.0
        return E

    def relative_windows(self, windows: np.ndarray) -> np.ndarray:
        """Windows minus their reference state (before normalisation): (B, T, d)."""
        if self.kind == "relative":
            return windows - windows[:, -1:, :]
        return windows

    def fit(self, windows: np.ndarray, outputs: np.ndarray) -> WindowEncoding:
        """Normalisation from training windows (N, T, d) and their raw outputs (N, d) (next state minus any
        prior mean, before the reference is removed)."""
        if windows.ndim != 3 or outputs.shape != (windows.shape[0], windows.shape[2]):
            raise InputError(f"windows {windows.shape} and outputs {outputs.shape} do not match; expected "
                             "(N, T, d) and (N, d)")
        d = windows.shape[2]
        self.in_mean_, self.in_scale_ = np.zeros(d), np.ones(d)
        self.out_mean_, self.out_scale_ = np.zeros(d), np.ones(d)
        if self.normalize:
            rel_in = self.relative_windows(windows).reshape(-1, d)
            rel_out = outputs - self.reference(windows)
            self.in_mean_ = rel_in.mean(0)
            self.in_scale_ = np.maximum(rel_in.std(0), STD_FLOOR)
            if self.center_outputs:
                self.out_mean_ = rel_out.mean(0)
                self.out_scale_ = np.maximum(rel_out.std(0), STD_FLOOR)
            else:
                self.out_scale_ = np.maximum(np.sqrt(np.mean(rel_out**2, axis=0)), STD_FLOOR)
        return self

    def set_state(self, in_mean: np.ndarray, in_scale: np.ndarray, out_mean: np.ndarray,
                  out_scale: np.ndarray) -> WindowEncoding:
        """Restore a saved normalisation (each (d,))."""
        self.in_mean_, self.in_scale_ = np.asarray(in_mean, float), np.asarray(in_scale, float)
        self.out_mean_, self.out_scale_ = np.asarray(out_mean, float), np.asarray(out_scale, float)
        return self

    def encode(self, windows: np.ndarray) -> np.ndarray:
        """Windows (B, T, d) in state units -> normalised inputs (B, T, d)."""
        return (self.relative_windows(windows) - self.in_mean_) / self.in_scale_

    def targets(self, windows: np.ndarray, outputs: np.ndarray) -> np.ndarray:
        """Raw outputs (B, d) -> normalised targets (B, d)."""
        return (outputs - self.reference(windows) - self.out_mean_) / self.out_scale_

    def decode(self, windows: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Normalised outputs (B, d) -> raw outputs in state units (B, d)."""
        out = self.out_mean_ + self.out_scale_ * y
        return windows[:, -1, :] + out if self.kind == "relative" else out

    def input_gradient(self, g: np.ndarray) -> np.ndarray:
        """Chain rule through :meth:`encode`: a gradient w.r.t. the normalised input, (..., T, d), becomes the
        gradient w.r.t. the window in state units, (..., T, d) (without the reference's own term on the
        output, see :meth:`output_gradient`)."""
        g = g / self.in_scale_
        if self.kind == "relative":
            # x = w - w[-1]: every row's gradient also flows, negated, into the last row
            g = g.copy()
            g[..., -1, :] -= g.sum(axis=-2)
        return g

    def output_gradient(self, dy: np.ndarray) -> np.ndarray:
        """Gradient of the decoded output w.r.t. the window, (B, d, T, d), from dy = d y / d x (B, d, T, d)."""
        dout = self.out_scale_[None, :, None, None] * self.input_gradient(dy)
        if self.kind == "relative":
            dout[:, :, -1, :] += np.eye(dy.shape[1])[None]  # decode adds r(w) = w[-1]
        return dout
