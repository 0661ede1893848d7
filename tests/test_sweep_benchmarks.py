"""The sweep benchmarks: each fold or window is one task of the Executor, and the results on a 2-worker
Dask LocalCluster are those of this process, timings and the scheduler entry left out."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from humanpred.data.sources import open_dataset
from humanpred.evaluation.parallel import Executor
from humanpred.evaluation.report import without_timings

ROOT = Path(__file__).resolve().parents[1]
needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="needs humanpred[dask]")


def _benchmark(name: str, monkeypatch: pytest.MonkeyPatch):
    """benchmarks/<name>.py imported by its name from benchmarks/ on sys.path, which the LocalCluster's worker
    processes inherit (spawned), so that they unpickle its functions by reference."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    monkeypatch.delitem(sys.modules, name, raising=False)
    return importlib.import_module(name)


def _two_classes(rep: str = "wrist"):
    """The synthetic reaches as two 'classes' (even and odd reaches) with HDM05's actor names (s1-s3: training
    actors, s4-s5: test actors)."""
    data = open_dataset("synthetic-reaches", rep, seed=0)
    names = {"s1": "bd", "s2": "bk", "s3": "dg", "s4": "mm", "s5": "tr"}
    data.actors = [names[a] for a in data.actors]
    half = [list(range(0, len(data), 2)), list(range(1, len(data), 2))]
    return {"grabHighR": data.subset(half[0]), "other": data.subset(half[1])}


@needs_dask
@pytest.mark.slow
def test_leave_one_class_out_folds_are_the_same_on_a_two_worker_local_cluster(monkeypatch):
    gen = _benchmark("generalisation", monkeypatch)
    classes = {"wrist": _two_classes()}
    folds = [("wrist", *f) for f in gen.folds_of(list(classes["wrist"]), ["other"], True, False)]
    assert [f[1] for f in folds] == ["grabHighR (in distribution)", "left out other"]
    args = gen.parser().parse_args(["--n-test", "6", "--n-train", "40", "--n-trajopt", "2", "--n-calib", "2",
                                    "--samples", "8", "--max-iter", "5"])
    means = ("zero", "linear")
    runs = {}
    for jobs, scheduler in ((1, None), (2, "local")):
        with Executor(jobs, scheduler) as ex:
            runs[scheduler] = [[rep, name, out] for rep, name, out in gen.run_folds(classes, folds, args, means, ex)]
            if scheduler:
                assert ex.describe()["workers"] == 2
    local, dask = runs[None], runs["local"]
    assert [n for _, n, _ in local] == [n for _, n, _ in dask] == [f[1] for f in folds]
    assert local[1][2]["n_train_trajectories"] == len(gen.by_actor(classes["wrist"]["grabHighR"], gen.TRAIN_ACTORS))
    assert local[0][2]["zero"]["fit_s"] > 0  # timings were there, and are left out below
    assert json.dumps(without_timings(local), sort_keys=True) == json.dumps(without_timings(dask), sort_keys=True)
