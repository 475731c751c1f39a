"""co_sim.batch: sweeps and Monte Carlo against runs done alone, closed forms, fmpy and across executors.

The system under test is a DiffDrive FMU on constant wheel speeds (docs/models.md §2, §3): its
path is a circle, so every run also has a closed form. Runs done alone are fresh
``import_ssp`` + ``System.run`` in this process (or ``fmpy.simulate_fmu`` for a single FMU),
with the metrics computed here by hand.
"""

import csv
import json
import math
import os

import numpy as np
import pytest

from co_sim.batch import (Normal, SweepError, Uniform, main as sweep_main, parse_grid, parse_sample, plan,
                          run_id, sweep)
from co_sim.batch import Metric
from co_sim.results import Result
from co_sim.ssp import export_ssp, import_ssp
from co_sim.system import System

WL, WR = 8.0, 12.0          # wheel speeds [rad/s]
STOP, STEP = 2.0, 0.01
GOAL = (1.0, 0.5)


@pytest.fixture(scope="module")
def ref_ssp(built_fmus, tmp_path_factory):
    s = System("ref")
    s.add_fmu("robot", built_fmus[("DiffDrive", 2)], parameters={"omega_L": WL, "omega_R": WR})
    return export_ssp(s, tmp_path_factory.mktemp("ssp") / "ref.ssp", step=STEP, stop=STOP)


def alone(ssp, params, stop=STOP, step=STEP):
    s = import_ssp(ssp)
    try:
        for ref, v in params.items():
            inst, var = ref.split(".", 1)
            s.system.instances[inst].component.set_parameters({var: v})
        return s.system.run(stop=stop, step=step)
    finally:
        s.close()


def circle(r, L, T, h=STEP):
    """Closed form from the origin (docs/models.md §2-3): final x, y and the summed chords of the steps."""
    v, w = r * (WL + WR) / 2, r * (WR - WL) / L
    n = round(T / h)
    return v / w * math.sin(w * T), v / w * (1 - math.cos(w * T)), n * 2 * (v / w) * math.sin(w * h / 2)


METRICS = ["x=final(robot.x)", "path=path_length(robot.x,robot.y)",
           f"err=distance(robot.x,robot.y,{GOAL[0]},{GOAL[1]})", "wmax=absmax(robot.omega)"]


def by_hand(res):
    x, y = res["robot.x"], res["robot.y"]
    return {"x": x[-1], "path": np.sum(np.hypot(np.diff(x), np.diff(y))),
            "err": math.hypot(x[-1] - GOAL[0], y[-1] - GOAL[1]), "wmax": np.max(np.abs(res["robot.omega"]))}


def crash_if(data, params):
    """A metric whose worker process dies on one parameter set."""
    if params["robot.L"] == 0.4:
        os._exit(3)
    return float(data["robot.x"][-1])


def test_grid_sweep_every_metric_equals_the_run_done_alone(ref_ssp, tmp_path):
    rs, Ls = np.linspace(0.04, 0.06, 3), [0.25, 0.35]
    res = sweep(ref_ssp, grid={"robot.r": rs, "robot.L": Ls}, metrics=METRICS, out=tmp_path,
                executor="processes", workers=2, progress=False)
    assert len(res.rows) == 6 and res.n_failed == 0 and len(res.ran) == 6
    assert [(r["params"]["robot.r"], r["params"]["robot.L"]) for r in res.rows] == \
        [(a, b) for a in rs for b in Ls]
    for row in res.rows:
        p = row["params"]
        ref = alone(ref_ssp, p)
        assert row["metrics"] == pytest.approx(by_hand(ref), rel=0, abs=0)
        x, y, path = circle(p["robot.r"], p["robot.L"], STOP)
        assert row["metrics"]["x"] == pytest.approx(x, abs=1e-12)
        assert row["metrics"]["path"] == pytest.approx(path, abs=1e-12)
        assert row["metrics"]["err"] == pytest.approx(math.hypot(x - GOAL[0], y - GOAL[1]), abs=1e-12)
        assert row["metrics"]["wmax"] == pytest.approx(p["robot.r"] * (WR - WL) / p["robot.L"], rel=1e-15)
        # the per-run signal file holds the run's recorded signals exactly
        sig = Result.read_csv(tmp_path / "signals" / f"{row['run_id']}.csv")
        np.testing.assert_array_equal(sig["robot.x"], ref["robot.x"])
        np.testing.assert_array_equal(sig["time"], ref["time"])
    # each worker process loaded the FMU once and reset it for every later run
    per_worker = {}
    for row in res.rows:
        per_worker.setdefault(row["worker"], []).append(row)
    assert 1 <= len(per_worker) <= 2
    for rows in per_worker.values():
        assert max(r["instantiations"] for r in rows) == 1 and max(r["extractions"] for r in rows) == 1
        assert sorted(r["resets"] for r in rows) == list(range(len(rows)))
    # tidy table: CSV and Parquet hold the same rows
    with open(tmp_path / "runs.csv") as f:
        table = list(csv.DictReader(f))
    assert [float(t["err"]) for t in table] == [r["metrics"]["err"] for r in res.rows]
    assert [t["status"] for t in table] == ["ok"] * 6 and [float(t["robot.L"]) for t in table] == Ls * 3
    import pyarrow.parquet as pq
    pt = pq.read_table(tmp_path / "runs.parquet").to_pydict()
    assert pt["run_id"] == [t["run_id"] for t in table] and pt["x"] == [r["metrics"]["x"] for r in res.rows]
    import matplotlib.image as mpimg
    for m in ("x", "path", "err", "wmax"):
        img = mpimg.imread(tmp_path / "plots" / f"{m}.png")
        assert img.ndim == 3 and img.shape[0] > 200


def test_monte_carlo_with_a_seed_is_the_same_on_every_executor(ref_ssp, tmp_path):
    samples = {"robot.r": Normal(0.05, 0.003), "robot.L": Uniform(0.25, 0.35)}
    kw = dict(samples=samples, runs=6, seed=11, metrics=METRICS[:3], progress=False, plots=False)
    serial = sweep(ref_ssp, executor="serial", out=tmp_path / "serial", **kw)
    procs = sweep(ref_ssp, executor="processes", workers=2, out=tmp_path / "procs", **kw)
    dask = sweep(ref_ssp, executor="dask", workers=2, out=tmp_path / "dask", **kw)
    for k, row in enumerate(serial.rows):
        # sample k from the seed alone, in the order given (hand derivation of the documented draw)
        rng = np.random.default_rng(np.random.SeedSequence(11, spawn_key=(k,)))
        assert row["params"] == {"robot.r": rng.normal(0.05, 0.003), "robot.L": rng.uniform(0.25, 0.35)}
        for other in (procs, dask):
            o = other.rows[k]
            assert (o["run_id"], o["params"], o["metrics"], o["status"]) == \
                (row["run_id"], row["params"], row["metrics"], "ok")
        x, y, _ = circle(row["params"]["robot.r"], row["params"]["robot.L"], STOP)
        assert row["metrics"]["x"] == pytest.approx(x, abs=1e-12)
    assert len({r["worker"] for r in procs.rows + dask.rows}) >= 2   # really other processes
    assert all(r["worker"] != serial.rows[0]["worker"] for r in procs.rows + dask.rows)
    assert max(r["instantiations"] for r in dask.rows) == 1
    # sample k does not depend on how many runs there are
    assert [t.params for t in plan(samples=samples, runs=3, seed=11)] == [r["params"] for r in serial.rows[:3]]
    assert plan(samples=samples, runs=3, seed=12)[0].params != serial.rows[0]["params"]


def test_failing_runs_are_recorded_and_a_restart_runs_only_the_missing_ones(ref_ssp, tmp_path):
    grid = {"robot.r": [-0.05, 0.05], "robot.L": [0.2, 0.3, 0.4]}
    metrics = [Metric("x", crash_if), "path=path_length(robot.x,robot.y)"]
    res = sweep(ref_ssp, grid=grid, metrics=metrics, out=tmp_path, workers=2, progress=False)
    st = {(r["params"]["robot.r"], r["params"]["robot.L"]): r for r in res.rows}
    for L in (0.2, 0.3, 0.4):  # FMU error at initialisation: the model refuses r < 0
        assert st[(-0.05, L)]["status"] == "failed"
        assert "instance 'robot'" in st[(-0.05, L)]["error"] and "r must be > 0" in st[(-0.05, L)]["error"]
    assert st[(0.05, 0.4)]["status"] == "failed"
    # exit code 3, unless the forkserver lost the status (under load; it then says 255)
    assert st[(0.05, 0.4)]["error"] in ("worker process died while running this run (exit code 3)",
                                        "worker process died while running this run "
                                        "(exit code 255, or a status the forkserver lost)")
    for L in (0.2, 0.3):
        assert st[(0.05, L)]["status"] == "ok"
        assert st[(0.05, L)]["metrics"]["x"] == pytest.approx(circle(0.05, L, STOP)[0], abs=1e-12)
    assert res.n_failed == 4

    # the journal lost the lines of the two good runs (as if stopped before they finished):
    # the restart runs exactly those two
    journal = (tmp_path / "runs.jsonl").read_text().splitlines()
    lost = [json.loads(line)["run_id"] for line in journal if json.loads(line)["status"] == "ok"]
    assert len(lost) == 2
    (tmp_path / "runs.jsonl").write_text("\n".join(l for l in journal if json.loads(l)["run_id"] not in lost) + "\n")
    kept = {p: p.stat().st_mtime_ns for p in (tmp_path / "signals").iterdir()}
    again = sweep(ref_ssp, grid=grid, metrics=metrics, out=tmp_path, executor="serial", progress=False)
    assert sorted(again.ran) == sorted(lost) and len(again.skipped) == 4
    assert [(r["run_id"], r["status"], r["metrics"]) for r in again.rows] == \
        [(r["run_id"], r["status"], r["metrics"]) for r in res.rows]
    for p, t in kept.items():
        if p.stem not in lost:
            assert p.stat().st_mtime_ns == t
    # complete now: nothing runs; a wider grid runs only its new points
    assert sweep(ref_ssp, grid=grid, metrics=metrics, out=tmp_path, executor="serial", progress=False).ran == []
    wider = sweep(ref_ssp, grid={"robot.r": [-0.05, 0.05, 0.06], "robot.L": [0.2, 0.3]}, metrics=metrics,
                  out=tmp_path, executor="serial", progress=False)
    assert len(wider.ran) == 2 and {wider.rows[i]["params"]["robot.r"] for i in (4, 5)} == {0.06}
    assert wider.rows[4]["metrics"]["x"] == pytest.approx(circle(0.06, 0.2, STOP)[0], abs=1e-12)
    # the folder belongs to this sweep: another experiment is refused
    with pytest.raises(SweepError, match="holds a different sweep"):
        sweep(ref_ssp, grid=grid, metrics=metrics, out=tmp_path, stop=1.0, progress=False)


def test_fmi3_system_instances_are_reset_between_runs(built_fmus, tmp_path):
    s = System("ref3")
    s.add_fmu("robot", built_fmus[("DiffDrive", 3)], parameters={"omega_L": WL, "omega_R": WR})
    ssp = export_ssp(s, tmp_path / "ref3.ssp", step=STEP, stop=1.0)
    res = sweep(ssp, grid={"robot.L": [0.25, 0.3, 0.35]}, metrics=METRICS, out=tmp_path / "out",
                executor="serial", progress=False, plots=False)
    assert [r["resets"] for r in res.rows] == [0, 1, 2] and res.rows[-1]["instantiations"] == 1
    for row in res.rows:
        assert row["metrics"] == by_hand(alone(ssp, row["params"], stop=1.0))
        assert row["metrics"]["x"] == pytest.approx(circle(0.05, row["params"]["robot.L"], 1.0)[0], abs=1e-12)


@pytest.mark.parametrize("fmi", [2, 3])
def test_single_fmu_sweep_matches_fmpy_simulate_fmu(built_fmus, tmp_path, fmi):
    from fmpy import simulate_fmu
    fmu = built_fmus[("DiffDrive", fmi)]
    res = sweep(fmu, grid={"r": [0.04, 0.06]}, constants={"omega_L": WL, "omega_R": WR}, stop=1.0, step=0.01,
                metrics=["x=final(x)", "path=path_length(x,y)"], out=tmp_path, executor="serial", progress=False)
    assert res.n_failed == 0
    for row in res.rows:
        ref = simulate_fmu(str(fmu), start_values={"r": row["params"]["r"], "omega_L": WL, "omega_R": WR},
                           stop_time=1.0, output_interval=0.01)
        sig = Result.read_csv(tmp_path / "signals" / f"{row['run_id']}.csv")
        np.testing.assert_array_equal(sig["x"], ref["x"])
        np.testing.assert_array_equal(sig["phi"], ref["phi"])
        assert row["metrics"]["x"] == ref["x"][-1]
        assert row["metrics"]["path"] == pytest.approx(circle(row["params"]["r"], 0.3, 1.0)[2], abs=1e-12)
    assert [r["instantiations"] for r in res.rows] == [1, 1] and [r["resets"] for r in res.rows][1] >= 1


def test_cli_sweep_and_its_errors(ref_ssp, tmp_path, capsys):
    from wmr_fmu.apps.cosim import main as co_sim_main
    out = tmp_path / "cli"
    rc = co_sim_main(["sweep", str(ref_ssp), "--param", "robot.r=0.04:0.06:3", "--param", "robot.L=0.3",
                      "--metric", "x=final(robot.x)", "--serial", "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    with open(out / "runs.csv") as f:
        table = list(csv.DictReader(f))
    assert [float(t["robot.r"]) for t in table] == [0.04, 0.05, 0.06]
    assert [float(t["x"]) for t in table] == pytest.approx([circle(r, 0.3, STOP)[0] for r in (0.04, 0.05, 0.06)],
                                                           abs=1e-12)
    bad = [
        (["--param", "robot.rr=1:2:3"], "no variable 'robot.rr'"),
        (["--param", "robot.rr=1:2:3"], "closest: robot.r"),
        (["--param", "robot.x=1:2:3"], "robot.x is a output"),
        (["--param", "robot.r=1:2"], "expected robot.r=START:STOP:COUNT"),
        (["--param", "robot.r=1:2:0"], "count '0' must be an integer >= 1"),
        (["--sample", "robot.r=gauss(1,2)"], "DIST one of normal, uniform, lognormal"),
        (["--sample", "robot.r=normal(1,-2)", "--runs", "2"], "sigma >= 0"),
        (["--sample", "robot.r=normal(0.05,0.001)"], "--runs N is needed"),
        (["--param", "robot.r=0.04,0.05", "--metric", "e=final(robot.z)"], "signal 'robot.z' is not recorded"),
        (["--param", "robot.r=0.04,0.05", "--metric", "e=median(robot.x)"], "unknown function 'median'"),
        (["--param", "robot.r=0.04,0.05", "--metric", "e=distance(robot.x,robot.y)"], "takes 2 signal(s) and 2"),
        (["--param", "robot.r=0.04,0.05", "--metric", "e=pose_error(robot.x,robot.y,1,2)"], "takes 4 signal(s) and 0"),
        (["--param", "robot.r=0.04,0.05", "--stop", "1.0"], "holds a different sweep (experiment"),
        (["--param", "robot.r=0.04,0.05", "--chunk", "0"], "--chunk must be an integer >= 1, got 0"),
    ]
    for args, msg in bad:
        rc = sweep_main([str(ref_ssp), *args, "--serial", "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 2 and msg in err, (args, err)
    assert sweep_main([str(tmp_path / "none.ssp"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_specs_and_run_ids():
    assert parse_grid("robot.r=0:1:5") == ("robot.r", [0.0, 0.25, 0.5, 0.75, 1.0])
    assert parse_grid("a.b=1,2.5") == ("a.b", [1.0, 2.5]) and parse_grid("a.b=3") == ("a.b", [3.0])
    ref, d = parse_sample("m.J=lognormal(0,0.25)")
    assert ref == "m.J" and d.draw(np.random.default_rng(0)) == np.random.default_rng(0).lognormal(0, 0.25)
    # ids depend on the values, not on the order of the parameters nor on their number type
    assert run_id({"a.x": 1.0, "b.y": 2}) == run_id({"b.y": 2, "a.x": np.float64(1.0)})
    assert run_id({"a.x": 1.0}) != run_id({"a.x": 1.0 + 1e-15}) != run_id({"a.x": 1.0}, seed=1, sample=0)
    tasks = plan(grid={"a.x": [1.0, 2.0], "b.y": [0, 1, 2]})
    assert [t.params for t in tasks][:4] == [{"a.x": 1.0, "b.y": 0}, {"a.x": 1.0, "b.y": 1},
                                             {"a.x": 1.0, "b.y": 2}, {"a.x": 2.0, "b.y": 0}]
    with pytest.raises(ValueError, match="normal"):
        Normal(0.0, float("nan"))
    # replicates without sampled parameters: an FMU seed per sample from (seed, k) alone
    reps = plan(runs=3, seed=5, seed_param="noise.seed", constants={"a.x": 1.0})
    want = [int(np.random.SeedSequence(5, spawn_key=(k, 0)).generate_state(1)[0] & 0x7FFFFFFF) for k in range(3)]
    assert [t.fmu_seed for t in reps] == [{"noise.seed": w} for w in want] and len(set(want)) == 3
    assert len({t.run_id for t in reps}) == 3 and all(t.params == {"a.x": 1.0} for t in reps)


def test_grid_sweep_over_the_demo_reference_system(built_fmus, tmp_path):
    demo = pytest.importorskip("wmr_fmu.apps.demo")
    if not hasattr(demo, "reference_system"):
        pytest.skip("wmr_fmu.apps.demo has no reference_system")
    names = getattr(demo, "FMU_NAMES", ())
    missing = [n for n in names if (n, 2) not in built_fmus]
    if not names or missing:
        pytest.skip(f"reference system FMUs not in the catalog: {', '.join(missing)}")
    system = demo.reference_system({n: built_fmus[(n, 2)] for n in names})
    step = getattr(demo, "STEP", 1e-2)
    stop = 20 * step
    ssp = export_ssp(system, tmp_path / "reference.ssp", step=step, stop=stop)
    metrics = ["x=final(robot.x)", "path=path_length(robot.x,robot.y)", "tau=absmax(motor_L.tau)",
               "odo=pose_error(odo_exact.x,odo_exact.y,robot.x,robot.y)"]
    res = sweep(ssp, grid={"robot.m": [7.0, 9.0], "robot.J": [0.45]}, metrics=metrics, out=tmp_path / "out",
                workers=1, progress=False, plots=False)
    assert res.n_failed == 0 and len(res.rows) == 2
    n = len(system.instances)  # one worker process: instantiated for the first run, reset for the second
    assert [(r["instantiations"], r["resets"]) for r in res.rows] == [(n, 0), (n, n)]
    for row in res.rows:
        ref = alone(ssp, row["params"], stop=stop, step=step)
        x, y = ref["robot.x"], ref["robot.y"]
        assert row["metrics"] == {"x": x[-1], "path": np.sum(np.hypot(np.diff(x), np.diff(y))),
                                  "tau": np.max(np.abs(ref["motor_L.tau"])),
                                  "odo": math.hypot(ref["odo_exact.x"][-1] - x[-1], ref["odo_exact.y"][-1] - y[-1])}


def test_dask_scheduler_address_records_a_dead_worker_and_an_fmu_error(ref_ssp, tmp_path, monkeypatch):
    dask = pytest.importorskip("dask")
    from distributed import LocalCluster
    # the killed workers of a scheduler the sweep did not start cannot clean up: not in /tmp
    (tmp_path / "tmp").mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    # a scheduler that does not retry a task whose worker died, one task per worker at a time
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        res = sweep(ref_ssp, grid={"robot.r": [-0.05, 0.05], "robot.L": [0.3, 0.4]}, stop=1.0,
                    metrics=[Metric("x", crash_if)], out=tmp_path, executor="dask",
                    scheduler=cluster.scheduler_address, progress=False, plots=False)
    finally:
        cluster.close()
    st = {(r["params"]["robot.r"], r["params"]["robot.L"]): r for r in res.rows}
    assert "r must be > 0" in st[(-0.05, 0.3)]["error"] and "r must be > 0" in st[(-0.05, 0.4)]["error"]
    assert st[(0.05, 0.4)]["status"] == "failed" and "worker process died" in st[(0.05, 0.4)]["error"]
    assert "KilledWorker" in st[(0.05, 0.4)]["error"]
    assert st[(0.05, 0.3)]["status"] == "ok"
    assert st[(0.05, 0.3)]["metrics"]["x"] == pytest.approx(circle(0.05, 0.3, 1.0)[0], abs=1e-12)


def test_a_step_failure_keeps_its_rows_and_the_next_run_starts_afresh(tmp_path):
    from fmus_for_tests import HERE
    from wmr_fmu.fmi.package import installed_library
    FmuBuilder = installed_library("pythonfmu")[1]
    fmu = FmuBuilder.build_FMU(HERE / "Failing.py", dest=tmp_path, project_files=[HERE / "_structure.py"])
    s = System("stall")
    s.add_fmu("c", fmu)
    ssp = export_ssp(s, tmp_path / "stall.ssp", step=0.1, stop=1.0)
    res = sweep(ssp, grid={"c.t_fail": [0.3, 5.0, 0.45]}, metrics=["n=final(c.n)"], out=tmp_path / "out",
                executor="serial", progress=False, plots=False)
    fail1, ok, fail2 = res.rows
    assert fail1["status"] == "failed" and "instance 'c' failed its step at t = 0.3 s" in fail1["error"]
    assert "motor stalled at t=0.300" in fail1["error"]
    assert ok["status"] == "ok" and ok["metrics"] == {"n": 10.0}   # 10 steps counted from zero again
    assert fail2["status"] == "failed" and "at t = 0.5 s" in fail2["error"]
    # the rows up to the failure are kept: n counts the steps taken, 0..3 and 0..5
    for row, n in ((fail1, 3), (fail2, 5)):
        sig = Result.read_csv(tmp_path / "out" / "signals" / f"{row['run_id']}.csv")
        np.testing.assert_array_equal(sig["c.n"], np.arange(n + 1))
        np.testing.assert_allclose(sig["time"], 0.1 * np.arange(n + 1), atol=1e-12)
    # started again: nothing runs, unless the failed runs are asked for again
    kw = dict(grid={"c.t_fail": [0.3, 5.0, 0.45]}, metrics=["n=final(c.n)"], out=tmp_path / "out",
              executor="serial", progress=False, plots=False)
    assert sweep(ssp, **kw).ran == []
    again = sweep(ssp, retry_failed=True, **kw)
    assert sorted(again.ran) == sorted([fail1["run_id"], fail2["run_id"]]) and again.n_failed == 2


@pytest.mark.parametrize("fmi", [2, 3])
def test_reset_hook_initialises_again_with_the_parameters_set_now(built_fmus, fmi):
    from co_sim.fmu import FmuComponent
    fmu = built_fmus[("DiffDrive", fmi)]
    c = FmuComponent("robot", fmu, reuse=True)
    s = System("reuse")
    s.add_component(c, {"omega_L": WL, "omega_R": WR, "r": 0.04, "L": 0.25})
    try:
        first = s.run(stop=1.0, step=STEP)
        assert c.fmu is not None and c.counts == {"instantiations": 1, "resets": 0}
        # r and L dropped: after the reset the FMU's own start values (r = 0.05 m, L = 0.3 m) apply
        c.clear_parameters()
        c.set_parameters({"omega_L": WL, "omega_R": WR})
        second = s.run(stop=1.0, step=STEP)
        assert c.counts == {"instantiations": 1, "resets": 1}
    finally:
        c.close()
    assert c.fmu is None and not c.unzipdir.exists()
    assert first["robot.x"][-1] == pytest.approx(circle(0.04, 0.25, 1.0)[0], abs=1e-12)
    assert second["robot.x"][-1] == pytest.approx(circle(0.05, 0.3, 1.0)[0], abs=1e-12)
    assert second["robot.phi"][0] == 0.0   # the state starts from the start values again


def test_chunks_do_not_change_the_results_and_a_death_in_a_chunk_fails_only_its_run(ref_ssp, tmp_path):
    grid = {"robot.r": [0.045, 0.05, 0.055], "robot.L": [0.3, 0.4, 0.35]}
    metrics = [Metric("x", crash_if), "path=path_length(robot.x,robot.y)"]
    serial = sweep(ref_ssp, grid=grid, metrics=metrics[1:], out=tmp_path / "serial", executor="serial",
                   progress=False, plots=False)
    chunked = sweep(ref_ssp, grid=grid, metrics=metrics[1:], out=tmp_path / "chunked", workers=2, chunk=4,
                    progress=False, plots=False)
    assert [(r["run_id"], r["metrics"], r["status"]) for r in chunked.rows] == \
        [(r["run_id"], r["metrics"], "ok") for r in serial.rows]
    for r in serial.rows:   # the workers wrote the same signal files as the serial sweep
        assert r["signals_file"] == f"signals/{r['run_id']}.csv"
        assert (tmp_path / "chunked" / r["signals_file"]).read_bytes() == (tmp_path / "serial" / r["signals_file"]).read_bytes()
    assert not list((tmp_path / "chunked" / "signals").glob(".*"))   # no half-written files
    # the three runs with L = 0.4 kill their worker; chunks of 4 hold innocent runs as well
    for ex in ("processes", "dask"):
        res = sweep(ref_ssp, grid=grid, metrics=metrics, out=tmp_path / ex, executor=ex, workers=2, chunk=4,
                    progress=False, plots=False)
        for row, ref in zip(res.rows, serial.rows):
            if row["params"]["robot.L"] == 0.4:
                assert row["status"] == "failed" and "worker process died while running this run" in row["error"]
            else:
                assert row["status"] == "ok", (ex, row["error"])
                assert row["metrics"]["path"] == ref["metrics"]["path"]
                assert row["metrics"]["x"] == pytest.approx(
                    circle(row["params"]["robot.r"], row["params"]["robot.L"], STOP)[0], abs=1e-12)
        assert res.n_failed == 3
        journal = [json.loads(line) for line in (tmp_path / ex / "runs.jsonl").read_text().splitlines()]
        assert sorted(j["run_id"] for j in journal) == sorted(r["run_id"] for r in serial.rows)  # each once


def test_chunk_sizes():
    from co_sim.batch import TASK_SECONDS, _Chunker
    c = _Chunker(None, 2)
    assert c.size(100) == 1                      # nothing measured yet
    for _ in range(4):
        c.seen({"wall_time_s": TASK_SECONDS / 10})
    assert c.size(1000) == 10 and c.size(40) == 5 and c.size(3) == 1   # a quarter of what is left per worker
    c.seen({"wall_time_s": None})                # a failed run without a time does not count
    assert c.size(1000) == 10
    slow = _Chunker(None, 2)
    slow.seen({"wall_time_s": 2 * TASK_SECONDS})
    assert slow.size(1000) == 1
    assert _Chunker(7, 2).size(1000) == 7 and _Chunker(7, 2).size(3) == 3


def test_no_extraction_folder_is_left_behind(ref_ssp, tmp_path, monkeypatch):
    import tempfile
    import zipfile
    from co_sim.system import SystemDefinitionError
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setenv("TMPDIR", str(tmp))

    def folders():
        return sorted(p.name for p in tmp.iterdir() if p.name.startswith("co_sim_"))

    grid = {"robot.r": [-0.05, 0.05], "robot.L": [0.3, 0.4]}   # r < 0 fails at initialisation
    metrics = [Metric("x", crash_if)]                            # L = 0.4 kills its worker
    for ex in ("serial", "processes", "dask"):
        res = sweep(ref_ssp, grid=grid, metrics=metrics if ex != "serial" else ["x=final(robot.x)"], stop=0.5,
                    out=tmp_path / ex, executor=ex, workers=2, progress=False, plots=False)
        assert [r["status"] for r in res.rows] == \
            ["failed", "failed", "ok", "failed" if ex != "serial" else "ok"], (ex, [r["error"] for r in res.rows])
        assert folders() == [], ex
    # an SSP that fails to import after its FMUs were extracted (a connection to a missing variable)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ref_ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "SystemStructure.ssd":
                data = data.replace(b"</ssd:Elements>", b"</ssd:Elements><ssd:Connections><ssd:Connection "
                                    b'startElement="robot" startConnector="nope" endElement="robot" '
                                    b'endConnector="omega_L"/></ssd:Connections>', 1)
                assert b"nope" in data
            zout.writestr(info, data)
    with pytest.raises(SystemDefinitionError, match="nope"):
        import_ssp(bad)
    with pytest.raises(SystemDefinitionError, match="nope"):
        sweep(bad, grid={"robot.r": [0.05]}, out=tmp_path / "bad", progress=False)
    assert folders() == []


def test_workers_of_a_scheduler_let_go_of_the_target_when_the_sweep_ends(ref_ssp, tmp_path, monkeypatch):
    import tempfile
    from distributed import Client, LocalCluster
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setenv("TMPDIR", str(tmp))   # the workers' temporary folder
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        res = sweep(ref_ssp, grid={"robot.r": [0.04, 0.05, 0.06]}, stop=0.5, metrics=["x=final(robot.x)"],
                    out=tmp_path / "out", executor="dask", scheduler=cluster.scheduler_address, progress=False,
                    plots=False)
        assert res.n_failed == 0
        assert [r["metrics"]["x"] for r in res.rows] == pytest.approx(
            [circle(r, 0.3, 0.5)[0] for r in (0.04, 0.05, 0.06)], abs=1e-12)
        # the signals came back to this process, which wrote them
        assert all((tmp_path / "out" / r["signals_file"]).is_file() for r in res.rows)
        with Client(cluster) as c:
            assert sum(c.run(lambda: __import__("tempfile").gettempdir() == str(tmp)).values()) == 2
        assert sorted(p.name for p in tmp.iterdir() if p.name.startswith("co_sim_")) == []  # workers still alive
    finally:
        cluster.close()


# -- issue 18: native sweeps on the prepared fast path (co_sim.batch.prepared) ----------------------
def _native_ref_ssp(tmp_path, fmi=2):
    from wmr_fmu.apps import demo
    from wmr_fmu.native.build import build_native
    fmus = {p.stem: p for p in build_native(list(demo.FMU_NAMES), fmi)}
    return export_ssp(demo.reference_system(fmus), tmp_path / f"native{fmi}.ssp", step=0.01, stop=0.5)


NATIVE_METRICS = ["x=final(robot.x)", "odo_err=pose_error(odo_exact.x,odo_exact.y,robot.x,robot.y)",
                  "n=final(enc_L.count)"]


@pytest.mark.parametrize("fmi", (2, 3))
def test_native_sweep_on_the_fast_path_stores_what_the_per_run_path_stores(tmp_path, monkeypatch, fmi):
    """The same Monte Carlo (sampled masses, a noisy encoder with a per-run seed) without the
    kernel (Python loop, set-up per run) and on the fast path (reset instances, kernel), CSV and
    npy: the same metrics and bit-identical signal values, every run."""
    from co_sim import kernel
    from co_sim.batch.store import read_signals
    if kernel.library() is None:
        pytest.skip("no C compiler for the kernel")
    ssp = _native_ref_ssp(tmp_path, fmi)
    out = {}
    for k, fmt in (("0", "csv"), ("1", "csv"), ("1", "npy")):
        monkeypatch.setenv("CO_SIM_KERNEL", k)
        res = sweep(ssp, samples={"robot.m": Normal(8.0, 0.5)}, runs=8, seed=3, metrics=NATIVE_METRICS,
                    constants={"enc_L.miss_prob": 0.2}, seed_param="enc_L.seed", out=tmp_path / f"o{k}{fmt}",
                    executor="serial", plots=False, progress=False, signals_format=fmt)
        assert res.n_failed == 0
        out[k, fmt] = res
    base = out["0", "csv"]
    assert not any(r.get("fast_runs") for r in base.rows)
    counts = [r["metrics"]["n"] for r in base.rows]
    assert len(set(counts)) > 1          # the encoder seeds differ per run and change the counts
    for key in (("1", "csv"), ("1", "npy")):
        res = out[key]
        assert res.rows[-1]["fast_runs"] >= 7   # every run after the first on the fast path
        assert [r["metrics"] for r in res.rows] == [r["metrics"] for r in base.rows]
        for r in base.rows:
            a = read_signals(tmp_path / "o0csv" / "signals" / f"{r['run_id']}.csv")
            b = read_signals(tmp_path / f"o{key[0]}{key[1]}" / "signals" / f"{r['run_id']}.{key[1]}")
            assert a.names == b.names and a.values.tobytes() == b.values.tobytes()
            assert a.time.tobytes() == b.time.tobytes()
    # the CSV files themselves are byte for byte those of the per-run path
    for r in base.rows:
        assert (tmp_path / "o0csv" / "signals" / f"{r['run_id']}.csv").read_bytes() == \
            (tmp_path / "o1csv" / "signals" / f"{r['run_id']}.csv").read_bytes()


def _runner(tmp_path):
    from co_sim.batch.target import load_target
    from co_sim.batch.worker import Job, SystemRunner
    ssp = _native_ref_ssp(tmp_path)
    tgt = load_target(ssp)
    job = Job("ssp", tgt.sha256, str(ssp), ssp.name, 0.0, 0.5, 0.01, "jacobi", None, (), False)
    return SystemRunner(ssp), job


def _per_run(runner, job, params):
    """The run on the per-run path (fresh instances, System.run's Python loop)."""
    import dataclasses

    from co_sim import kernel
    for c in runner.fmus:
        c.free()
    with kernel.enabled_as(False):
        return runner.run(dataclasses.replace(job, kernel=False), params)


def test_reused_instances_give_the_fresh_instances_result_for_every_seed(tmp_path):
    from co_sim import kernel
    if kernel.library() is None:
        pytest.skip("no C compiler for the kernel")
    runner, job = _runner(tmp_path)
    try:
        seeds = [{"enc_L.seed": s, "enc_L.miss_prob": 0.3, "robot.m": 7.0 + 0.5 * s} for s in range(5)]
        fast = [runner.run(job, p) for p in seeds]
        assert runner.fast_runs == 5 and runner.prepared.verified and runner.prepared.reset_ok
        assert runner.reset_checks == 1 and runner.stats["instantiations"] == len(runner.fmus)
        again = [runner.run(job, p) for p in reversed(seeds)]   # reset runs, parameters going back
        assert [a.values.tobytes() for a in again] == [a.values.tobytes() for a in reversed(fast)]
        n_inst = len(runner.fmus)
        assert runner.stats["resets"] >= 4 * n_inst      # runs 2..5 reset instead of instantiating
        for p, a in zip(seeds, fast):
            b = _per_run(runner, job, p)
            assert a.values.tobytes() == b.values.tobytes() and a.time.tobytes() == b.time.tobytes()
        assert len({a["enc_L.count"].tobytes() for a in fast}) == 5
    finally:
        runner.close()


def test_an_fmu_whose_reset_keeps_state_is_found_and_instantiated_anew(tmp_path, monkeypatch):
    """A reset that returns OK but leaves something of the last run behind (here: the robot's
    x0 is 0.25 m after fmi2Reset instead of its start value): the first reset run differs from
    the run on fresh instances, so the runner warns and instantiates for every later run; the
    results stay those of fresh instances."""
    import ctypes

    from co_sim import kernel
    from co_sim.batch import prepared
    if kernel.library() is None:
        pytest.skip("no C compiler for the kernel")
    real = prepared._raw

    def no_reset(c, name):
        if name.endswith("Reset") and c.name == "robot":
            vr = (ctypes.c_uint32 * 1)(c._mv["x0"].valueReference)
            val = (ctypes.c_double * 1)(0.25)

            def leaky(comp):
                st = real(c, name)(comp)
                real(c, "fmi2SetReal")(comp, vr, 1, val)
                return st
            return leaky
        return real(c, name)
    monkeypatch.setattr(prepared, "_raw", no_reset)
    runner, job = _runner(tmp_path)
    try:
        runner.run(job, {"robot.m": 8.0})
        with pytest.warns(RuntimeWarning, match="reset FMU instances differs"):
            second = runner.run(job, {"robot.m": 8.0})
        assert runner.reset_checks == 1
        assert runner.prepared.reset_ok is False
        before = runner.stats["instantiations"]
        third = runner.run(job, {"robot.m": 9.0})
        assert runner.stats["instantiations"] == before + len(runner.fmus)   # instantiated anew
        for p, got in (({"robot.m": 8.0}, second), ({"robot.m": 9.0}, third)):
            want = _per_run(runner, job, p)
            assert got.values.tobytes() == want.values.tobytes()
    finally:
        runner.close()


def test_a_failing_reset_falls_back_to_instantiating_and_the_result_is_right(tmp_path, monkeypatch):
    from co_sim import kernel
    from co_sim.batch import prepared
    if kernel.library() is None:
        pytest.skip("no C compiler for the kernel")
    runner, job = _runner(tmp_path)
    try:
        runner.run(job, {"robot.m": 8.0})
        runner.run(job, {"robot.m": 8.5})
        real = prepared._raw
        monkeypatch.setattr(prepared, "_raw", lambda c, name: (lambda comp: 3) if name.endswith("Reset")
                            else real(c, name))
        before = runner.stats["instantiations"]
        got = runner.run(job, {"robot.m": 9.0})
        assert runner.stats["instantiations"] > before and runner.stats["fast_fallbacks"] == 1
        assert runner.prepared.reset_ok is False      # later runs instantiate anew, on the fast path
        fast = runner.fast_runs
        runner.run(job, {"robot.m": 9.5})
        assert runner.fast_runs == fast + 1 and runner.stats["fast_fallbacks"] == 1
        monkeypatch.setattr(prepared, "_raw", real)
        want = _per_run(runner, job, {"robot.m": 9.0})
        assert got.values.tobytes() == want.values.tobytes()
    finally:
        runner.close()


def test_signals_format_is_checked():
    from co_sim.batch import SweepSpec
    with pytest.raises(SweepError, match="signals_format must be one of csv, npy"):
        SweepSpec("x.ssp", signals_format="parquet")
