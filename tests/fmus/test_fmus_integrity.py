"""Integrity of the pythonfmu/pythonfmu3 FMUs as hosts see them (fmpy, and C hosts in
subprocesses): non-finite outputs from extreme but accepted values, the FMI state machine, a
tampered serialised state, the TrackedDynamics sub-step limit, calls after freeInstance, a host
that exits without freeing, and a model whose imports fail in the embedded interpreter.

References: the pure-Python model (``Definition.adapter``, numpy with floating-point errors
ignored) for which output is the first non-finite one and for the values a refusal must leave
untouched; the native FMUs' messages for the wrong-state calls; exit codes of real processes.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.fmi import shim
from wmr_fmu.fmi.host import Instance
from wmr_fmu.native.host import build_host

ERROR = 3
HAS_SHIM = shim.fingerprint(2) != "no shim"
needs_shim = pytest.mark.skipif(not HAS_SHIM, reason="needs the status shim (a C compiler)")
ROOT = Path(__file__).resolve().parents[2]
PREFIX = sysconfig.get_config_var("prefix")


def _first_non_finite(name, params, inputs, step=None):
    """(output, value) of the first output of the definition that the pure-Python model gives
    non-finite at the end of initialisation (``step`` None) or after one step (h, inputs) from
    t=0; None when all are finite."""
    d = catalog.get(name)
    p = {**d.defaults(), **params}
    a = d.adapter()
    u = {**{v.name: p[v.name] for v in d.inputs}, **inputs}
    with np.errstate(all="ignore"):
        a.setup({v.name: p[v.name] for v in d.parameters})
        y = a.outputs(u) if step is None else a.do_step(0.0, step[0], {**u, **step[1]})
    bad = [(v.name, y[v.name]) for v in d.outputs if not math.isfinite(y[v.name])]
    return bad[0] if bad else None


TOO_EXTREME = ": the parameters or inputs are too extreme for the model"
GOOD = {"r": 0.1, "L": 0.4}
PHI = 0.5 * 0.1 * (3.0 - 1.0) / 0.4   # docs/models.md §3: phi after h = 0.5 with GOOD, wL = 1, wR = 3


def _reset_gives_the_model_back(i):
    i.fmu.reset()
    i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 3.0})
    i.step(0.0, 0.5)
    assert i.get("phi")[0] == pytest.approx(PHI, abs=1e-15)


# --- non-finite outputs --------------------------------------------------------------------
@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("params,inputs", [   # DiffDrive (docs/models.md §3): v = r (wL + wR)/2, omega = r (wR - wL)/L
    ({"r": 1e308}, {"omega_L": 2.0, "omega_R": 2.0}),
    ({"L": 5e-324}, {"omega_L": 1.0, "omega_R": 2.0}),
    ({}, {"omega_L": -1e308, "omega_R": 1e308}),
])
def test_non_finite_output_at_initialisation_is_an_error_naming_it(built_fmus, fmi, params, inputs):
    expected = _first_non_finite("DiffDrive", params, inputs)
    assert expected is not None            # the case does overflow in the model itself
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode") as e:
            i.initialize(params, inputs)
        assert e.value.status == ERROR
        name, value = expected
        assert (ERROR, f"DiffDrive: output {name} is not finite ({value!r}) at the end of initialisation"
                       f"{TOO_EXTREME}") in i.messages, i.messages
        _reset_gives_the_model_back(i)
    finally:
        i.close(terminate=False)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("params,u0,h,u", [
    ({"r": 1e308}, {"omega_L": 0.5, "omega_R": 0.5}, 4.0, {}),          # x = v h = 2e308
    ({**GOOD, "integrator": "euler"}, {"omega_L": 0.0, "omega_R": 0.0}, 1.0,
     {"omega_L": -1e308, "omega_R": 1e308}),                            # omega = r inf / L
])
def test_non_finite_output_after_a_step_is_an_error_naming_it(built_fmus, fmi, params, u0, h, u):
    assert _first_non_finite("DiffDrive", params, u0) is None
    expected = _first_non_finite("DiffDrive", params, u0, (h, u))
    assert expected is not None
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize(params, u0)
        i.set(**u)
        with pytest.raises(FMICallException, match="DoStep") as e:
            i.step(0.0, h)
        assert e.value.status == ERROR
        name, value = expected
        assert (ERROR, f"DiffDrive: output {name} is not finite ({value!r}) after the step from t=0.0 by "
                       f"h={h!r}{TOO_EXTREME}") in i.messages, i.messages
        with pytest.raises(FMICallException) as e:   # no NaN/inf reaches the host with status OK
            i.get(name)
        assert e.value.status == ERROR
        with pytest.raises(FMICallException):         # nor another step from that state
            i.step(h, h)
        _reset_gives_the_model_back(i)
    finally:
        i.close(terminate=False)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_non_finite_feedthrough_output_is_an_error_at_get(built_fmus, fmi):
    expected = _first_non_finite("DiffDrive", GOOD, {"omega_L": -1e308, "omega_R": 1e308})
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 1.0})
        i.set(omega_L=-1e308, omega_R=1e308)
        with pytest.raises(FMICallException) as e:
            i.get("omega")
        assert e.value.status == ERROR
        name, value = expected
        assert (ERROR, f"DiffDrive: output {name} is not finite ({value!r}) at t=0.0{TOO_EXTREME}") in i.messages
        assert i.get("x", "y", "phi") == [0.0, 0.0, 0.0]   # the finite outputs still read with OK
        i.set(omega_L=1.0, omega_R=3.0)               # finite inputs: the outputs are back
        assert i.get("omega")[0] == pytest.approx(GOOD["r"] * 2.0 / GOOD["L"], abs=1e-15)
    finally:
        i.close(terminate=False)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_math_domain_error_in_the_model_is_an_error_saying_where(built_fmus, fmi):
    """Inputs of ±1e308 give omega = inf inside the step; the exact integrator's math.sin(inf)
    raises ValueError('math domain error') in the model itself."""
    d = catalog.get("DiffDrive")
    a = d.adapter()
    a.setup({v.name: {**d.defaults(), **GOOD}[v.name] for v in d.parameters})
    with np.errstate(all="ignore"), pytest.raises(ValueError, match="^math domain error$"):
        a.do_step(0.0, 1.0, {"omega_L": -1e308, "omega_R": 1e308})
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize(GOOD, {"omega_L": 0.0, "omega_R": 0.0})
        i.set(omega_L=-1e308, omega_R=1e308)
        with pytest.raises(FMICallException) as e:
            i.step(0.0, 1.0)
        assert e.value.status == ERROR
        assert (ERROR, "DiffDrive: the step from t=0.0 by h=1.0 failed numerically (ValueError: math domain "
                       f"error){TOO_EXTREME}") in i.messages, i.messages
    finally:
        i.close(terminate=False)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_arithmetic_overflow_in_the_model_is_an_error_not_fatal(built_fmus, fmi):
    """DiffDriveDynamics with r = 1e308 overflows in float math (OverflowError in the model)."""
    d = catalog.get("DiffDriveDynamics")
    a = d.adapter()
    a.setup({v.name: {**d.defaults(), "r": 1e308}[v.name] for v in d.parameters})
    with pytest.raises(OverflowError):
        a.do_step(0.0, 0.1, {v.name: v.start for v in d.inputs})
    i = Instance(built_fmus["DiffDriveDynamics", fmi])
    try:
        i.initialize({"r": 1e308})
        with pytest.raises(FMICallException) as e:
            i.step(0.0, 0.1)
        assert e.value.status == ERROR
        assert (ERROR, "DiffDriveDynamics: the step from t=0.0 by h=0.1 failed numerically (OverflowError: "
                       f"(34, 'Numerical result out of range')){TOO_EXTREME}") in i.messages, i.messages
    finally:
        i.close(terminate=False)


# --- the FMI state machine -------------------------------------------------------------------
def _refused(i, call, message, fmi):
    with pytest.raises(FMICallException) as e:
        call()
    assert e.value.status == ERROR
    assert (ERROR, f"DiffDrive: {message}") in i.messages, i.messages


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_exit_initialization_without_enter_is_refused(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        _refused(i, i.fmu.exitInitializationMode,
                 "exitInitializationMode is not allowed before enterInitializationMode", fmi)
        i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 3.0})   # the instance is still usable
        i.step(0.0, 0.5)
        assert i.get("phi")[0] == pytest.approx(PHI, abs=1e-15)
    finally:
        i.close()


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_enter_initialization_twice_is_refused(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.enter_initialization()
        enter = i.fmu.enterInitializationMode
        _refused(i, enter, "enterInitializationMode is not allowed in initialization mode", fmi)
    finally:
        i.close(terminate=False)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_do_step_after_terminate_is_refused(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 3.0})
        i.step(0.0, 0.5)
        i.fmu.terminate()
        _refused(i, lambda: i.step(0.5, 0.5), "doStep is not allowed after terminate", fmi)
        assert i.get("phi")[0] == pytest.approx(PHI, abs=1e-15)     # the last step's result stays
    finally:
        i.close(terminate=False)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("t", [math.nan, math.inf])
def test_do_step_from_a_non_finite_time_is_refused(built_fmus, fmi, t):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 3.0})
        _refused(i, lambda: i.step(t, 0.5), f"currentCommunicationPoint must be finite, got {t!r}", fmi)
        i.step(0.0, 0.5)
        assert i.get("phi")[0] == pytest.approx(PHI, abs=1e-15)
    finally:
        i.close()


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_fixed_parameter_after_initialisation_is_refused_and_unchanged(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 3.0})
        _refused(i, lambda: i.set(r=0.2),
                 "r is a fixed parameter and cannot be set after exitInitializationMode", fmi)
        assert i.get("r") == [GOOD["r"]]              # reads back the value the model uses
        i.step(0.0, 0.5)
        assert i.get("phi")[0] == pytest.approx(PHI, abs=1e-15)   # with r = 0.1
    finally:
        i.close()


# --- serialised state ------------------------------------------------------------------------
def _tampered_state(i, fmi, edit):
    f = i.fmu
    s = f.getFMUstate() if fmi == 2 else f.getFMUState()
    blob = bytes(f.serializeFMUstate(s) if fmi == 2 else f.serializeFMUState(s))
    state = json.loads(blob.decode())
    edit(state)
    text = json.dumps(state).replace("Infinity", "1e400")   # 1e400 as a host would write it
    return f.deSerializeFMUstate(text.encode()) if fmi == 2 else f.deserializeFMUState(text.encode())


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("edit,message", [
    (lambda s: s["adapter"]["q"].__setitem__(0, math.nan), "setFMUState: the state's adapter['q'][0] is not finite"),
    (lambda s: s["adapter"]["q"].__setitem__(2, math.inf), "setFMUState: the state's adapter['q'][2] is not finite"),
    (lambda s: s["raw"].__setitem__("omega_L", math.nan), "setFMUState: the state's raw['omega_L'] is not finite"),
    (lambda s: s["params"].__setitem__("r", -1.0), "r must be > 0, got -1.0"),
    (lambda s: s.pop("raw"), "setFMUState: not a state of this model"),
])
def test_tampered_serialised_state_is_refused_and_the_instance_kept(built_fmus, fmi, edit, message):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 3.0})
        i.step(0.0, 0.5)
        s = _tampered_state(i, fmi, edit)
        set_state = i.fmu.setFMUstate if fmi == 2 else i.fmu.setFMUState
        _refused(i, lambda: set_state(s), message, fmi)
        i.step(0.5, 0.5)                            # the instance still has its own state
        assert i.get("phi")[0] == pytest.approx(2 * PHI, abs=1e-15)
    finally:
        i.close()


# --- TrackedDynamics sub-step limit ---------------------------------------------------------
@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_tracked_step_needing_too_many_substeps_is_refused_at_once(built_fmus, fmi):
    d = catalog.get("TrackedDynamics")
    a = d.adapter()
    a.setup({v.name: v.start for v in d.parameters})
    h_max = a.model.max_substep()
    n = math.ceil(1e9 / h_max)
    assert n > 10 ** 6
    i = Instance(built_fmus["TrackedDynamics", fmi])
    try:
        i.initialize()
        with pytest.raises(FMICallException) as e:
            i.step(0.0, 1e9)
        assert e.value.status == ERROR
        assert (ERROR, f"TrackedDynamics: step size T=1000000000.0 s needs {n:.3g} RK4 sub-steps of at most "
                       f"{h_max:.3g} s (limit 1000000)") in i.messages, i.messages
        i.step(0.0, 0.01)                             # a normal step still works
        assert all(math.isfinite(v) for v in i.get("x", "v_x"))
    finally:
        i.close()


# --- host misuse and process exit (subprocesses) -------------------------------------------
_FMPY_SCRIPT = textwrap.dedent("""
    import sys
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave
    d, how = sys.argv[1], sys.argv[2]
    md = read_model_description(d + "/modelDescription.xml")
    fmi = 2 if md.fmiVersion == "2.0" else 3
    kw = dict(unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="i")
    f = FMU2Slave(guid=md.guid, **kw) if fmi == 2 else FMU3Slave(guid=md.instantiationToken, **kw)
    f.instantiate()
    if fmi == 2:
        f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    get = f.getReal if fmi == 2 else f.getFloat64
    out = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    print(get(out[:1])[0], flush=True)
    if how == "free-twice":
        f.terminate()
        f.freeInstance()
        f.freeInstance()
        try:
            f.doStep(currentCommunicationPoint=0.1, communicationStepSize=0.1)
            print("after free: OK")
        except Exception as e:
            print("after free:", e.status)
    # how == "no-free": leave the instance to the process exit
""")


@pytest.fixture(scope="module")
def extracted(built_fmus, tmp_path_factory):
    def get(name, fmi):
        d = tmp_path_factory.getbasetemp() / f"integrity_{name}_{fmi}"
        if not d.exists():
            zipfile.ZipFile(built_fmus[name, fmi]).extractall(d)
        return d
    return get


def _fmpy(d, how):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([sys.executable, "-c", _FMPY_SCRIPT, str(d), how], capture_output=True, text=True,
                          timeout=120, env=env)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", ["DiffDrive", "Gyro"])
def test_fmpy_process_that_exits_without_freeing_exits_cleanly_10_times(extracted, name, fmi):
    d = extracted(name, fmi)
    for run in range(10):
        p = _fmpy(d, "no-free")
        assert p.returncode == 0, (run, p.returncode, p.stderr[-2000:])
        assert math.isfinite(float(p.stdout.split()[0]))


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_fmpy_free_instance_twice_and_a_call_after_it_do_not_crash(extracted, fmi):
    p = _fmpy(extracted("DiffDrive", fmi), "free-twice")
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.splitlines()[-1] == f"after free: {ERROR}"


@pytest.fixture(scope="module")
def fmi2_host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("integrity_host") / "fmi2_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Werror", "-o", str(exe), str(ROOT / "tests/fmus/c_host/fmi2_host.c"),
                    "-ldl"], check=True)
    return exe


@pytest.fixture(scope="module")
def wmr_host(tmp_path_factory):
    return build_host(tmp_path_factory.mktemp("integrity_wmr_host"))


def _c_env(**extra):
    return {"PATH": "/usr/bin:/bin", "PYTHONHOME": PREFIX, **extra}


@needs_shim
@pytest.mark.parametrize("mode", ["", "FMI2_HOST_NO_FREE"])
def test_c_host_exits_cleanly_10_times_with_and_without_freeing(extracted, fmi2_host, mode):
    """Before the shim emptied pythonfmu's destroyed pyState, this aborted at exit in 10 of 10
    runs here (free(): corrupted unsorted chunks) after printing the results."""
    d = extracted("DiffDrive", 2)
    guid = read_model_description(str(d / "modelDescription.xml")).guid
    env = _c_env(**({mode: "1"} if mode else {}))
    for run in range(10):
        p = subprocess.run([str(fmi2_host), str(d), "DiffDrive", guid, "2", "0.1"], capture_output=True,
                           text=True, env=env, timeout=120)
        assert p.returncode == 0, (run, p.returncode, p.stderr[-2000:])
        assert [float(line) for line in p.stdout.split()] == [0.1, 0.2]


@needs_shim
def test_c_host_free_twice_and_a_step_after_it_give_error(extracted, fmi2_host):
    d = extracted("DiffDrive", 2)
    guid = read_model_description(str(d / "modelDescription.xml")).guid
    p = subprocess.run([str(fmi2_host), str(d), "DiffDrive", guid, "1", "0.1"], capture_output=True, text=True,
                       env=_c_env(FMI2_HOST_FREE_TWICE="1"), timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stderr.splitlines()[-1] == f"after free: {ERROR}"


def _wmr_host(exe, d, fmi, n, env):
    md = read_model_description(str(d / "modelDescription.xml"))
    token = md.guid if fmi == 2 else md.instantiationToken
    x = next(v.valueReference for v in md.modelVariables if v.name == "x")
    return subprocess.run([str(exe), str(fmi), str(d), md.coSimulation.modelIdentifier, token, str(n), "0.1",
                           f"get={x}"], capture_output=True, text=True, env=env, timeout=120)


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_wmr_host_exits_cleanly_10_times(extracted, wmr_host, fmi):
    d = extracted("DiffDrive", fmi)
    for run in range(10):
        p = _wmr_host(wmr_host, d, fmi, 3, _c_env())
        assert p.returncode == 0, (run, p.returncode, p.stderr[-2000:])
        assert p.stdout.startswith("steps=3 ")


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_model_imports_failing_in_the_embedded_interpreter_fail_instantiation(extracted, wmr_host, fmi,
                                                                             tmp_path):
    """numpy made unimportable for the interpreter the FMU starts in a C host: instantiation fails
    with the import error (pythonfmu3 alone segfaulted: PyObject_GetAttr on a NULL class)."""
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "numpy.py").write_text("raise ImportError('numpy is hidden from this interpreter by the test')\n")
    p = _wmr_host(wmr_host, extracted("DiffDrive", fmi), fmi, 1, _c_env(PYTHONPATH=str(hide)))
    assert p.returncode == 1, (p.returncode, p.stderr[-2000:])
    assert "ImportError: numpy is hidden from this interpreter by the test" in p.stderr
    assert f"fmi{fmi}Instantiate" in p.stderr and "failed" in p.stderr


# --- a build in a virtual environment, run by a C host -----------------------------------------
def _base_python_has_numpy():
    base = Path(sys.base_prefix) / "bin" / f"python{sys.version_info[0]}.{sys.version_info[1]}"
    p = subprocess.run([str(base), "-s", "-c", "import numpy"], capture_output=True,
                       env={"PATH": "/usr/bin:/bin"})
    return p.returncode == 0


def test_the_fmu_records_the_site_packages_numpy_comes_from(built_fmus):
    for fmi in (2, 3):
        recorded = zipfile.ZipFile(built_fmus["DiffDrive", fmi]).read(f"resources/{shim.SITE_FILE}").decode()
        assert recorded == f"{Path(np.__file__).resolve().parent.parent}\n"


@needs_shim
@pytest.mark.skipif(sys.prefix == sys.base_prefix or _base_python_has_numpy(),
                    reason="needs a virtual environment whose base Python has no numpy")
@pytest.mark.parametrize("fmi", (2, 3))
def test_c_host_of_a_venv_build_finds_numpy_through_the_recorded_site_packages(extracted, wmr_host, fmi,
                                                                              tmp_path):
    d = extracted("DiffDrive", fmi)
    p = _wmr_host(wmr_host, d, fmi, 3, _c_env())
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.startswith("steps=3 ")
    bare = tmp_path / "fmu"                          # the same FMU without the record: numpy is missing
    subprocess.run(["cp", "-r", str(d), str(bare)], check=True)
    (bare / "resources" / shim.SITE_FILE).unlink()
    p = _wmr_host(wmr_host, bare, fmi, 1, _c_env())
    assert p.returncode == 1, p.stderr[-2000:]
    assert "ModuleNotFoundError: No module named 'numpy'" in p.stderr


@needs_shim
@pytest.mark.parametrize("fmi", (2, 3))
def test_non_finite_input_at_initialisation_is_refused_naming_the_input(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode") as e:
            i.initialize(GOOD, {"omega_L": 1.0, "omega_R": math.nan})
        assert e.value.status == ERROR
        assert (ERROR, "DiffDrive: input omega_R is not finite (nan) at t=0.0") in i.messages, i.messages
    finally:
        i.close(terminate=False)


_LIBCOSIM_SCRIPT = textwrap.dedent("""
    import sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(50_000_000)
    ex.add_local_slave(CosimLocalSlave(fmu_path=sys.argv[1], instance_name="g"))
    print(all(ex.step(1) for _ in range(5)), flush=True)
    # exits without deleting the execution: the FMU is freed (or not) by the process exit
""")


@needs_shim
def test_libcosim_process_with_the_gyro_fmu_exits_cleanly_10_times(built_fmus):
    pytest.importorskip("libcosimpy.CosimExecution")
    for run in range(10):
        p = subprocess.run([sys.executable, "-c", _LIBCOSIM_SCRIPT, str(built_fmus["Gyro", 2])],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, (run, p.returncode, p.stderr[-2000:])
        assert "True" in p.stdout.splitlines()
