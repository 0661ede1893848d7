"""The paper's LSTM baseline: a one-layer LSTM that predicts the next state from the last T states.

It is trained on the same windows as the GP (T past states -> the next state) and rolled out like
``gp_multistep``: every prediction is appended to the window, the oldest state dropped (DESIGN.md eq. (4)).

PyTorch is an optional extra (``pip install "humanpred[lstm]"``); it is imported only inside the methods
that need it, so ``import humanpred.dynamics.lstm`` works without it and :class:`MissingDependencyError` says
what to install when a method does need it.

Window encodings (``window_encoding``, shared with the GP: :mod:`humanpred.dynamics.encoding`):

- ``"relative"`` (default): the inputs are the window minus its last state, the target is the change
  ``s_{t+1} - s_t``; the prediction is added back to the last state.
- ``"absolute"``: the inputs are the states as they are, the target is ``s_{t+1}``.

Inputs and targets are normalised per state dimension (mean and standard deviation of the training
windows, the standard deviation floored at ``STD_FLOOR``). The network works in float32; the arrays it
takes and returns are float64.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from humanpred._io import atomic_savez, read_npz_header
from humanpred._validation import check_finite
from humanpred.dynamics.encoding import STD_FLOOR, WindowEncoding, check_window_encoding
from humanpred.dynamics.lstm_train import (
    PREDICT_BATCH,
    build_net,
    check_lstm_trajectories,
    forward,
    import_torch,
    train_network,
    validation_split,
)
from humanpred.errors import InputError, ModelFileError, NotFittedError, UnknownNameError

LSTM_FORMAT = "humanpred.lstm_dynamics"
LSTM_FORMAT_VERSION = 1
__all__ = ["LSTMDynamics", "LSTM_FORMAT", "LSTM_FORMAT_VERSION", "STD_FLOOR"]
_CONFIG_KEYS = (
    "history",
    "hidden_size",
    "epochs",
    "batch_size",
    "lr",
    "val_fraction",
    "patience",
    "max_windows",
    "seed",
    "window_encoding",
    "verbose",
)


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class LSTMDynamics:
    """One-layer LSTM dynamics ``s_{t+1} = f(s_{t-T+1..t})``, the paper's ``lstm`` baseline.

    Args:
        history: T, the number of past states in a window.
        hidden_size: size of the LSTM's hidden state.
        epochs: maximum number of passes over the training windows.
        batch_size: windows per Adam step.
        lr: Adam learning rate.
        val_fraction: share held out for validation and early stopping, in [0, 1). With >= 3 trajectories
            whole trajectories are held out, otherwise windows are. 0 disables validation (early stopping
            then watches the training loss).
        patience: stop after this many epochs without a new best validation loss.
        max_windows: at most this many windows (a seeded random subset of all start indices).
        seed: seeds the window subset, the split, the weight initialisation and the batch order; two fits
            with one seed on the same data give identical weights.
        window_encoding: ``"relative"`` (inputs relative to the last observed state, target = the change
            of state) or ``"absolute"``.
        verbose: show a tqdm progress bar over the epochs.

    Learned attributes (after :meth:`fit`): ``dim_`` (d), ``in_mean_``, ``in_std_``, ``out_mean_``,
    ``out_std_`` (d,) normalisation arrays, ``net_`` (the torch module), ``history_`` (dict:
    ``train_loss`` and ``val_loss`` per epoch in normalised units, ``best_epoch``, ``n_epochs``,
    ``n_train_windows``, ``n_val_windows``, ``split`` ("trajectory", "window" or "none"), ``time_s``).
    """

    def __init__(
        self,
        history: int = 10,
        hidden_size: int = 64,
        epochs: int = 200,
        batch_size: int = 256,
        lr: float = 1e-3,
        val_fraction: float = 0.2,
        patience: int = 20,
        max_windows: int = 5000,
        seed: int = 0,
        window_encoding: str = "relative",
        verbose: bool = False,
    ) -> None:
        self.history = _check_int("history", history, 1)
        self.hidden_size = _check_int("hidden_size", hidden_size, 1)
        self.epochs = _check_int("epochs", epochs, 1)
        self.batch_size = _check_int("batch_size", batch_size, 1)
        if not (isinstance(lr, int | float) and np.isfinite(lr) and lr > 0):
            raise InputError(f"lr must be a positive number, got {lr!r}")
        self.lr = float(lr)
        if not (isinstance(val_fraction, int | float) and 0.0 <= val_fraction < 1.0):
            raise InputError(f"val_fraction must be in [0, 1), got {val_fraction!r}")
        self.val_fraction = float(val_fraction)
        self.patience = _check_int("patience", patience, 1)
        self.max_windows = _check_int("max_windows", max_windows, 1)
        self.seed = _check_int("seed", seed, 0)
        self.window_encoding = check_window_encoding(window_encoding)
        self.verbose = bool(verbose)
        self.net_: Any = None
        self.dim_: int | None = None

    # ---- configuration ------------------------------------------------------------------------
    def get_config(self) -> dict[str, Any]:
        """The ``__init__`` settings as a JSON-serialisable dict."""
        return {k: getattr(self, k) for k in _CONFIG_KEYS}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_config().items())
        return f"LSTMDynamics({args})"

    @property
    def is_fitted(self) -> bool:
        """True once :meth:`fit` has run (or the model was loaded)."""
        return self.net_ is not None

    def _check_fitted(self) -> None:
        if self.net_ is None:
            raise NotFittedError("this LSTMDynamics is not fitted yet; call fit(trajectories) or load(path)")

    # ---- windows and encoding (humanpred.dynamics.encoding) -------------------------------------
    def _encoding(self) -> WindowEncoding:
        enc = WindowEncoding(self.window_encoding)
        return enc.set_state(self.in_mean_, self.in_std_, self.out_mean_, self.out_std_)

    def _encode(self, windows: np.ndarray) -> np.ndarray:
        """Windows (N, T, d) -> normalised network inputs (N, T, d), float64."""
        return self._encoding().encode(windows)

    def _decode(self, windows: np.ndarray, y_norm: np.ndarray) -> np.ndarray:
        """Normalised network outputs (N, d) -> next states (N, d), float64."""
        return self._encoding().decode(windows, y_norm)

    def _check_windows(self, windows: Any, name: str = "windows") -> np.ndarray:
        self._check_fitted()
        return check_finite(name, windows, shape=(None, self.history, self.dim_),
                            hint=f"(N, {self.history}, {self.dim_})")

    # ---- training ------------------------------------------------------------------------------
    def fit(self, trajectories: Sequence[np.ndarray]) -> LSTMDynamics:
        """Train on all windows of ``trajectories`` (list of (n_frames_i, d) arrays). Returns self.

        A window is T = ``history`` consecutive states and its target the state after them; windows
        start at every index (a seeded subset of ``max_windows`` when there are more). Adam minimises
        the MSE of the normalised target; the weights of the epoch with the lowest validation loss
        are kept.
        """
        torch = import_torch()
        trajs = check_lstm_trajectories(trajectories, self.history)
        T, d = self.history, trajs[0].shape[1]
        rng = np.random.default_rng(self.seed)
        t0 = time.perf_counter()

        # all windows: (N, T, d) inputs, (N, d) next states, (N,) trajectory index
        wins, nxts, owner = [], [], []
        for i, a in enumerate(trajs):
            n = a.shape[0] - T
            idx = np.arange(n)[:, None] + np.arange(T)[None, :]
            wins.append(a[idx])
            nxts.append(a[T:])
            owner.append(np.full(n, i))
        W, S, O = np.concatenate(wins), np.concatenate(nxts), np.concatenate(owner)
        if len(W) > self.max_windows:
            keep = np.sort(rng.choice(len(W), size=self.max_windows, replace=False))
            W, S, O = W[keep], S[keep], O[keep]

        val_mask, split = validation_split(O, self.val_fraction, rng)
        Wtr, Str, Wva, Sva = W[~val_mask], S[~val_mask], W[val_mask], S[val_mask]

        # normalisation from the training windows, per state dimension
        enc = WindowEncoding(self.window_encoding).fit(Wtr, Str)
        self.in_mean_, self.in_std_, self.out_mean_, self.out_std_ = (
            enc.in_mean_, enc.in_scale_, enc.out_mean_, enc.out_scale_)

        def tensors(Wx: np.ndarray, Sx: np.ndarray) -> tuple[Any, Any]:
            x = torch.from_numpy(enc.encode(Wx).astype(np.float32))
            y = torch.from_numpy(enc.targets(Wx, Sx).astype(np.float32))
            return x, y

        xtr, ytr_t = tensors(Wtr, Str)
        xva, yva_t = tensors(Wva, Sva) if len(Wva) else (None, None)

        was_deterministic = torch.are_deterministic_algorithms_enabled()
        torch.use_deterministic_algorithms(True)
        try:
            with torch.random.fork_rng(devices=[]):  # seed the init without touching the caller's RNG
                torch.manual_seed(self.seed)
                net = build_net(torch, d, self.hidden_size).float()
            history = train_network(torch, net, xtr, ytr_t, xva, yva_t, rng, lr=self.lr, epochs=self.epochs,
                                    batch_size=self.batch_size, patience=self.patience, verbose=self.verbose)
        finally:
            torch.use_deterministic_algorithms(was_deterministic)
        net.eval()
        self.net_, self.dim_ = net, d
        history.update(
            n_train_windows=int(len(Wtr)),
            n_val_windows=int(len(Wva)),
            split=split,
            time_s=time.perf_counter() - t0,
        )
        self.history_ = history
        return self

    # ---- prediction ----------------------------------------------------------------------------
    def _predict_checked(self, w: np.ndarray) -> np.ndarray:
        torch = import_torch()
        out = np.empty((w.shape[0], self.dim_))
        self.net_.eval()
        with torch.no_grad():
            for start in range(0, w.shape[0], PREDICT_BATCH):
                chunk = w[start : start + PREDICT_BATCH]
                x = torch.from_numpy(self._encode(chunk).astype(np.float32))
                y = forward(self.net_, x).numpy().astype(np.float64)
                out[start : start + PREDICT_BATCH] = self._decode(chunk, y)
        return out

    def predict_next(self, windows: np.ndarray) -> tuple[np.ndarray, None]:
        """The next state of each window: windows (N, T, d) -> (mean (N, d), None: the LSTM has no variance)."""
        w = self._check_windows(windows)
        if w.shape[0] == 0:
            return np.empty((0, self.dim_)), None
        return self._predict_checked(w), None

    def rollout_batch(self, past: np.ndarray, steps: int) -> tuple[np.ndarray, None]:
        """Roll out ``steps`` states from each past: past (B, n_past, d) with n_past >= T -> (mean (B, steps, d),
        None).

        The last T states of each past form the first window; each prediction is appended to the
        window and the oldest state dropped (eq. (4)), as in ``gp_multistep`` with the mean.
        """
        self._check_fitted()
        steps = _check_int("steps", steps, 0)
        want = f"(B, n_past >= {self.history}, {self.dim_})"
        p = check_finite("past", past, shape=(None, None, self.dim_), hint=want)
        if p.shape[1] < self.history:
            raise InputError(f"past has shape {p.shape}; expected {want}")
        B = p.shape[0]
        out = np.empty((B, steps, self.dim_))
        if B == 0 or steps == 0:
            return out, None
        window = p[:, -self.history :, :].copy()
        for k in range(steps):
            nxt = self._predict_checked(window)
            out[:, k] = nxt
            window = np.concatenate([window[:, 1:], nxt[:, None, :]], axis=1)  # eq. (4)
        return out, None

    def rollout(self, past: np.ndarray, steps: int) -> tuple[np.ndarray, None]:
        """Roll out ``steps`` states from one past: past (n_past, d) with n_past >= T -> (mean (steps, d), None)."""
        self._check_fitted()
        p = np.asarray(past)  # dtype checked by rollout_batch
        if p.ndim != 2:
            raise InputError(f"past has shape {p.shape}; expected (n_past >= {self.history}, {self.dim_})")
        return self.rollout_batch(p[None], steps)[0][0], None

    # ---- persistence ---------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write ``path`` (.npz) atomically: the weights (state_dict as float32 arrays), the
        normalisation arrays and a JSON header (format, version, settings, training history). No pickle.
        Returns the path."""
        self._check_fitted()
        path = Path(path)
        state = {k: v.detach().cpu().numpy().copy() for k, v in self.net_.state_dict().items()}
        header = {
            "format": LSTM_FORMAT,
            "format_version": LSTM_FORMAT_VERSION,
            "config": self.get_config(),
            "dim": int(self.dim_),
            "state_keys": sorted(state),
            "history": getattr(self, "history_", None),
        }
        arrays: dict[str, np.ndarray] = {"header": np.array(json.dumps(header))}
        for k, v in state.items():
            arrays[f"param__{k}"] = v
        for k in ("in_mean_", "in_std_", "out_mean_", "out_std_"):
            arrays[f"norm__{k}"] = getattr(self, k)
        atomic_savez(path, arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> LSTMDynamics:
        """Read a file written by :meth:`save`; predictions are reproduced exactly.

        Raises ModelFileError when the file is missing, corrupt, of another kind or a newer version.
        """
        path = Path(path)
        header, z = read_npz_header(path, LSTM_FORMAT, LSTM_FORMAT_VERSION)
        with z:
            config, d, keys = header.get("config"), header.get("dim"), header.get("state_keys")
            if not isinstance(config, dict):
                raise ModelFileError(f"{path}: header 'config' is {type(config).__name__}, not an object; "
                                     "re-save the model with humanpred")
            if not (isinstance(d, int) and not isinstance(d, bool) and d >= 1):
                raise ModelFileError(f"{path}: header 'dim' must be a positive integer, got {d!r}")
            if not (isinstance(keys, list) and all(isinstance(k, str) for k in keys)):
                raise ModelFileError(f"{path}: header 'state_keys' must be a list of names, got {keys!r}")
            try:
                model = cls(**config)
                state_np = {k: z[f"param__{k}"] for k in keys}
                norms = {
                    k: np.asarray(z[f"norm__{k}"], dtype=np.float64)
                    for k in ("in_mean_", "in_std_", "out_mean_", "out_std_")
                }
                head = state_np["head.weight"].shape
            except KeyError as exc:
                raise ModelFileError(f"{path}: missing entry {exc}; the file is incomplete") from None
            except (TypeError, ValueError, InputError, UnknownNameError) as exc:
                raise ModelFileError(f"{path}: invalid settings or members ({exc})") from None
        for k, v in norms.items():
            if v.shape != (d,):
                raise ModelFileError(f"{path}: {k} has shape {v.shape}; expected ({d},)")
        if head != (d, model.hidden_size):  # before the net is built: its size is bounded by what the file holds
            raise ModelFileError(f"{path}: the weights do not fit the settings (head.weight has shape {head}; the "
                                 f"header says ({d}, {model.hidden_size}))")
        torch = import_torch()
        net = build_net(torch, d, model.hidden_size).float()
        try:
            net.load_state_dict({k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in state_np.items()})
        except (RuntimeError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{path}: the weights do not fit the settings ({exc})") from None
        for k, v in norms.items():
            setattr(model, k, v)
        net.eval()
        model.dim_ = d
        model.net_ = net
        if header.get("history") is not None:
            model.history_ = header["history"]
        return model
