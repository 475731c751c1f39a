"""co_sim.batch integrity: sweeps that cannot run are refused before any run (exit 2, naming the
parameter or flag), results survive a full disk and a kill -9, a bare .fmu goes through the
archive checks, integers outside the FMI range are refused instead of wrapping.

The references: the plan's runs against itertools.product; the restarted sweep against the
same sweep run in one go; the FMU's own log line (the one an SSP run of it quotes).
"""

import errno
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from co_sim.batch import MAX_STEPS, SweepError, SweepSpec, main as sweep_main, plan, sweep
from co_sim.batch import store as store_mod
from co_sim.batch.cli import flag_message
from co_sim.ssp import export_ssp
from co_sim.system import System

WL, WR = 8.0, 12.0
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ref_ssp(built_fmus, tmp_path_factory):
    s = System("ref")
    s.add_fmu("robot", built_fmus[("DiffDrive", 2)], parameters={"omega_L": WL, "omega_R": WR})
    return export_ssp(s, tmp_path_factory.mktemp("ssp") / "ref.ssp", step=0.01, stop=0.5)


def cli(args, capsys):
    t0 = time.perf_counter()
    rc = sweep_main([str(a) for a in args] + ["--no-progress"])
    err = capsys.readouterr().err
    return rc, err, time.perf_counter() - t0


def refused(rc, err, *words):
    assert rc == 2, err
    assert "Traceback" not in err and err.startswith("co-sim sweep: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)


# -- sizes: refused at once, nothing allocated -----------------------------------------------------------
def test_huge_grids_and_run_counts_are_refused_at_once(ref_ssp, tmp_path, capsys):
    out = tmp_path / "out"
    rc, err, dt = cli([ref_ssp, "--param", "robot.r=0.01:1:100000000", "--out", out], capsys)
    refused(rc, err, "robot.r", "count 100000000", "--max-runs 100000")
    assert dt < 5
    rc, err, dt = cli([ref_ssp, "--param", "robot.r=0.01:1:30000", "--param", "robot.L=0.2:0.4:30000",
                       "--out", out], capsys)
    refused(rc, err, "900000000 runs", "30000 x 30000", "--max-runs = 100000")
    assert dt < 5
    rc, err, dt = cli([ref_ssp, "--runs", "100000000", "--out", out], capsys)
    refused(rc, err, "100000000 runs", "--max-runs")
    assert dt < 5 and not out.exists()
    # the library says the same with its own names
    with pytest.raises(SweepError) as e:
        SweepSpec(ref_ssp, grid={"robot.r": range(30000), "robot.L": range(30000)})
    assert "max_runs = 100000" in str(e.value) and "--" not in str(e.value)
    t0 = time.perf_counter()   # one parameter's values are counted before they are copied
    with pytest.raises(SweepError, match=r"^grid 'robot.r': 1000000000 values, more than max_runs = 100000 runs"):
        sweep(ref_ssp, grid={"robot.r": range(10**9)}, out=out)
    assert time.perf_counter() - t0 < 1
    # the plan is lazy: its size without its runs, any run by index equal to the one iterated to
    p = plan(grid={"a.x": range(30000), "b.y": range(30000)}, runs=7)
    assert len(p) == 30000 * 30000 * 7
    assert p[-1].params == {"a.x": 29999, "b.y": 29999} and p[-1].sample == 6 and p[-1].index == len(p) - 1
    small = plan(grid={"a.x": [1.0, 2.0, 3.0], "b.y": [0, 1]}, samples={}, runs=2, seed=3)
    want = [(a, b, k) for a, b in itertools.product([1.0, 2.0, 3.0], [0, 1]) for k in range(2)]
    assert [(t.params["a.x"], t.params["b.y"], t.sample) for t in small] == want
    assert [(t.index, t.run_id) for t in small] == [(small[i].index, small[i].run_id) for i in range(len(small))]


def test_experiments_no_run_can_take_are_refused(ref_ssp, tmp_path, capsys):
    out = tmp_path / "out"
    for args, words in [(["--stop", "inf"], ["--stop must be a finite number", "inf"]),
                        (["--step", "1e-300"], ["--step 1e-300 s makes", f"more than {MAX_STEPS}"]),
                        (["--step", "nan"], ["--step must be a finite number"]),
                        (["--step", "0.03"], ["--step 0.03 s does not divide"]),
                        (["--stop", "-1"], ["--stop must be > --start"]),
                        (["--step", "-0.01"], ["--step must be > 0"])]:
        rc, err, _ = cli([ref_ssp, "--param", "robot.r=0.04,0.05", "--serial", "--out", out, *args], capsys)
        refused(rc, err, *words)
        assert not out.exists()   # refused before the folder was made
    with pytest.raises(SweepError, match=r"^stop must be a finite number of seconds, got inf$"):
        sweep(ref_ssp, stop=math.inf, out=out, progress=False)
    with pytest.raises(SweepError, match=r"^step 1e-300 s makes 5e\+299 steps"):
        sweep(ref_ssp, step=1e-300, out=out, progress=False)


def test_library_errors_name_fields_and_the_cli_names_flags(ref_ssp, tmp_path, capsys):
    from co_sim.batch import Normal
    cases = [(dict(runs=0), "runs must be an integer >= 1, got 0", ["--runs", "0"]),
             (dict(samples={"robot.r": Normal(0.05, 0.001)}),
              "runs is needed with samples or seed_param", ["--sample", "robot.r=normal(0.05,0.001)"]),
             (dict(chunk=0), "chunk must be an integer >= 1, got 0", ["--chunk", "0"]),
             (dict(grid={"robot.rr": [1, 2]}), "grid 'robot.rr': ref.ssp has no variable", ["--param", "robot.rr=1,2"]),
             (dict(grid={"robot.r": [0.04, 0.05]}, record=["robot.x"], metrics=["e=final(robot.y)"]),
              "add it to record", ["--param", "robot.r=0.04,0.05", "--record", "robot.x", "--metric",
                                   "e=final(robot.y)"])]
    for kw, lib, args in cases:
        with pytest.raises(SweepError) as e:
            sweep(ref_ssp, out=tmp_path / "lib", executor="serial", progress=False, **kw)
        assert lib in str(e.value) and "--" not in str(e.value), str(e.value)
        rc, err, _ = cli([ref_ssp, *args, "--serial", "--out", tmp_path / "cli"], capsys)
        assert rc == 2 and flag_message(e.value) in err, (err, flag_message(e.value))
    assert "--runs N is needed with --sample or --seed-param" in flag_message(
        SweepError("runs is needed with samples or seed_param", "runs", ("samples", "seed_param")))


# -- integers ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmi", [2, 3])
def test_integers_outside_the_fmi_range_are_refused_naming_the_parameter(built_fmus, tmp_path, capsys, fmi):
    fmu = built_fmus[("WheelEncoder", fmi)]
    typ = "Integer" if fmi == 2 else "Int32"
    for val in ("4294967296", "2147483648", "-2147483649", "1e10"):
        rc, err, _ = cli([fmu, "--param", f"cpr=1024,{val}", "--serial", "--stop", "0.1", "--step", "0.01",
                          "--out", tmp_path / "out"], capsys)
        refused(rc, err, "--param 'cpr'", f"cpr holds ({typ}, range [-2147483648, 2147483647])")
    rc, err, _ = cli([fmu, "--param", "cpr=1024.5,1", "--serial", "--out", tmp_path / "out"], capsys)
    refused(rc, err, "'cpr'", "not a whole number")
    # an SSP's FMU variable, from the library: field and parameter named, no flag
    s = System("enc")
    s.add_fmu("enc", fmu)
    ssp = export_ssp(s, tmp_path / "enc.ssp", step=0.01, stop=0.1)
    with pytest.raises(SweepError, match=r"^constants 'enc\.bits': value 4294967297 is outside what enc\.bits holds"):
        sweep(ssp, constants={"enc.bits": 2**32 + 1}, out=tmp_path / "lib", progress=False)
    # the edges are accepted: 2**31 - 1 goes through unchanged (plan and runs.csv hold what is simulated)
    res = sweep(ssp, grid={"enc.cpr": [1, 2**31 - 1]}, metrics=["c=final(enc.count)"], out=tmp_path / "ok",
                executor="serial", progress=False, plots=False)
    assert [r["params"]["enc.cpr"] for r in res.rows] == [1, 2**31 - 1] and res.n_failed == 0
    rows = (tmp_path / "ok" / "runs.csv").read_text().splitlines()
    assert [int(line.split(",")[4]) for line in rows[1:]] == [1, 2**31 - 1]


# -- the output folder ------------------------------------------------------------------------------
def test_an_unusable_out_folder_is_refused_without_a_traceback(ref_ssp, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    outs = [afile / "sub", Path("/sys/co_sim_sweep_test")]
    if os.geteuid() != 0:   # root writes into read-only folders
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        outs.append(ro / "out")
    for out in outs:
        rc, err, _ = cli([ref_ssp, "--param", "robot.r=0.04,0.05", "--serial", "--out", out], capsys)
        refused(rc, err, f"--out: cannot use {out} as the output folder")


def test_one_sweep_per_folder_at_a_time(ref_ssp, tmp_path):
    st = store_mod.Store(tmp_path, {"a": 1})
    try:
        with pytest.raises(SweepError, match=f"in use by another sweep \\(process {os.getpid()}\\)"):
            sweep(ref_ssp, out=tmp_path, executor="serial", progress=False)
    finally:
        st.close()


GRID = {"robot.r": [0.04, 0.045, 0.05, 0.055], "robot.L": [0.3, 0.35]}
METRICS = ["x=final(robot.x)", "y=final(robot.y)"]


def _rows(res):
    return [(r["run_id"], r["status"], r["metrics"]) for r in res.rows]


def test_a_torn_journal_line_is_cut_off_and_the_restart_runs_only_what_is_missing(ref_ssp, tmp_path):
    kw = dict(grid=GRID, metrics=METRICS, executor="serial", progress=False, plots=False, signals=False)
    whole = sweep(ref_ssp, out=tmp_path / "whole", **kw)
    assert whole.n_failed == 0 and len(whole.rows) == 8
    sweep(ref_ssp, out=tmp_path / "torn", **kw)
    journal = tmp_path / "torn" / "runs.jsonl"
    lines = journal.read_bytes().splitlines(keepends=True)
    # a crash in the middle of the 6th record: 5 whole ones and half a line
    journal.write_bytes(b"".join(lines[:5]) + lines[5][: len(lines[5]) // 2])
    again = sweep(ref_ssp, out=tmp_path / "torn", **kw)
    assert any("cut a torn last record" in n for n in again.repaired)
    done5 = [json.loads(x)["run_id"] for x in lines[:5]]
    assert sorted(again.skipped) == sorted(done5) and len(again.ran) == 3
    assert _rows(again) == _rows(whole)
    recs = [json.loads(x) for x in journal.read_bytes().splitlines()]   # every line a whole record
    assert sorted(r["run_id"] for r in recs) == sorted(r["run_id"] for r in whole.rows)


def test_a_full_disk_stops_the_sweep_with_whole_records_and_the_restart_finishes_it(ref_ssp, tmp_path,
                                                                                     monkeypatch, capsys):
    kw = dict(grid=GRID, metrics=METRICS, executor="serial", progress=False, plots=False, signals=False)
    whole = sweep(ref_ssp, out=tmp_path / "whole", **kw)
    real = os.write
    calls = {"n": 0}

    def full_disk(fd, data):   # the 4th record only partly fits, then the disk is full
        if fd == st["fd"]:
            calls["n"] += 1
            if calls["n"] == 4:
                return real(fd, data[: len(data) // 3])
            if calls["n"] > 4:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    st = {"fd": None}
    orig_init = store_mod.Store.__init__

    def init(self, *a, **k):
        orig_init(self, *a, **k)
        st["fd"] = self._fd

    monkeypatch.setattr(store_mod.Store, "__init__", init)
    monkeypatch.setattr(store_mod.os, "write", full_disk)
    out = tmp_path / "full"
    args = [ref_ssp, "--param", "robot.r=0.04,0.045,0.05,0.055", "--param", "robot.L=0.3,0.35",
            "--metric", METRICS[0], "--metric", METRICS[1], "--serial", "--no-plots", "--no-signals", "--out", out]
    rc, err, _ = cli(args, capsys)
    assert rc == 1 and "Traceback" not in err, err
    assert "stopped: journal" in err and "No space left" in err and "start the sweep again" in err
    data = (out / "runs.jsonl").read_bytes()
    assert data.endswith(b"\n") and len(data.splitlines()) == 3   # the torn 4th record was cut off again
    assert [json.loads(x)["run_id"] for x in data.splitlines()] == [r["run_id"] for r in whole.rows[:3]]
    monkeypatch.undo()
    again = sweep(ref_ssp, out=out, **kw)
    assert sorted(again.skipped) == sorted(r["run_id"] for r in whole.rows[:3]) and len(again.ran) == 5
    assert _rows(again) == _rows(whole)


# -- kill -9 of the sweep's process -------------------------------------------------------------------------
def test_kill_9_of_the_sweep_leaves_no_process_and_the_restart_cleans_its_scratch(ref_ssp, tmp_path):
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "out"
    grid = ["--param", "robot.r=0.04:0.06:12"]
    args = [str(ref_ssp), *grid, "--metric", "x=final(robot.x)", "--stop", "20", "--step", "0.01",
            "--workers", "2", "--chunk", "1", "--no-plots", "--no-progress", "--out", str(out)]
    # workers extracting into the scratch (with the shared extraction cache they extract nothing)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CO_SIM_EXTRACT_CACHE": "off"}
    main = subprocess.Popen([sys.executable, "-c", "import sys; from co_sim.batch import main; "
                             "sys.exit(main(sys.argv[1:]))", *args], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    journal = out / "runs.jsonl"
    procs, deadline = [], time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            procs = psutil.Process(main.pid).children(recursive=True)
            if journal.is_file() and len(journal.read_bytes().splitlines()) >= 2 and len(procs) >= 3:
                break
            assert main.poll() is None, main.stderr.read().decode()
            time.sleep(0.05)
        else:
            pytest.fail("the sweep did not get going")
        names = [p.cmdline() for p in procs]
        assert any("forkserver" in " ".join(c) for c in names), names   # the forkserver and its 2 workers
        scratch = sum(p.stat().st_size for p in (out / ".scratch").rglob("*") if p.is_file())
        assert scratch > 0   # the workers' extractions
        main.send_signal(signal.SIGKILL)
        main.wait(10)
        gone, alive = psutil.wait_procs(procs, timeout=10)
        assert alive == [], [(p.pid, p.cmdline()) for p in alive]
    finally:
        for p in procs:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
        if main.poll() is None:
            main.kill()
        main.stderr.close()
    done = {json.loads(x)["run_id"] for x in journal.read_bytes().splitlines()}
    assert (out / ".scratch").exists() and 2 <= len(done) < 12
    # the restart removes the scratch the killed sweep left and runs only the missing runs
    again = sweep(ref_ssp, grid={"robot.r": np.linspace(0.04, 0.06, 12).tolist()}, metrics=["x=final(robot.x)"],
                  stop=20, step=0.01, out=out, executor="serial", progress=False, plots=False)
    assert any("removed the scratch folder" in n for n in again.repaired)
    assert not (out / ".scratch").exists()
    assert set(again.skipped) == done and len(again.ran) == 12 - len(done) and again.n_failed == 0
    print(f"kill -9 after {len(done)} of 12 runs")
    assert not [p for p in (out / "signals").iterdir() if p.name.startswith(".")]


# -- a bare .fmu target -------------------------------------------------------------------------------
def _rezip(src, dst, change):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            r = change(info, zin.read(info))
            if r is not None:
                zout.writestr(*r)
    return dst


def test_a_bare_fmu_goes_through_the_archive_checks(built_fmus, tmp_path, capsys):
    src = built_fmus[("DiffDrive", 2)]
    md = zipfile.ZipFile(src).read("modelDescription.xml")
    bombs = {
        "escape.fmu": lambda i, d: (i, d) if i.filename != "modelDescription.xml" else None,
        "doctype.fmu": lambda i, d: (i, d.replace(b"?>", b'?><!DOCTYPE a [<!ENTITY e "x">]>', 1)
                                     if i.filename == "modelDescription.xml" else d),
        "malformed.fmu": lambda i, d: (i, d[: len(d) // 2] if i.filename == "modelDescription.xml" else d),
        "nomd.fmu": lambda i, d: None if i.filename == "modelDescription.xml" else (i, d),
        "notfmi.fmu": lambda i, d: (i, b"<?xml version='1.0'?><root/>" if i.filename == "modelDescription.xml"
                                    else d),
    }
    files = {n: _rezip(src, tmp_path / n, f) for n, f in bombs.items()}
    with zipfile.ZipFile(files["escape.fmu"], "a") as z:
        z.writestr("../escaped.txt", b"out")
        z.writestr("modelDescription.xml", md)
    link = zipfile.ZipInfo("binaries/link")
    link.external_attr = (0o120777 << 16)
    files["symlink.fmu"] = _rezip(src, tmp_path / "symlink.fmu", lambda i, d: (i, d))
    with zipfile.ZipFile(files["symlink.fmu"], "a") as z:
        z.writestr(link, "/etc/passwd")
    (tmp_path / "notzip.fmu").write_bytes(b"PK\x03\x04 not really")
    files["notzip.fmu"] = tmp_path / "notzip.fmu"
    stored = tmp_path / "crc.fmu"   # a flipped byte inside the stored (uncompressed) modelDescription.xml
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(stored, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info))
    raw = bytearray(stored.read_bytes())
    raw[raw.index(b"fmiModelDescription") + 3] ^= 0x01
    stored.write_bytes(bytes(raw))
    files["crc.fmu"] = stored
    for name, path in files.items():
        rc, err, _ = cli([path, "--param", "r=0.04,0.05", "--serial", "--out", tmp_path / "out" / name], capsys)
        refused(rc, err, name)
    assert not (tmp_path / "escaped.txt").exists() and not (tmp_path / "out" / "escaped.txt").exists()


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_failing_fmu_run_quotes_the_fmu_log(built_fmus, tmp_path, fmi):
    fmu = built_fmus[("DiffDrive", fmi)]
    res = sweep(fmu, grid={"r": [-0.05, 0.05]}, stop=0.1, step=0.01, metrics=["x=final(x)"], out=tmp_path,
                executor="serial", progress=False, plots=False)
    bad, ok = res.rows
    assert ok["status"] == "ok" and bad["status"] == "failed"
    assert "--- log of DiffDrive.fmu ---" in bad["error"] and "r must be > 0" in bad["error"], bad["error"]
