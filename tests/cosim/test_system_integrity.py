"""System stepping integrity: flagged divergence, real-time factor, streamed recording with
bounded memory and decimation, and export -> import of random systems giving bit-identical
results."""

import tracemalloc

import numpy as np
import pytest

from co_sim import results as results_mod
from co_sim.component import Component, Variable
from co_sim.ssp import export_ssp, import_ssp
from co_sim.system import System
from integrity_fmus import build
from wmr_fmu.apps.cosim import main as cli


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build(tmp_path_factory.mktemp("integrity_fmus"))


def loop(fmus, k):
    s = System("loop")
    s.add_fmu("a", fmus["Gain"], parameters={"k": k, "b": 1.0})
    s.add_fmu("b", fmus["Gain"], parameters={"k": k})
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    return s


def test_jacobi_run_of_a_divergent_loop_is_flagged(fmus, tmp_path, capsys):
    r = loop(fmus, 2.0).run(stop=10.0, step=0.1, algorithm="jacobi")
    # Jacobi: a_{n+1} = 2 b_n + 1, b_{n+1} = 2 a_n: a grows like 2^n (no warning before)
    a = np.zeros(101); b = np.zeros(101)
    for n in range(100):
        a[n + 1], b[n + 1] = 2 * b[n] + 1, 2 * a[n]
    np.testing.assert_array_equal(r["a.y"], a)
    peak = max(np.abs(a).max(), np.abs(b).max())
    assert r.flags == [f"Jacobi run of algebraic loop a.u -> a.y -> b.u -> b.y -> a.u diverged: |value| grew "
                       f"from 0 to {peak:.6g} (Jacobi delays the loop by one step and does not iterate it; "
                       f"Gauss-Seidel reports whether it converges)"]
    path = export_ssp(loop(fmus, 2.0), tmp_path / "l.ssp", step=0.1, stop=10.0, algorithm="jacobi")
    code = cli(["run", str(path), "--out", str(tmp_path / "l.csv")])
    err = capsys.readouterr().err
    assert code == 3 and "WARNING: result may be wrong: Jacobi run of algebraic loop" in err
    assert (tmp_path / "l.csv").exists()


def test_jacobi_run_of_a_converging_loop_is_not_flagged(fmus):
    r = loop(fmus, 0.5).run(stop=10.0, step=0.1, algorithm="jacobi")
    assert r.flags == []
    assert r["a.y"][-1] == pytest.approx(1 / (1 - 0.25), rel=1e-9)  # fixed point a = 0.5 (0.5 a) + 1


@pytest.mark.parametrize("factor", [0.0, -1.0, float("inf"), float("nan")])
def test_rt_factor_must_be_positive_and_finite(fmus, factor):
    with pytest.raises(ValueError, match=r"rt_factor must be a finite number > 0, got"):
        loop(fmus, 0.5).run(stop=0.3, step=0.1, realtime=True, rt_factor=factor)


def test_cli_refuses_rt_factor_zero(fmus, tmp_path, capsys):
    path = export_ssp(loop(fmus, 0.5), tmp_path / "l.ssp", step=0.1, stop=0.3)
    code = cli(["run", str(path), "--realtime", "--rt-factor", "0", "--out", str(tmp_path / "o.csv")])
    assert code == 2 and "rt_factor must be a finite number > 0, got 0.0" in capsys.readouterr().err


class Ramp(Component):
    """m outputs s0..s{m-1} = (j + 1) * t at the end of each step (a Python component, no FMU)."""

    def __init__(self, m=4, name="ramp"):
        self.name = name
        self.variables = {f"s{j}": Variable(f"s{j}", "output") for j in range(m)}
        self._k = np.arange(1, m + 1, dtype=float)

    def do_step(self, t, h):
        np.multiply(self._k, t + h, out=self._y)


def ramp_system(m=4):
    s = System("ramp")
    s.add_component(Ramp(m))
    return s


def _traced_run(n, h, m, out):
    tracemalloc.start()
    try:
        r = ramp_system(m).run(stop=n * h, step=h, out=out)
        return r, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_recording_streams_to_disk_with_bounded_memory(tmp_path, monkeypatch):
    h, m = 1e-3, 50
    monkeypatch.setattr(results_mod, "CHUNK_BYTES", 64 * 1024)
    monkeypatch.setattr(results_mod, "CSV_ROWS", 100)
    ramp_system(m).run(stop=10 * h, step=h, out=tmp_path / "warm.csv")  # imports outside the trace
    _, peak1 = _traced_run(1000, h, m, tmp_path / "r1.csv")
    n = 4000
    r, peak4 = _traced_run(n, h, m, tmp_path / "r.csv")
    full = (n + 1) * (m + 1) * 8  # a preallocated (rows x time+signals) array: 1.6 MB
    assert peak4 < 1.25 * peak1 and peak4 < full / 2, (peak1, peak4, full)  # memory does not grow with n
    assert isinstance(r.values.base, np.memmap) or isinstance(r.values, np.memmap)
    assert r.n_rows == n + 1
    t = np.array([0.0] + [0.0 + (k - 1) * h + h for k in range(1, n + 1)])  # the master's t + h
    np.testing.assert_array_equal(r["time"][1:], np.arange(1, n + 1) * h)
    np.testing.assert_array_equal(r["ramp.s0"][1:], t[1:])
    np.testing.assert_array_equal(r["ramp.s49"][1:], 50.0 * t[1:])
    data = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    assert data.shape == (n + 1, m + 1) and np.array_equal(data[:, 1:], np.asarray(r.values))


def test_recording_that_cannot_fit_on_disk_is_refused_before_it_starts():
    # 1e14 rows x 5 columns x 8 bytes: no disk holds it; refused before anything is allocated
    with pytest.raises(ValueError, match=r"recording 100000000000002 rows of 4 signals needs 3\.73e\+06 GiB "
                                         r"in .*GiB free: record fewer rows \(record_every / --record-every\)"):
        ramp_system().run(stop=1e9, step=1e-5)


@pytest.mark.parametrize("every, n", [(10, 100), (7, 100), (1, 5)])
def test_record_every_keeps_every_nth_step_and_the_last(every, n):
    h = 0.01
    r = ramp_system().run(stop=n * h, step=h, record_every=every)
    steps = sorted(set(range(every, n + 1, every)) | {n})
    assert r.n_rows == 1 + len(steps)
    np.testing.assert_array_equal(r["time"], [0.0] + [j * h for j in steps])
    np.testing.assert_array_equal(r["ramp.s1"][1:], [2 * (((j - 1) * h) + h) for j in steps])


def test_cli_record_every_and_refusal(fmus, tmp_path, capsys):
    path = export_ssp(loop(fmus, 0.5), tmp_path / "l.ssp", step=0.1, stop=1.0)
    assert cli(["run", str(path), "--record-every", "5", "--out", str(tmp_path / "o.csv")]) == 0
    data = np.loadtxt(tmp_path / "o.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], [0.0, 0.5, 1.0], atol=1e-12)
    with pytest.raises(SystemExit) as e:
        cli(["run", str(path), "--record-every", "0"])
    assert e.value.code == 2 and "--record-every: must be an integer >= 1, got '0'" in capsys.readouterr().err


# -- export -> import of random systems -------------------------------------------------------

def random_system(fmus, rng):
    """Gain/Integrator/Wheel instances, random parameters of every type, transformations and
    rates, connected output -> input where type and unit allow (feedback through Integrator)."""
    s = System(f"rand{rng.integers(1 << 30)}")
    kinds = rng.choice(["Gain", "Integrator", "Wheel"], size=int(rng.integers(2, 6)))
    for i, kind in enumerate(kinds):
        name = f"{kind.lower()}{i}"
        if kind == "Gain":
            p = {"k": float(rng.normal()), "b": float(rng.normal())}
        elif kind == "Integrator":
            p = {"x0": float(rng.normal()), "u": float(rng.normal())}
        else:
            chars = list("abc xyz<>&\"'é")
            p = {"r": float(rng.uniform(0.01, 0.2)), "x0": float(rng.normal()),
                 "cpr": int(rng.integers(1, 100_000)), "forward": bool(rng.integers(2)),
                 "label": "".join(rng.choice(chars, size=int(rng.integers(0, 8))))}
            p = {k: v for k, v in p.items() if rng.random() < 0.8}
        s.add_fmu(name, fmus[kind], parameters=p, rate=int(rng.integers(1, 4)))
    outs = [(n, v) for n, inst in s.instances.items() for v, var in inst.component.variables.items()
            if var.causality == "output" and var.type == "Real"]
    ins = [(n, v) for n, inst in s.instances.items() for v, var in inst.component.variables.items()
           if var.causality == "input"]
    rng.shuffle(ins)
    for n, v in ins:
        vin = s.instances[n].component.variables[v]
        ok = [o for o in outs if o[0] != n and not (s.variable(f"{o[0]}.{o[1]}").unit and vin.unit
                                                     and s.variable(f"{o[0]}.{o[1]}").unit != vin.unit)]
        if ok and rng.random() < 0.8:
            o = ok[int(rng.integers(len(ok)))]
            if rng.random() < 0.5:
                s.connect(f"{o[0]}.{o[1]}", f"{n}.{v}", factor=float(rng.normal()), offset=float(rng.normal()))
            else:
                s.connect(f"{o[0]}.{o[1]}", f"{n}.{v}")
    return s


@pytest.mark.parametrize("seed", range(8))
def test_export_import_of_random_systems_is_bit_identical(fmus, tmp_path, seed):
    rng = np.random.default_rng(seed)
    s = random_system(fmus, rng)
    h, stop = 0.05, 1.2
    for algorithm in ("jacobi", "gauss-seidel"):
        try:
            a = s.run(stop=stop, step=h, algorithm=algorithm)
        except Exception as e:  # a GS loop across rates cannot be iterated: same refusal after import
            a = e
        path = export_ssp(s, tmp_path / f"{seed}_{algorithm}.ssp", step=h, stop=stop, algorithm=algorithm)
        with import_ssp(path) as imp:
            assert imp.algorithm == algorithm and (imp.step, imp.stop) == (h, stop)
            for n, inst in s.instances.items():
                got = imp.system.instances[n]
                assert got.rate == inst.rate and got.parameters == inst.parameters, n
            assert imp.system.transforms == s.transforms
            assert sorted(imp.system.connections) == sorted(s.connections)
            if isinstance(a, Exception):
                with pytest.raises(type(a)):
                    imp.system.run(stop=stop, step=h, algorithm=algorithm)
                continue
            b = imp.system.run(stop=stop, step=h, algorithm=algorithm)
        assert a.names == b.names
        assert np.array_equal(a.time, b.time) and np.array_equal(a.values, b.values, equal_nan=True)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("cpr", [4294971392, -4294963200])
def test_catalog_encoder_cpr_outside_its_fmi_integer_type_is_refused(built_fmus, fmi, cpr):
    label = "FMI 2 Integer (int32)" if fmi == 2 else "FMI 3 Int32"
    with pytest.raises(ValueError, match=r"odo\.cpr = %d is outside the %s range \[-2147483648, 2147483647\]"
                                         % (cpr, label.replace("(", r"\(").replace(")", r"\)"))):
        System("s").add_fmu("odo", built_fmus[("DiffDriveOdometry", fmi)], parameters={"cpr": cpr})


REFUSALS = """
import gc, sys
from co_sim.component import StepFailed
from co_sim.system import System
for i in range(40):
    s = System("t")
    c = s.add_fmu("w", sys.argv[1], parameters={"cpr": -5})
    try:
        s.run(stop=0.3, step=0.1)
    except StepFailed as e:
        assert "cpr must be > 0, got -5" in str(e) and c.fatal
    assert "left allocated, no further FMI call" in c.log()
    del s, c
    gc.collect()
    junk = [dict(a=j) for j in range(10000)]
print("ok")
"""


def test_no_fmi_call_after_fatal_so_repeated_refusals_do_not_crash(fmus):
    # pythonfmu answers a Python exception at initialisation with Fatal; calling terminate or
    # freeInstance after that (FMI forbids it) corrupted the heap within a few runs
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run([sys.executable, "-c", REFUSALS, str(fmus["Wheel"])], capture_output=True, text=True,
                       timeout=300, env=env)
    assert p.returncode == 0 and p.stdout.strip() == "ok", (p.returncode, p.stderr[-1500:])
