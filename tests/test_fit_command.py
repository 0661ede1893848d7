"""`humanpred fit` on the user's data: the sparse GP's model file keeps no training windows but records them,
--max-windows caps the sparse GP, the endpoint model of goal inference sees real reaches only, a reaching source
without reaches points to --clips, and evaluate / fit take --all-reaches."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humanpred.cli.app import main
from humanpred.cli.training_data import real_reaches
from humanpred.dynamics.gp import GPDynamics
from humanpred.errors import InputError, ModelFileError, NotFittedError

COMMON = ["--data", "synthetic-reaches", "--representation", "wrist", "--n-inducing", "20", "--max-iter", "3",
          "--quiet"]


def test_a_sparse_model_file_holds_its_posterior_and_a_record_of_its_windows(tmp_path, capsys):
    small, large = tmp_path / "small.npz", tmp_path / "large.npz"
    assert main(["fit", *COMMON, "--gp", "sparse", "--no-calibrate", "--max-windows", "500", "--out", str(small)]) == 0
    assert main(["fit", *COMMON, "--gp", "sparse", "--no-calibrate", "--out", str(large)]) == 0
    a, b = GPDynamics.load(small), GPDynamics.load(large)
    assert a.n_windows_ == 500 < b.n_windows_  # --max-windows caps the sparse GP
    # the file grows with the inducing windows, not with the training windows
    assert abs(large.stat().st_size - small.stat().st_size) < 0.1 * small.stat().st_size
    with np.load(large) as z:
        assert not {"gp__X_train", "gp__Y_train"} & set(z.files)
        header = json.loads(str(z["header"][()]))
    assert header["format_version"] == 5 and header["gp"]["format_version"] == 3
    record = b.training_windows_
    assert record["n"] == b.n_windows_ and record["shape"] == [10, 3] and len(record["sha256"]) == 64
    trained_on = b.extra_["training_data"]
    assert trained_on["windows"] == record and "synthetic-reaches" in trained_on["sources"]
    assert b.gp_.X_train_ is None
    with pytest.raises(NotFittedError, match="does not keep"):
        b.gp_.log_marginal_likelihood(eval_gradient=True)
    assert np.isfinite(b.gp_.log_marginal_likelihood())  # the bound at the fit is stored
    past = np.cumsum(np.full((10, 3), 0.01), axis=0)
    mean, var = b.rollout(past, 5)
    assert mean.shape == (5, 3) and np.all(var > 0)
    capsys.readouterr()


def test_a_sparse_file_of_the_previous_layout_is_refused(tmp_path):
    path = tmp_path / "m.npz"
    assert main(["fit", *COMMON, "--gp", "sparse", "--no-calibrate", "--max-windows", "200", "--out", str(path)]) == 0
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"][()]))
    header["format_version"], header["gp"]["format_version"] = 4, 2
    np.savez(tmp_path / "old.npz", **dict(arrays, header=np.array(json.dumps(header))))
    with pytest.raises(ModelFileError, match="old.npz: a GPDynamics file of format version 4; .*refit"):
        GPDynamics.load(tmp_path / "old.npz")


def test_the_endpoint_model_is_fitted_on_reaches_only():
    from humanpred.data import synthetic_reaches
    from humanpred.data.dataset import concatenate_datasets

    reaches = synthetic_reaches(n_reaches=4, seed=0, representation="wrist")
    clips = synthetic_reaches(n_reaches=3, seed=1, representation="wrist")
    clips.meta["reaches"] = False  # what build_dataset(reaches=False) records for whole clips
    both = concatenate_datasets([reaches, clips], ["reaches", "clips"])
    kept = real_reaches(both)
    assert len(kept) == 4 and [np.array_equal(a, b) for a, b in zip(kept.trajectories, reaches.trajectories,
                                                                    strict=True)] == [True] * 4
    assert real_reaches(clips) is None and len(real_reaches(reaches)) == 4


def test_fit_on_clips_without_reaches_points_to_clips(monkeypatch, capsys):
    import humanpred.data.sources as sources

    def no_reach(*args, **kwargs):
        raise InputError("no trajectories from 2 clip(s); skipped: walk_01: no reach found")

    monkeypatch.setattr(sources, "open_dataset", no_reach)
    assert main(["fit", "--data", "synthetic-reaches", "--out", "m.npz"]) == 2
    err = capsys.readouterr().err
    assert "no reach found" in err and "--clips PATH" in err


@pytest.mark.parametrize("command", ["evaluate", "fit"])
def test_all_reaches_reaches_the_loader(command, monkeypatch, capsys):
    import humanpred.data.sources as sources

    seen = {}

    def record(*args, **kwargs):
        seen.update(kwargs)
        raise InputError("stop here")

    monkeypatch.setattr(sources, "open_dataset", record)
    argv = [command, "--data", "synthetic-reaches", "--all-reaches"] + (["--out", "m.npz"] if command == "fit" else [])
    assert main(argv) == 2 and seen["max_reaches"] is None
    seen.clear()
    main(argv[:-1] if command == "evaluate" else [command, "--data", "synthetic-reaches", "--out", "m.npz"])
    assert "max_reaches" not in seen
    capsys.readouterr()
