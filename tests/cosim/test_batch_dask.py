"""co_sim.batch on Dask: a worker death is blamed on the run that caused it, never on a run that
merely shared the dead worker (the scheduler fails every task assigned to a dead worker,
dask/distributed#5234). Values are checked against the closed form of the DiffDrive circle
(docs/models.md §2-3)."""

import json
import math
import os
import time

import pytest

from co_sim.batch import Metric, sweep
from co_sim.batch.executors import DASK_ALONE_DEATHS, _dask_killed
from co_sim.batch.worker import Task
from co_sim.ssp import export_ssp
from co_sim.system import System

WL, WR = 8.0, 12.0          # wheel speeds [rad/s]
STOP, STEP = 1.0, 0.01
R = 0.05                    # wheel radius [m]


@pytest.fixture(scope="module")
def ref_ssp(built_fmus, tmp_path_factory):
    s = System("ref")
    s.add_fmu("robot", built_fmus[("DiffDrive", 2)], parameters={"omega_L": WL, "omega_R": WR})
    return export_ssp(s, tmp_path_factory.mktemp("ssp") / "ref.ssp", step=STEP, stop=STOP)


def final_x(L, T=STOP, r=R):
    """Closed-form final x [m] of the circle from the origin (docs/models.md §2-3)."""
    v, w = r * (WL + WR) / 2, r * (WR - WL) / L
    return v / w * math.sin(w * T)


def kill_or_linger(data, params):
    """L = 0.4 kills its worker process; L = 0.35 is slow (2 s), so that it is still on the
    worker when a run beside it kills the worker."""
    if params["robot.L"] == 0.4:
        os._exit(3)
    if params["robot.L"] == 0.35:
        time.sleep(2.0)
    return float(data["robot.x"][-1])


def test_a_run_sharing_a_worker_with_a_killer_is_not_blamed(ref_ssp, tmp_path, monkeypatch):
    """One worker with two threads: the killer and the slow innocent run die together twice
    (first in two tasks, then again side by side as single runs) unless the killer is run alone."""
    dask = pytest.importorskip("dask")
    from distributed import LocalCluster
    (tmp_path / "tmp").mkdir()   # the killed workers of a scheduler the sweep did not start cannot clean up
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    # no retry by the scheduler; the cluster keeps the nanny of a worker killed again and again
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.deploy.lost-worker-timeout": "3650 days"}):
        cluster = LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None)
        try:
            res = sweep(ref_ssp, grid={"robot.r": [R], "robot.L": [0.4, 0.3, 0.35]},
                        metrics=[Metric("x", kill_or_linger)],
                        out=tmp_path / "out", executor="dask", scheduler=cluster.scheduler_address, chunk=2,
                        progress=False, plots=False)
        finally:
            cluster.close(timeout=30)
    st = {r["params"]["robot.L"]: r for r in res.rows}
    assert st[0.4]["status"] == "failed" and "worker process died while running this run" in st[0.4]["error"]
    assert f"{DASK_ALONE_DEATHS} times while it ran alone" in st[0.4]["error"] and "KilledWorker" in st[0.4]["error"]
    for L in (0.3, 0.35):
        assert st[L]["status"] == "ok", (L, st[L]["error"])
        assert st[L]["metrics"]["x"] == pytest.approx(final_x(L), abs=1e-12)
    assert res.n_failed == 1
    journal = [json.loads(line) for line in (tmp_path / "out" / "runs.jsonl").read_text().splitlines()]
    assert sorted(j["run_id"] for j in journal) == sorted(r["run_id"] for r in res.rows)   # each once


def _t(i):
    return Task(i, f"r{i}", {"p": i})


def test_attribution_rule_of_a_dask_worker_death():
    suspects, deaths = __import__("collections").deque(), {}
    # a task of several runs: none is blamed, all run again alone
    assert _dask_killed([_t(0), _t(1), _t(2)], False, "x", suspects, deaths) == []
    assert [t.run_id for t in suspects] == ["r0", "r1", "r2"] and deaths == {}
    # a single run that was not alone in the sweep: not blamed either
    assert _dask_killed([_t(3)], False, "x", suspects, deaths) == [] and suspects[-1].run_id == "r3"
    # alone: the first death puts it first in line again, the second fails it (and only it)
    t = suspects.popleft()
    assert _dask_killed([t], True, "boom", suspects, deaths) == [] and suspects[0] is t
    assert deaths == {"r0": 1}
    t = suspects.popleft()
    (rec,) = _dask_killed([t], True, "boom", suspects, deaths)
    assert rec["run_id"] == "r0" and rec["status"] == "failed" and "KilledWorker: boom" in rec["error"]
    assert [t.run_id for t in suspects] == ["r1", "r2", "r3"]
