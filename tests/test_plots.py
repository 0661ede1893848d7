import matplotlib.image as mpimg
import numpy as np

from humanpred.plots.figures import plot_per_step_error, plot_pose_fit, plot_predictions, plot_theta, plot_training_size


def _summary(scale):
    return {"per_step_mean": list(scale * np.arange(1, 6.0)), "per_step_sem": [0.1] * 5, "mean": 3.0 * scale,
            "sd": 0.5, "n_windows": 10}


def _opens(path):
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 50 and img.shape[1] > 50
    assert img[..., :3].std() > 0.01  # not a blank canvas


def test_every_figure_is_written_and_opens(tmp_path):
    res = {"vel_pred": {"wrist": _summary(2.0)}, "gp_multistep": {"wrist": _summary(1.0)}}
    _opens(plot_per_step_error(res, tmp_path / "a.png", fps=120.0))
    sweep = {"sizes": [10, 100], "results": {"10": res, "100": res}}
    _opens(plot_training_size(sweep, tmp_path / "b.png"))
    _opens(plot_theta(np.random.default_rng(0).random((10, 3)), tmp_path / "c.png", ["x", "y", "z"]))
    _opens(plot_predictions(np.zeros((10, 3)), np.ones((5, 3)), {"m": np.full((5, 3), 0.5)}, tmp_path / "d.png"))
    frames = ("pelvis", "thorax", "shoulder", "elbow", "wrist")
    pts = {f: np.array([0.0, 0.1 * k, 0.2 * k]) for k, f in enumerate(frames)}
    _opens(plot_pose_fit(pts, {f: p + 0.01 for f, p in pts.items()}, tmp_path / "e.png", title="fit"))
    assert not list(tmp_path.glob(".*"))  # atomic writes leave no temporary files
