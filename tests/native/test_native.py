"""Native C FMUs (issue 8): built with gcc, checked in fmpy against the Python reference.

Every native FMU of both FMI versions: ``fmpy validate`` clean, the committed
test vectors (written by the Python reference, ``python -m wmr_fmu.native.vectors``)
reproduced to 1e-12 relative, the vectors themselves up to date. Per-model
physics checks against docs/models.md and closed forms live in test_native_models.py.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from wmr_fmu.fmi.reference import fmi_value
from wmr_fmu.native import build, vectors
from wmr_fmu.native.replay import Fmu, rel_error, replay

NAMES = build.native_names()
RTOL = 1e-12


@pytest.fixture(scope="session")
def native_fmus():
    """The shipped build (fmus/dist/native, -O2), rebuilt only where a source or definition changed."""
    paths = build.build_native(NAMES, (2, 3))
    return {(p.stem, int(p.parent.name[-1])): p for p in paths}


def test_every_model_folder_is_built():
    assert "DiffDrive" in NAMES
    assert all((build.model_dir(n) / "vectors.csv").is_file() for n in NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_committed_vectors_are_the_python_reference_today(name):
    header, rows = vectors.vectors(name)
    h2, committed = vectors.read(name)
    assert header == h2
    assert len(rows) == len(committed)
    for r, c in zip(rows, committed):
        assert r[0] == c["case"]
        np.testing.assert_array_equal(np.array(r[1:], dtype=float), [c[k] for k in header[1:]])


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_is_clean(native_fmus, name, fmi):
    assert validate_fmu(str(native_fmus[name, fmi])) == []


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_matches_python_reference_vectors(native_fmus, name, fmi):
    header, rows = vectors.read(name)
    res = replay(native_fmus[name, fmi], header, rows, build.load(name))
    assert len(res) >= 2
    for case, (ref, got) in res.items():
        assert ref.shape == got.shape and ref.shape[0] > 10
        assert np.all(np.isfinite(got)), case
        assert rel_error(ref, got) <= RTOL, f"{name} fmi{fmi} case {case}: {rel_error(ref, got):.3g}"


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_the_catalogs(native_fmus, name, fmi):
    """Names, value references, types, units, starts: as pythonfmu assigns them from the same definition."""
    defn = build.load(name)
    md = read_model_description(str(native_fmus[name, fmi]))
    got = {v.name: v for v in md.modelVariables}
    expect_vr = list(range(len(defn.variables))) if fmi == 2 else list(range(1, len(defn.variables) + 1))
    for var, vr in zip(defn.variables, expect_vr):
        mv = got[var.name]
        assert mv.valueReference == vr
        assert mv.causality == var.causality
        if var.type == "Real":
            assert mv.unit == var.unit
        if var.start is not None:
            assert float(mv.start) == float(var.to_raw(var.start))
    assert md.coSimulation.needsExecutionTool is False
    states = build.load(name).states
    assert (md.modelExchange is not None) == bool(states)
    assert [d.variable.name for d in md.derivatives] == [f"der({s})" for s in states]
    assert [d.variable.derivative.name for d in md.derivatives] == list(states)


@pytest.mark.parametrize("fmi", [2, 3])
def test_sources_listed_for_the_importing_tool(native_fmus, fmi):
    path = native_fmus["DiffDrive", fmi]
    md = read_model_description(str(path))
    srcs = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert set(srcs) == {f"fmi{fmi}_layer.c", "kinematics.c", "wmr_math.c", "model.c"}
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    assert {f"sources/{s}" for s in srcs} <= names
    assert f"binaries/{build.BINARY_DIR[fmi]}/DiffDrive.so" in names
    assert (fmi == 3) == ("sources/buildDescription.xml" in names)


@pytest.mark.parametrize("name,fmi", [("DiffDrive", 2), ("DiffDrive", 3), ("MecanumOdometry", 2), ("MecanumDynamics", 3)])
def test_compiles_from_its_own_sources_with_fmpy(native_fmus, name, fmi, tmp_path):
    """fmpy's CMake build of sources/ gives a binary that still reproduces the vectors."""
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    unzip = tmp_path / "fmu"
    extract(str(native_fmus[name, fmi]), str(unzip))
    so = unzip / "binaries" / build.BINARY_DIR[fmi] / f"{name}.so"
    so.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    assert so.is_file()
    rebuilt = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for p in unzip.rglob("*"):
            if p.is_file():
                zf.write(p, p.relative_to(unzip).as_posix())
    header, rows = vectors.read(name)
    for case, (ref, got) in replay(rebuilt, header, rows, build.load(name)).items():
        assert rel_error(ref, got) <= RTOL, case


def test_no_python_in_the_binary(native_fmus, tmp_path):
    """The shared object links only libc/libm: a host without Python can load it."""
    import subprocess

    so = tmp_path / "DiffDrive.so"
    with zipfile.ZipFile(native_fmus["DiffDrive", 2]) as zf:
        so.write_bytes(zf.read("binaries/linux64/DiffDrive.so"))
    r = subprocess.run(["readelf", "-d", str(so)], capture_output=True)
    needed = [ln for ln in r.stdout.decode().splitlines() if "NEEDED" in ln]
    assert needed and all(("libc.so" in ln) or ("libm.so" in ln) for ln in needed), needed


# --- docs/models.md §3 check values through the native binary (independent of the Python code) ---

@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("method,expected", [
    (3, (1.26221, 0.68955, 1.0)),
    (2, (1.31637, 0.71914, 1.0)),
    (1, (1.5, 0.0, 1.0)),
])
def test_models_md_check_values(native_fmus, fmi, method, expected):
    f = Fmu(native_fmus["DiffDrive", fmi])
    f.start()
    f.set({"r": 1.0, "L": 1.0, "integrator": method, "omega_L": 1.0, "omega_R": 2.0})
    f.exit_init()
    f.step(0.0, 1.0)
    np.testing.assert_allclose(f.get(["x", "y", "phi"]), expected, atol=5e-6)
    f.stop()


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_follows_the_circle(native_fmus, fmi):
    """fmpy's CVode integrates the ME interface; constant wheel speeds give the circle of radius v/omega."""
    r, L, wl, wr = 0.05, 0.3, 4.0, 6.0
    v, w = r * (wl + wr) / 2, r * (wr - wl) / L
    res = simulate_fmu(str(native_fmus["DiffDrive", fmi]), fmi_type="ModelExchange", stop_time=5.0,
                       relative_tolerance=1e-10, output_interval=0.1,
                       start_values={"omega_L": wl, "omega_R": wr, "phi0": 0.4, "x0": 1.0})
    t = res["time"]
    phi = 0.4 + w * t
    np.testing.assert_allclose(res["phi"], phi, atol=1e-8)
    np.testing.assert_allclose(res["x"], 1.0 + v / w * (np.sin(phi) - np.sin(0.4)), atol=1e-7)
    np.testing.assert_allclose(res["y"], -v / w * (np.cos(phi) - np.cos(0.4)), atol=1e-7)


# --- statuses, logging, state ---

@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("setting,needle", [
    ({"r": 0.0}, "r must be > 0, got 0"),
    ({"L": -1.0}, "L must be > 0, got -1"),
    ({"x0": math.nan}, "x0 must be finite"),
    ({"integrator": 7}, "integrator must be one of 1=euler, 2=rk2, 3=exact, got 7"),
])
def test_bad_parameter_is_an_error_at_exit_init_naming_it(native_fmus, fmi, setting, needle):
    f = Fmu(native_fmus["DiffDrive", fmi])
    msgs = []
    _instantiate_capturing(f, msgs)
    f.set(setting)
    with pytest.raises(FMICallException):
        f.exit_init()
    assert any(needle in m for m in msgs), msgs
    f.fmu.freeInstance()


def _instantiate_capturing(f, msgs, start_time=0.0):
    """Instantiate with a logger that appends every message to ``msgs``."""
    if f.fmi == 2:
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, calloc, free)
        from fmpy.logging import addLoggerProxy

        def logger(env, name, status, category, message):
            msgs.append(message.decode())

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))  # formats the variadic message in C
        f._keep = cb
        f.fmu.instantiate(callbacks=cb, loggingOn=True)
        f.fmu.setupExperiment(startTime=start_time)
        f.fmu.enterInitializationMode()
    else:
        def logger(env, status, category, message):
            msgs.append(message.decode())

        f.fmu.instantiate(loggingOn=True, logMessage=logger)
        f.fmu.enterInitializationMode(startTime=start_time)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name,value", [("omega_L", math.nan), ("omega_R", math.inf), ("omega_L", -math.inf)])
def test_non_finite_input_is_an_error_at_do_step_naming_it(native_fmus, fmi, name, value):
    f = Fmu(native_fmus["DiffDrive", fmi])
    msgs = []
    _instantiate_capturing(f, msgs)
    f.exit_init()
    f.step(0.0, 0.1)
    f.set({name: value})
    with pytest.raises(FMICallException):
        f.step(0.1, 0.1)
    assert any(f"input {name} must be finite" in m for m in msgs), msgs
    f.fmu.freeInstance()


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("h", [0.0, -0.1, math.nan, math.inf])
def test_bad_step_size_is_an_error(native_fmus, fmi, h):
    f = Fmu(native_fmus["DiffDrive", fmi])
    msgs = []
    _instantiate_capturing(f, msgs)
    f.exit_init()
    with pytest.raises(FMICallException):
        f.step(0.0, h)
    assert any("communicationStepSize must be finite and > 0" in m for m in msgs), msgs
    # the instance stays usable after a refused step
    f.set({"omega_L": 1.0, "omega_R": 1.0})
    f.step(0.0, 1.0)
    assert f.get(["x"])[0] == pytest.approx(0.05, rel=1e-15)
    f.fmu.freeInstance()


def _run(f, n, t0=0.0):
    for k in range(n):
        f.set({"omega_L": 3.0 + k, "omega_R": 5.0 - 0.5 * k})
        f.step(t0 + 0.1 * k, 0.1)
    return f.get(["x", "y", "phi", "v", "omega"])


@pytest.mark.parametrize("fmi", [2, 3])
def test_get_set_and_serialised_state_resume_bit_identically(native_fmus, fmi):
    f = Fmu(native_fmus["DiffDrive", fmi])
    f.start()
    f.exit_init()
    _run(f, 3)
    fmu = f.fmu
    st = fmu.getFMUState() if fmi == 3 else fmu.getFMUstate()
    ser = (fmu.serializeFMUState if fmi == 3 else fmu.serializeFMUstate)(st)
    after = _run(f, 4, 0.3)
    (fmu.setFMUState if fmi == 3 else fmu.setFMUstate)(st)
    assert _run(f, 4, 0.3) == after
    st2 = (fmu.deserializeFMUState if fmi == 3 else fmu.deSerializeFMUstate)(ser)
    _run(f, 2, 0.7)
    (fmu.setFMUState if fmi == 3 else fmu.setFMUstate)(st2)
    assert _run(f, 4, 0.3) == after
    (fmu.freeFMUState if fmi == 3 else fmu.freeFMUstate)(st)
    (fmu.freeFMUState if fmi == 3 else fmu.freeFMUstate)(st2)
    f.stop()


@pytest.mark.parametrize("fmi", [2, 3])
def test_reset_returns_to_the_start_values(native_fmus, fmi):
    f = Fmu(native_fmus["DiffDrive", fmi])
    f.start()
    f.exit_init()
    first = _run(f, 5)
    f.fmu.reset()
    if fmi == 2:
        f.fmu.setupExperiment(startTime=0.0)
        f.fmu.enterInitializationMode()
    else:
        f.fmu.enterInitializationMode(startTime=0.0)
    assert f.get(["omega_L", "r"]) == [0.0, 0.05]
    f.exit_init()
    assert f.get(["x", "y", "phi"]) == [0.0, 0.0, 0.0]
    assert _run(f, 5) == first
    f.stop()


@pytest.fixture(scope="session")
def c_host(tmp_path_factory):
    from wmr_fmu.native.host import build_host

    return build_host(tmp_path_factory.mktemp("host"))


@pytest.mark.parametrize("fmi", [2, 3])
def test_steps_in_the_c_host_with_no_python_in_the_process(native_fmus, c_host, fmi):
    """10^5 exact steps of a constant twist end on the closed-form circle; libpython never mapped."""
    from wmr_fmu.native.host import run_host

    r, L, wl, wr, n, h = 0.05, 0.3, 4.0, 6.0, 100000, 1e-3
    out = run_host(c_host, native_fmus["DiffDrive", fmi], n, h, {"omega_L": wl, "omega_R": wr}, ["x", "y", "phi"])
    assert out["python_in_process"] == 0.0
    v, w = r * (wl + wr) / 2, r * (wr - wl) / L
    phi = w * n * h
    assert out["phi"] == pytest.approx(phi, rel=1e-12)
    assert out["x"] == pytest.approx(v / w * math.sin(out["phi"]), abs=1e-9)
    assert out["y"] == pytest.approx(v / w * (1 - math.cos(out["phi"])), abs=1e-9)
    assert out["ns_per_step"] > 0


@pytest.mark.parametrize("name", NAMES)
def test_matches_python_reference_in_libcosim(native_fmus, name):
    """libcosim (FMI 2) steps the native FMU at a fixed 10 ms with the scripted inputs overridden
    before each step; the pure-Python adapter with the same inputs is the reference (1e-12 relative).
    libcosim keeps time in integer ns and passes h = t_(k+1) - t_k in double seconds, so the
    reference takes the same h."""
    lc = pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    del lc
    log_output_level(CosimLogLevel.ERROR)
    defn = build.load(name)
    h, n = 0.01, 300
    ex = CosimExecution.from_step_size(int(round(h * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(str(native_fmus[name, 2]), "dut"))
    man = CosimManipulator.create_override()
    ex.add_manipulator(man)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    ins = [v.name for v in defn.inputs if v.type == "Real"]
    iins = [v.name for v in defn.inputs if v.type in ("Integer", "UInt64")]  # FMI 2: a counter is an Integer
    outs = [v.name for v in defn.outputs if v.type == "Real"]
    iouts = [v.name for v in defn.outputs if v.type in ("Integer", "UInt64")]  # FMI 2: a counter is an Integer
    a = defn.adapter()
    params = {v.name: v.start for v in defn.parameters}
    a.setup(params)
    u0 = {v.name: v.start for v in defn.inputs}
    ns = int(round(h * 1e9))
    ref, got = [], []
    for j in range(n):
        t, t1 = j * ns / 1e9, (j + 1) * ns / 1e9
        u = {**u0, **defn.script(t)}
        if ins:
            man.slave_real_values(idx, [vr[k] for k in ins], [float(u[k]) for k in ins])
        if iins:
            man.slave_integer_values(idx, [vr[k] for k in iins], [int(u[k]) for k in iins])
        assert ex.step(1)
        y = a.do_step(t, t1 - t, u)
        ref.append([fmi_value(2, defn.by_name[k], y[k], params) for k in outs + iouts])
        got.append(obs.last_real_values(idx, [vr[k] for k in outs]) if outs else [])
        if iouts:
            got[-1] = list(got[-1]) + list(obs.last_integer_values(idx, [vr[k] for k in iouts]))
    ref, got = np.array(ref), np.array(got)
    assert np.ptp(ref, axis=0).max() > 0.1  # the run goes somewhere
    assert rel_error(ref, got) <= RTOL


@pytest.fixture(scope="session")
def fmu_issue_host(tmp_path_factory):
    """The C host of the FMU issue (tests/fmus/c_host/fmi2_host.c), built with gcc."""
    import subprocess
    from pathlib import Path

    src = Path(__file__).parents[1] / "fmus" / "c_host" / "fmi2_host.c"
    if not src.is_file() or shutil.which("gcc") is None:
        pytest.skip("the FMU issue's C host (tests/fmus/c_host/fmi2_host.c) or gcc is missing")
    exe = tmp_path_factory.mktemp("fmi2_host") / "fmi2_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Werror", "-o", str(exe), str(src), "-ldl"], check=True)
    return exe


@pytest.mark.parametrize("name", NAMES)
def test_steps_in_the_fmu_issues_c_host_like_the_python_reference(native_fmus, fmu_issue_host, name, tmp_path):
    """Every native FMI 2 FMU in tests/fmus/c_host/fmi2_host.c with only PATH in the environment
    (no interpreter could be found): 40 steps of 25 ms with constant Real inputs, every Real
    output after every step against the pure-Python adapter (1e-12 relative)."""
    import subprocess

    defn = build.load(name)
    md = read_model_description(str(native_fmus[name, 2]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    u = {**{v.name: v.start for v in defn.inputs},
         **{v.name: 1.0 + 0.25 * k for k, v in enumerate(defn.inputs) if v.type == "Real"}}
    outs = [v.name for v in defn.outputs if v.type == "Real"]
    extract(str(native_fmus[name, 2]), str(tmp_path))
    args = [str(fmu_issue_host), str(tmp_path), name, md.guid, "40", "0.025",
            *[f"set:{vr[k]}={u[k]!r}" for k, v in defn.by_name.items() if v.causality == "input" and v.type == "Real"],
            *[f"get:{vr[k]}" for k in outs]]
    p = subprocess.run(args, capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}, timeout=60)
    assert p.returncode == 0, p.stderr
    got = np.array([[float(x) for x in ln.split()] for ln in p.stdout.splitlines()])
    a = defn.adapter()
    a.setup({v.name: v.start for v in defn.parameters})
    ref, t = [], 0.0
    for _ in range(40):
        y = a.do_step(t, 0.025, u)
        t += 0.025
        ref.append([t, *[y[k] for k in outs]])
    ref = np.array(ref)
    assert got.shape == ref.shape
    assert rel_error(ref, got) <= RTOL
