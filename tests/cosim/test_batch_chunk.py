"""co_sim.batch: a chunk of native runs in one C call (``PreparedSystem.run_chunk``, kernel.c
``wmr_kernel_batch``) against the same runs one by one in System.run's Python loop.

The reference is the per-run path without the kernel (``CO_SIM_KERNEL=0``: fresh set-up per
run, the Python stepping loop): every signal value and every metric must be the same bit for
bit, and a run that fails inside a chunk must fail alone, with the record (error, instance,
time, log, rows so far) the per-run path gives it.
"""

import dataclasses

import numpy as np
import pytest

from co_sim import kernel
from co_sim.batch import Metric, Normal
from co_sim.batch import prepared, worker
from co_sim.batch.plan import Plan
from co_sim.batch.store import read_signals
from co_sim.batch.target import load_target
from co_sim.batch.worker import Job, Task
from co_sim.ssp import export_ssp

METRICS = ("x=final(robot.x)", "path=path_length(robot.x,robot.y)",
           "odo_err=pose_error(odo_exact.x,odo_exact.y,robot.x,robot.y)", "tau=absmax(motor_L.tau)",
           "n=final(enc_L.count)")


_JOBS = []


@pytest.fixture(autouse=True)
def _needs_kernel():
    if kernel.library() is None:
        pytest.skip("no C compiler for the kernel")
    yield
    while _JOBS:
        worker.release(_JOBS.pop())


def _native_job(tmp_path, fmi, fmt="npy", name="native"):
    from wmr_fmu.apps import demo
    from wmr_fmu.native.build import build_native
    fmus = {p.stem: p for p in build_native(list(demo.FMU_NAMES), fmi)}
    ssp = export_ssp(demo.reference_system(fmus), tmp_path / f"{name}{fmi}.ssp", step=0.01, stop=0.5)
    tgt = load_target(ssp)
    sig = tmp_path / f"sig_{name}{fmi}"
    sig.mkdir()
    job = Job("ssp", tgt.sha256, str(ssp), ssp.name, 0.0, 0.5, 0.01, "jacobi", None,
              tuple(Metric.parse(m) for m in METRICS), True, str(sig), fmt, True)
    _JOBS.append(job)
    return job


def _count_chunked(monkeypatch):
    """The runs done inside run_chunk's C calls."""
    done = []
    real = prepared.PreparedSystem.run_chunk

    def counted(self, base, overrides):
        rec, n = real(self, base, overrides)
        done.append(n)
        return rec, n
    monkeypatch.setattr(prepared.PreparedSystem, "run_chunk", counted)
    return done


def _python_loop(job, tasks, tmp_path):
    """The same runs one at a time without the kernel (System.run's Python loop on freshly
    instantiated FMUs), CSV signals."""
    sig = tmp_path / "sig_python"
    sig.mkdir(exist_ok=True)
    ref = dataclasses.replace(job, kernel=False, signals_dir=str(sig), signals_format="csv")
    runner, out = worker.runner_for(ref), []
    with kernel.enabled_as(False):
        for t in tasks:
            for c in runner.fmus:
                c.free()
            out.append(worker.run_task(ref, t))
    return out


def _same_rows(a: dict, b: dict) -> bool:
    if a.get("signals_file") is None or b.get("signals_file") is None:
        return a.get("signals_file") is None and b.get("signals_file") is None
    x, y = read_signals(a["signals_file"]), read_signals(b["signals_file"])
    return (x.names == y.names and x.time.tobytes() == y.time.tobytes()
            and x.values.tobytes() == y.values.tobytes())


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_chunk_in_c_equals_the_python_loop_bit_for_bit(tmp_path, monkeypatch, fmi):
    job = _native_job(tmp_path, fmi)
    tasks = list(Plan({}, {"robot.m": Normal(8.0, 0.5), "robot.J": Normal(0.4, 0.03)}, 14, 11,
                      {"enc_L.miss_prob": 0.2}, "enc_L.seed"))
    done = _count_chunked(monkeypatch)
    got = worker.run_chunk(job, tasks[:5]) + worker.run_chunk(job, tasks[5:])
    assert sum(done) >= 11          # all but a worker's first runs (fresh, then the reset check) in C
    want = _python_loop(job, tasks, tmp_path)
    assert [r["status"] for r in got] == ["ok"] * len(tasks) == [r["status"] for r in want], want[0]["error"]
    assert [r["run_id"] for r in got] == [t.run_id for t in tasks]
    assert [r["metrics"] for r in got] == [r["metrics"] for r in want]
    assert len({r["metrics"]["n"] for r in got}) > 1     # the encoder seeds differ and change the counts
    for a, b in zip(got, want):
        assert _same_rows(a, b), a["run_id"]
        assert read_signals(a["signals_file"]).time.shape == (51,)
    # records of the chunk carry what run_task's carry
    assert set(want[0]) - {"traceback"} <= set(got[-1])
    assert got[-1]["fast_runs"] == len(tasks) and got[-1]["resets"] >= (len(tasks) - 1) * 11


@pytest.mark.parametrize("bad, where, rows", [
    ({"pi_L.K_p": 1e300}, "instance 'enc_L' failed its step at t = 0.02 s", 3),     # in a step
    ({"traj.speed": 1e300}, "instance 'traj' failed its step at t = 0 s: in initialisation mode", 0)])
def test_a_failure_in_the_middle_of_a_chunk_fails_only_its_run(tmp_path, monkeypatch, bad, where, rows):
    job = _native_job(tmp_path, 2)
    (key, huge), = bad.items()
    base = {"pi_L.u_max": 1e308, "motor_L.u_max": 1e308} if key.startswith("pi_L") else {}
    ok_values = [2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5] if key.startswith("pi_L") else \
        [0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55]
    vals = ok_values[:5] + [huge] + ok_values[5:]
    tasks = [Task(i, f"run{i}", {**base, key: v}, i, {"enc_L.seed": 100 + i}) for i, v in enumerate(vals)]
    done = _count_chunked(monkeypatch)
    got = worker.run_chunk(job, tasks)
    assert [r["status"] for r in got] == ["ok"] * 5 + ["failed"] + ["ok"] * 3
    assert sum(done) >= 5   # the runs before and after the failed one ran in C
    want = _python_loop(job, tasks, tmp_path)
    assert [r["status"] for r in want] == [r["status"] for r in got]
    assert [r["metrics"] for r in got] == [r["metrics"] for r in want]
    assert got[5]["error"] == want[5]["error"]
    assert got[5]["error"].startswith(where) and "--- log of" in got[5]["error"]
    for a, b in zip(got, want):
        assert _same_rows(a, b), a["run_id"]
    if rows:   # the rows up to the failure are kept
        assert read_signals(got[5]["signals_file"]).time.shape == (rows,)
    else:
        assert got[5].get("signals_file") is None
    for r in got[6:]:
        assert read_signals(r["signals_file"]).time.shape == (51,)


def test_runs_the_chunk_cannot_take_run_one_by_one_with_the_same_result(tmp_path, monkeypatch):
    """Parameter keys changing between runs and a value refused by the FMU type: the chunk stops
    there, the run goes alone (and is refused naming the parameter), the rest runs on."""
    job = _native_job(tmp_path, 2)
    tasks = [Task(0, "a", {"robot.m": 8.0}), Task(1, "b", {"robot.m": 8.5}), Task(2, "c", {"robot.m": 9.0}),
             Task(3, "d", {"robot.m": 9.5, "enc_L.seed": 4}), Task(4, "e", {"robot.m": 9.0, "enc_L.seed": 2.5}),
             Task(5, "f", {"robot.m": 7.5, "enc_L.seed": 5}), Task(6, "g", {"robot.m": 7.0, "enc_L.seed": 6})]
    done = _count_chunked(monkeypatch)
    got = worker.run_chunk(job, tasks)
    want = _python_loop(job, tasks, tmp_path)
    assert [r["status"] for r in got] == ["ok"] * 4 + ["failed"] + ["ok"] * 2 == [r["status"] for r in want]
    assert "enc_L.seed = 2.5 is not an integer" in got[4]["error"] and got[4]["error"] == want[4]["error"]
    assert [r["metrics"] for r in got] == [r["metrics"] for r in want]
    for a, b in zip(got, want):
        assert _same_rows(a, b), a["run_id"]
    assert sum(done) >= 2


def test_a_fault_of_the_chunked_path_itself_leaves_every_run_right(tmp_path, monkeypatch):
    """run_chunk raising (not a run failing): one warning, the worker goes on one run at a time
    and every record equals the Python loop's."""
    job = _native_job(tmp_path, 2)
    tasks = list(Plan({}, {"robot.m": Normal(8.0, 0.5)}, 6, 5, {}, "enc_L.seed"))

    def broken(self, base, overrides):
        raise RuntimeError("injected")
    monkeypatch.setattr(prepared.PreparedSystem, "run_chunk", broken)
    with pytest.warns(RuntimeWarning, match="chunked C path failed .*injected"):
        got = worker.run_chunk(job, tasks)
    want = _python_loop(job, tasks, tmp_path)
    assert [r["status"] for r in got] == ["ok"] * 6
    assert [r["metrics"] for r in got] == [r["metrics"] for r in want]
    for a, b in zip(got, want):
        assert _same_rows(a, b), a["run_id"]
