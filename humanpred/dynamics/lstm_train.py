"""Training of the LSTM baseline (humanpred.dynamics.lstm): the network, Adam with early stopping.

PyTorch is imported only through :func:`import_torch`, which says what to install when it is missing.
Tensors are float32, shapes (N, T, d) in and (N, d) out.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from humanpred.data.windows import check_trajectories
from humanpred.errors import InputError, MissingDependencyError, NumericalError

PREDICT_BATCH = 4096  # windows per forward pass in predict/validation (memory bound, not a result)


def import_torch() -> Any:
    """``import torch``, or a MissingDependencyError that says how to install it."""
    try:
        import torch
    except ImportError as exc:
        raise MissingDependencyError(
            'the LSTM baseline needs PyTorch, which is not installed: pip install "humanpred[lstm]"'
        ) from exc
    return torch


def build_net(torch: Any, d: int, hidden_size: int) -> Any:
    """One-layer LSTM over the window + a Linear head on its last hidden state: (N, T, d) -> (N, d)."""
    return torch.nn.ModuleDict(
        {
            "lstm": torch.nn.LSTM(input_size=d, hidden_size=hidden_size, num_layers=1, batch_first=True),
            "head": torch.nn.Linear(hidden_size, d),
        }
    )


def forward(net: Any, x: Any) -> Any:
    """x (N, T, d) float32 tensor -> (N, d): the head applied to the LSTM output at the last step."""
    out, _ = net["lstm"](x)
    return net["head"](out[:, -1, :])


def train_network(
    torch: Any, net: Any, xtr: Any, ytr: Any, xva: Any, yva: Any, rng: np.random.Generator, *, lr: float,
    epochs: int, batch_size: int, patience: int, verbose: bool,
) -> dict[str, Any]:
    """Adam on the MSE with early stopping; loads the best weights into ``net``. Returns the history."""
    from tqdm.auto import tqdm

    opt = torch.optim.Adam(net.parameters(), lr=lr)
    loss_fn = torch.nn.MSELoss()
    n = xtr.shape[0]
    train_loss: list[float] = []
    val_loss: list[float] = []
    best, best_epoch, wait = np.inf, -1, 0
    best_state = None
    bar = tqdm(range(epochs), desc="lstm fit", unit="epoch", disable=not verbose)
    for epoch in bar:
        net.train()
        order = torch.from_numpy(rng.permutation(n))
        total = 0.0
        for start in range(0, n, batch_size):
            b = order[start : start + batch_size]
            opt.zero_grad()
            loss = loss_fn(forward(net, xtr[b]), ytr[b])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        train_loss.append(total / n)
        if not np.isfinite(train_loss[-1]):
            raise NumericalError(
                f"LSTM training diverged at epoch {epoch} (loss {train_loss[-1]}); lower lr"
            )
        if xva is not None:
            val_loss.append(eval_loss(torch, net, xva, yva))
            watched = val_loss[-1]
        else:
            watched = train_loss[-1]
        if watched < best:
            best, best_epoch, wait = watched, epoch, 0
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        else:
            wait += 1
        if verbose:
            post = {"train": f"{train_loss[-1]:.4g}"}
            if val_loss:
                post["val"] = f"{val_loss[-1]:.4g}"
            bar.set_postfix(post)
        if wait >= patience:
            break
    bar.close()
    if best_state is not None:
        net.load_state_dict(best_state)
    return {
        "train_loss": train_loss,
        "val_loss": val_loss,
        "best_epoch": int(best_epoch),
        "best_loss": float(best),
        "n_epochs": len(train_loss),
        "stopped_early": len(train_loss) < epochs,
    }

def eval_loss(torch: Any, net: Any, x: Any, y: Any) -> float:
    net.eval()
    total = 0.0
    with torch.no_grad():
        for start in range(0, x.shape[0], PREDICT_BATCH):
            p = forward(net, x[start : start + PREDICT_BATCH])
            total += float(((p - y[start : start + PREDICT_BATCH]) ** 2).sum())
    return total / y.numel()


def check_lstm_trajectories(trajectories: Sequence[np.ndarray], history: int) -> list[np.ndarray]:
    """A non-empty list of finite (n_frames >= history + 1, d) float64 arrays with one d, else InputError.

    Stricter than :func:`humanpred.data.windows.check_trajectories` (which it uses): a single 2-D array or a
    1-D trajectory is refused rather than reinterpreted, and every trajectory must hold a window."""
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 2:
        raise InputError("fit takes a list of (n_frames, d) arrays; wrap a single trajectory in [ ]")
    if not isinstance(trajectories, Sequence | np.ndarray) or len(trajectories) == 0:
        raise InputError("fit needs a non-empty list of (n_frames, d) trajectories")
    for i, t in enumerate(trajectories):
        if np.ndim(t) != 2 or np.shape(t)[1] == 0:
            raise InputError(f"trajectory {i} has shape {np.shape(t)}; expected (n_frames, d)")
    out = check_trajectories(trajectories)
    need = history + 1
    for i, a in enumerate(out):
        if a.shape[0] < need:
            raise InputError(f"trajectory {i} has {a.shape[0]} frames; a window needs history + 1 = {need} "
                             "(drop short trajectories or lower history)")
    return out


def validation_split(owner: np.ndarray, val_fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, str]:
    """Validation mask over windows (N,) from their trajectory index ``owner`` (N,): whole trajectories with
    >= 3 of them, else windows. Returns (mask, "trajectory" | "window" | "none")."""
    O = owner
    val_mask = np.zeros(len(O), dtype=bool)
    split = "none"
    if val_fraction > 0:
        present = np.unique(O)
        if len(present) >= 3:
            n_val = int(np.clip(round(val_fraction * len(present)), 1, len(present) - 1))
            val_traj = rng.permutation(present)[:n_val]
            val_mask = np.isin(O, val_traj)
            split = "trajectory"
        elif len(O) >= 2:
            n_val = int(np.clip(round(val_fraction * len(O)), 1, len(O) - 1))
            val_mask[rng.permutation(len(O))[:n_val]] = True
            split = "window"
    return val_mask, split
