"""Experiments on a Dask cluster: the same bits as the local run, sockets on 127.0.0.1, retries, shutdown on
Ctrl-C, no Dask import without --scheduler, and an install hint when Dask is missing."""

from __future__ import annotations

import importlib.util
import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import pytest
from netcheck import listening

from humanpred import cli
from humanpred.errors import InputError, MissingDependencyError
from humanpred.evaluation import parallel, runner
from humanpred.evaluation.parallel import Executor, check_scheduler
from humanpred.evaluation.report import without_timings

needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason='needs humanpred[dask]')
ROOT = Path(__file__).resolve().parents[1]
EVALUATE = ["evaluate", "--data", "synthetic-reaches", "--representation", "wrist", "--methods",
            "zero_vel,lin_pred,gp_multistep,gp_trajopt", "--max-windows", "40", "--no-calibrate", "--test-windows", "4",
            "--horizon", "15", "--quiet"]


@needs_dask
@pytest.mark.slow
def test_evaluate_on_a_two_worker_local_cluster_gives_the_local_results(tmp_path, capsys):
    local, dask = tmp_path / "local.json", tmp_path / "dask.json"
    assert cli.main([*EVALUATE, "--json", str(local)]) == 0
    assert cli.main([*EVALUATE, "--json", str(dask), "--scheduler", "local", "--jobs", "2"]) == 0
    a, b = json.loads(local.read_text()), json.loads(dask.read_text())
    assert a["config"]["scheduler"] == {"backend": "local", "jobs": 1}
    assert b["config"]["scheduler"] == {"backend": "dask", "scheduler": "local", "workers": 2}
    assert b["synthetic-reaches"]["gp_trajopt"]["trajopt_success_rate"] >= 0.5  # real solves, not fallbacks
    # byte-identical JSON once timings and the scheduler entry are left out
    assert json.dumps(without_timings(a), indent=1) == json.dumps(without_timings(b), indent=1)
    assert a["synthetic-reaches"]["gp_trajopt"]["fit_time_s"] > 0  # timings were there, and were dropped


def _die_once(marker: str, i: int) -> tuple[int, int]:
    """Kills its worker process the first time it sees item 1; its rerun (on a fresh worker) returns."""
    if i == 1 and not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)
    return i, os.getpid()


@pytest.mark.slow
@needs_dask
def test_local_cluster_binds_localhost_reruns_dead_workers_and_shuts_down(tmp_path):
    with Executor(jobs=2, scheduler="local") as ex:
        assert parallel.current() is ex
        pids = set(ex.client.run(os.getpid).values())
        assert len(pids) == 2 and os.getpid() not in pids
        socks = [s for pid in (os.getpid(), *pids) for s in listening(pid)]
        assert socks and all(addr == "127.0.0.1" for addr, _ in socks), socks
        # a task whose worker dies mid-run is rerun on another worker; the results keep their order
        marker = str(tmp_path / "died")
        out = ex.map(_die_once, marker, [(i,) for i in range(4)])
        assert [i for i, _ in out] == [0, 1, 2, 3] and Path(marker).exists()
        cluster = ex.cluster
    assert ex.client is None and ex.cluster is None and parallel.active() is None
    assert cluster.status.name == "closed"


def _where(shared: object, i: int) -> tuple[int, int, str | None]:
    return i, os.getpid(), os.environ.get("MALLOC_TRIM_THRESHOLD_")


@needs_dask
def test_one_worker_computes_on_the_worker_in_batches_with_the_parents_malloc_settings():
    parent = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    with Executor(jobs=1, scheduler="local") as ex:
        out = ex.map(_where, None, [(i,) for i in range(6)])
    assert [i for i, _, _ in out] == list(range(6))
    # joblib's Dask backend ran everything in this process when the cluster had one thread (its n_jobs == 1)
    assert os.getpid() not in {pid for _, pid, _ in out}
    # Dask's default MALLOC_TRIM_THRESHOLD_=65536 made every solve's large arrays fresh mmaps (2x slower)
    assert {env for _, _, env in out} == {parent} and os.environ.get("MALLOC_TRIM_THRESHOLD_") == parent
    assert parallel.batch_size(48, 2) == 6 and parallel.batch_size(4, 2) == 1 and parallel.batch_size(9, 1) == 3


@needs_dask
def test_ctrl_c_shuts_the_cluster_down_and_writes_nothing(tmp_path, monkeypatch, capsys):
    children = set(multiprocessing.active_children())  # e.g. joblib's reusable workers of earlier tests
    started = []
    real_connect = Executor._connect

    def connect(self):
        real_connect(self)
        started.append(self.cluster)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(Executor, "_connect", connect)
    monkeypatch.setattr(runner, "score_predictors", interrupted)
    out = tmp_path / "res.json"
    assert cli.main([*EVALUATE, "--json", str(out), "--scheduler", "local", "--jobs", "1"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.iterdir())  # no file, no temporary file
    assert started and started[0].status.name == "closed"
    assert set(multiprocessing.active_children()) <= children  # the cluster's workers are gone


def test_without_dask_the_flag_says_how_to_install(monkeypatch, capsys):
    for name in ("dask", "dask.distributed", "distributed"):
        monkeypatch.setitem(sys.modules, name, None)  # import fails as if not installed
    with pytest.raises(MissingDependencyError, match=r'pip install "humanpred\[dask\]"'):
        Executor(scheduler="local").__enter__()
    assert cli.main([*EVALUATE, "--scheduler", "local"]) == 2
    assert 'pip install "humanpred[dask]"' in capsys.readouterr().err


@pytest.mark.slow
def test_no_dask_import_without_the_flag(tmp_path):
    code = ("import sys; from humanpred import cli; "
            f"rc = cli.main({[*EVALUATE, '--methods', 'lin_pred,gp_trajopt', '--jobs', '2']!r}); "
            "assert rc == 0, rc; bad = [m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')]; "
            "assert not bad, bad")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


@needs_dask
def test_scheduler_addresses_are_checked(capsys):
    assert check_scheduler(None) is None and check_scheduler("local") == "local"
    assert check_scheduler("tcp://10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    for bad in ("locl", "tcp://host", "10.0.0.5:port"):
        with pytest.raises(InputError, match="--scheduler must be 'local' or a Dask scheduler address"):
            check_scheduler(bad)
    assert cli.main([*EVALUATE, "--scheduler", "locl"]) == 2
    assert "--scheduler must be" in capsys.readouterr().err
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        Executor(scheduler="tcp://127.0.0.1:9", connect_timeout_s=2).__enter__()  # port 9: nothing listens
