"""System.export_fmu / `co-sim export`: one Co-Simulation FMU (FMU Manipulation Toolbox container) of a system.

Checked against co_sim's own run of the same system (1e-9; the full reference system against
co_sim's run(init_exchange="propagate"), the container's initialisation), and run in fmpy,
libcosim (FMI 2) and Reference-FMUs' fmusim (FMUSIM=<path>, default /tmp/fmusim_build/b/fmusim).
"""

from __future__ import annotations

import os
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from co_sim.export import ExportError, ExportWarning, init_difference
from co_sim.system import System
from wmr_fmu.apps import demo
from wmr_fmu.native.build import build_native

FMUSIM = Path(os.environ.get("FMUSIM", "/tmp/fmusim_build/b/fmusim"))
OMEGA_REF = {"pi_L": 8.5, "pi_R": 11.5}  # the circle's wheel speed references [rad/s]


_CHILD = """
import json, sys, numpy as np
from fmpy import simulate_fmu
a = json.loads(sys.argv[1])
r = simulate_fmu(a["path"], stop_time=a["stop"], output_interval=a["step"], output=a["names"],
                 start_values=a["start_values"])
np.save(a["out"], r)
"""


def run_fmpy(path, names, stop, step, start_values=None):
    """fmpy.simulate_fmu of the FMU in a child process (loading several containers of the same native
    FMUs into one process after co_sim loaded them crashed fmpy's process now and then)."""
    import json
    import sys
    out = Path(path).with_suffix(".npy")
    arg = dict(path=str(path), stop=stop, step=step, names=list(names), start_values=start_values or {},
               out=str(out))
    r = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(arg)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return np.load(out)


_ORDER_CHILD = """
import json, shutil, sys, numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
a = json.loads(sys.argv[1])
md = read_model_description(a["path"])
vs = {v.name: v for v in md.modelVariables}
fmi3 = md.fmiVersion.startswith("3")
d = extract(a["path"])
f = (FMU3Slave if fmi3 else FMU2Slave)(guid=md.instantiationToken if fmi3 else md.guid, unzipDirectory=d,
        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
def call(kind, names, values=None):
    t = vs[names[0]].type
    fn = getattr(f, kind + (t if fmi3 else {"Float64": "Real", "Int32": "Integer"}.get(t, t)))
    return fn([vs[n].valueReference for n in names], *([values] if values is not None else []))
def put():
    for n, x in a["values"].items():
        call("set", [n], [x])
f.instantiate()
if a["when"] == "instantiated": put()
if fmi3:
    f.enterInitializationMode(startTime=0.0)
else:
    f.setupExperiment(startTime=0.0)
    if a["when"] == "setup": put()
    f.enterInitializationMode()
if a["when"] == "init": put()
f.exitInitializationMode()
n = int(round(a["stop"] / a["step"]))
rows = []
for k in range(n + 1):
    rows.append([float(call("get", [name])[0]) for name in a["names"]])
    if k < n:
        f.doStep(k * a["step"], a["step"])
f.terminate(); f.freeInstance(); shutil.rmtree(d, ignore_errors=True)
np.save(a["out"], np.rec.fromarrays(np.array(rows).T, names=a["names"]))
"""


def run_order(path, when, values, names, stop, step, ok=True):
    """The FMU stepped by fmpy's FMI 2/3 slave in a child process, values {name: value} set
    "instantiated" (right after instantiation), "setup" (FMI 2: after fmi2SetupExperiment),
    "init" (in initialisation mode) or "never"; names recorded at t = 0 and after every step.
    ok=False: the child's CompletedProcess, for a run expected to fail."""
    import json
    import sys
    out = Path(path).with_name(f"{Path(path).stem}_{when}.npy")
    arg = dict(path=str(path), when=when, values=values, names=list(names), stop=stop, step=step, out=str(out))
    r = subprocess.run([sys.executable, "-c", _ORDER_CHILD, json.dumps(arg)], capture_output=True, text=True,
                       timeout=300)
    if not ok:
        return r
    assert r.returncode == 0, r.stderr[-2000:]
    return np.load(out)


def max_diff(ref, out, names, rows=slice(None)):
    return max(float(np.max(np.abs(np.asarray(ref[n], float)[rows] - np.asarray(out[n], float)[rows])))
               for n in names)


@pytest.fixture(scope="module")
def native():
    paths = build_native(list(demo.FMU_NAMES) + ["Gyro"], (2, 3))
    return {(p.stem, int(p.parent.name[-1])): p for p in paths}


def native_reference(native, fmi, odo_rate=1):
    return demo.reference_system({n: native[n, fmi] for n in demo.FMU_NAMES}, odo_rate=odo_rate)


def closed_loop(native, fmi, leave=()):
    """The reference system without its trajectory: the PIs track constant wheel speeds.
    leave: 'instance.variable' the system does not set (they keep their FMU's start)."""
    full = native_reference(native, fmi)
    s = System("wheels")
    for n, inst in full.instances.items():
        if n != "traj":
            s.add_fmu(n, inst.source, parameters={p: v for p, v in inst.parameters.items() if f"{n}.{p}" not in leave})
    for n, w in OMEGA_REF.items():
        if f"{n}.omega_ref" not in leave:
            s.set_parameters(n, {"omega_ref": w})
    for a, b in full.connections:
        if not a.startswith("traj."):
            s.connect(a, b)
    s.record(*[r for r in full.recorded if not r.startswith("traj.")])
    return s


@pytest.mark.parametrize("fmi", (2, 3))
def test_closed_loop_reproduces_co_sim(native, fmi, tmp_path):
    s = closed_loop(native, fmi)
    ref = s.run(stop=2.0, step=1e-3)
    path = s.export_fmu(tmp_path / "wheels.fmu", fmi=fmi, step=1e-3, stop=2.0)
    assert validate_fmu(str(path)) == []
    out = run_fmpy(path, s.recorded, 2.0, 1e-3)
    assert len(out) == ref.n_rows == 2001
    assert max_diff(ref, out, s.recorded) <= 1e-9
    assert np.ptp(out["robot.x"]) > 0.5 and out["enc_L.count"][-1] > 1000  # it drove


# FMI 3 exposes the system's pinned values read-only: test_fmi3_pinned_variables_are_read_only_and_refused_by_name
@pytest.mark.parametrize("fmi", (2,))
def test_exposed_parameter_and_input_act_like_co_sim(native, fmi, tmp_path):
    s = closed_loop(native, fmi)
    path = s.export_fmu(tmp_path / "wheels.fmu", fmi=fmi, step=1e-3)
    vs = {v.name: v for v in read_model_description(str(path)).modelVariables}
    assert vs["robot.m"].causality == "parameter" and float(vs["robot.m"].start) == demo.ROBOT["m"]
    assert vs["pi_L.omega_ref"].causality == "input" and float(vs["pi_L.omega_ref"].start) == 8.5
    assert vs["robot.x"].causality == "output" and "pi_L.K_p" in vs
    out = run_fmpy(path, s.recorded, 1.0, 1e-3, start_values={"robot.m": 12.0, "pi_L.omega_ref": 3.0})
    s.set_parameters("robot", {"m": 12.0})
    s.set_parameters("pi_L", {"omega_ref": 3.0})
    ref = s.run(stop=1.0, step=1e-3)
    assert max_diff(ref, out, s.recorded) <= 1e-9
    base = run_fmpy(path, ["robot.x"], 1.0, 1e-3)
    assert abs(base["robot.x"][-1] - out["robot.x"][-1]) > 1e-3  # the new values acted


ORDER_SIGNALS = ["robot.x", "robot.y", "robot.phi", "pi_L.u", "motor_R.tau", "odo_exact.x", "enc_L.count"]


@pytest.mark.parametrize("fmi", (2, 3))
def test_free_parameter_and_input_are_kept_in_every_call_order(native, fmi, tmp_path):
    # robot.m and pi_L.omega_ref left at their FMU's start, pi_L.K_p set to its start: no container start value,
    # so the importer's value stays whether it is set before setupExperiment/enterInitializationMode or in it
    s = closed_loop(native, fmi, leave=("robot.m", "pi_L.omega_ref"))
    assert "m" not in s.instances["robot"].parameters and s.instances["pi_L"].parameters["K_p"] == 1.0
    path = s.export_fmu(tmp_path / "free.fmu", fmi=fmi, step=1e-3, parameters=["robot.m", "pi_L.K_p"])
    assert validate_fmu(str(path)) == []
    vs = {v.name: v for v in read_model_description(str(path)).modelVariables}
    assert (vs["robot.m"].causality, float(vs["robot.m"].start)) == ("parameter", 10.0)  # DiffDriveDynamics' own
    assert (vs["pi_L.omega_ref"].causality, float(vs["pi_L.omega_ref"].start)) == ("input", 0.0)
    assert vs["pi_L.K_p"].causality == "parameter"
    plain = s.run(stop=1.0, step=1e-3)
    out = run_order(path, "never", {}, ORDER_SIGNALS, 1.0, 1e-3)
    assert len(out) == plain.n_rows == 1001 and max_diff(plain, out, ORDER_SIGNALS) <= 1e-9
    values = {"robot.m": 12.0, "pi_L.omega_ref": 3.0, "pi_L.K_p": 1.5}
    s.set_parameters("robot", {"m": 12.0})
    s.set_parameters("pi_L", {"omega_ref": 3.0, "K_p": 1.5})
    ref = s.run(stop=1.0, step=1e-3)
    assert abs(ref["robot.x"][-1] - plain["robot.x"][-1]) > 1e-3  # the values act
    for when in ("instantiated", "init") + (("setup",) if fmi == 2 else ()):
        out = run_order(path, when, values, ORDER_SIGNALS, 1.0, 1e-3)
        assert max_diff(ref, out, ORDER_SIGNALS) <= 1e-9, when
    out = run_fmpy(path, ORDER_SIGNALS, 1.0, 1e-3, start_values=values)
    assert max_diff(ref, out, ORDER_SIGNALS) <= 1e-9
    if FMUSIM.is_file():
        csv = tmp_path / "out.csv"
        sv = [a for n, x in values.items() for a in ("--start-value", n, repr(x))]
        r = subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", "1", "--output-interval", "1e-3",
                            *sv, "--output-file", str(csv), str(path)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        data = np.genfromtxt(csv, delimiter=",", names=True, deletechars="", dtype=float)
        assert len(data) == ref.n_rows and max_diff(ref, data, ORDER_SIGNALS) <= 1e-9


def test_fmi3_pinned_variables_are_read_only_and_refused_by_name(native, tmp_path, capsys):
    # the FMI 3 container sets its start values again in fmi3EnterInitializationMode, after what an importer set
    # before: a variable the system sets to another value than its FMU's start is exposed read-only
    s = closed_loop(native, 3)
    path = s.export_fmu(tmp_path / "wheels.fmu", fmi=3, step=1e-3)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    vs = {v.name: v for v in md.modelVariables}
    for ref in ("robot.m", "pi_L.omega_ref", "enc_L.cpr", "odo_euler.integrator"):
        assert (vs[ref].causality, vs[ref].variability, vs[ref].initial, vs[ref].start) == (
            "calculatedParameter", "fixed", "calculated", None), ref
        assert vs[ref] in [u.variable for u in md.initialUnknowns], ref
    assert (vs["robot.b"].causality, float(vs["robot.b"].start)) == ("parameter", 0.3)  # system value = FMU start
    names = ORDER_SIGNALS + ["robot.m", "pi_L.omega_ref"]
    out = run_order(path, "never", {}, names, 1.0, 1e-3)
    ref = s.run(stop=1.0, step=1e-3)
    assert max_diff(ref, out, ORDER_SIGNALS) <= 1e-9
    assert out["robot.m"][0] == demo.ROBOT["m"] == 8.0 and out["pi_L.omega_ref"][0] == 8.5  # readable
    import sys
    r = subprocess.run([sys.executable, "-c", "import sys; from fmpy import simulate_fmu; "
                        "simulate_fmu(sys.argv[1], stop_time=0.01, start_values={'robot.m': 12.0})", str(path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "robot.m" in r.stderr  # fmpy refuses to set it: nothing is lost silently
    # an importer that sets it anyway gets Error (its port also links to an inner output of its type)
    for when in ("instantiated", "init"):
        r = run_order(path, when, {"robot.m": 12.0}, ["robot.x"], 0.01, 1e-3, ok=False)
        assert r.returncode != 0 and "fmi3SetFloat64 failed with status 3" in r.stderr, when
    if FMUSIM.is_file():
        r = subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", "0.01", "--start-value", "robot.m",
                            "12", "--output-file", str(tmp_path / "o.csv"), str(path)], capture_output=True,
                           text=True, timeout=300)
        assert r.returncode != 0 and "failed to set Float64" in r.stdout + r.stderr
    with pytest.raises(ExportError, match=r"exported parameter 'robot.m': the system sets it to 8.0, not its "
                       r"FMU's start 10.0, .*fmi3EnterInitializationMode.*export FMI 2"):
        s.export_fmu(tmp_path / "x.fmu", fmi=3, step=1e-3, parameters=["robot.m"])
    with pytest.raises(ExportError, match=r"exported input 'pi_L.omega_ref': the system sets it to 8.5, not its "
                       r"FMU's start 0.0"):
        s.export_fmu(tmp_path / "x.fmu", fmi=3, step=1e-3, inputs=["pi_L.omega_ref"])
    assert not (tmp_path / "x.fmu").exists()
    from co_sim.ssp import export_ssp
    from wmr_fmu.apps.cosim import main
    ssp = export_ssp(s, tmp_path / "wheels.ssp", step=1e-3, stop=0.5)
    capsys.readouterr()
    assert main(["export", str(ssp), "--fmu", str(tmp_path / "y.fmu"), "--fmi", "3", "--parameter", "robot.m"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'robot.m'" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "y.fmu").exists()


@pytest.mark.parametrize("fmi", (2, 3))
def test_units_and_descriptions_from_the_inner_fmus(native, fmi, tmp_path):
    s = native_reference(native, fmi)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExportWarning)
        path = s.export_fmu(tmp_path / "robot.fmu", fmi=fmi, step=1e-2)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    vs = {v.name: v for v in md.modelVariables}
    for inst, fmu in (("robot", "DiffDriveDynamics"), ("motor_L", "DCMotor"), ("pi_L", "WheelSpeedPI")):
        for v in read_model_description(str(native[fmu, fmi])).modelVariables:
            ref = f"{inst}.{v.name}"
            if ref in vs:
                assert vs[ref].description == v.description, ref
                want = v.unit or getattr(v.declaredType, "unit", None)
                if v.type in ("Real", "Float64"):
                    assert vs[ref].unit == want, ref
    assert vs["robot.x"].unit == "m" and vs["motor_L.tau"].unit == "N.m"
    defs = {u.name: u for u in md.unitDefinitions}
    assert defs["m/s"].baseUnit.m == 1 and defs["m/s"].baseUnit.s == -1


@pytest.mark.parametrize("fmi", (2, 3))
def test_native_reference_system_reproduces_co_sim(native, fmi, tmp_path):
    # co_sim's default initialisation is consistent (docs/cosim.md "Initialisation"), and so is the
    # container's: the PIs' u(0) comes from the trajectory's speeds in both
    s = native_reference(native, fmi)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExportWarning)
        path = s.export_fmu(tmp_path / "robot.fmu", fmi=fmi, step=1e-3)
    out = run_fmpy(path, s.recorded, 2.0, 1e-3)
    ref = s.run(stop=2.0, step=1e-3)
    assert len(out) == ref.n_rows == 2001
    assert max_diff(ref, out, s.recorded) <= 1e-9
    assert out["pi_L.u"][0] == pytest.approx(demo.PI["K_p"] * OMEGA_REF["pi_L"], abs=1e-12)


@pytest.mark.parametrize("fmi", (2, 3))
def test_native_reference_system_reproduces_co_sim_with_propagated_initialisation(native, fmi, tmp_path):
    s = native_reference(native, fmi)
    path = s.export_fmu(tmp_path / "robot.fmu", fmi=fmi, step=1e-3, stop=2.0)
    assert validate_fmu(str(path)) == []
    out = run_fmpy(path, s.recorded, 2.0, 1e-3)
    ref = s.run(stop=2.0, step=1e-3, init_exchange="propagate")
    assert len(out) == ref.n_rows == 2001
    assert max_diff(ref, out, s.recorded) <= 1e-9
    # the propagated t = 0: the PI law u = K_p (omega_ref - omega_meas) + z0 on the trajectory's speeds
    assert out["pi_L.u"][0] == pytest.approx(demo.PI["K_p"] * OMEGA_REF["pi_L"], abs=1e-12)
    old = s.run(stop=2.0, step=1e-3, init_exchange="none")
    assert old["pi_L.u"][0] == 0.0 and max_diff(old, out, ["robot.x"]) > 1e-5  # co_sim's old default differs
    if FMUSIM.is_file():
        csv = tmp_path / "out.csv"
        r = subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", "2", "--output-interval", "1e-3",
                            "--output-file", str(csv), str(path)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        data = np.genfromtxt(csv, delimiter=",", names=True, deletechars="", dtype=float)
        assert len(data) == ref.n_rows
        assert max_diff(ref, data, [n for n in s.recorded if n in data.dtype.names]) <= 1e-9


def test_libcosim_runs_the_exported_reference_system(native, tmp_path):
    pytest.importorskip("libcosimpy")
    from co_sim.reference import run_libcosim
    from co_sim.ssp import export_ssp
    s = native_reference(native, 2)
    ref = s.run(stop=1.0, step=1e-3)
    path = s.export_fmu(tmp_path / "robot.fmu", fmi=2, step=1e-3)
    outer = System("outer")
    outer.add_fmu("sys", path)
    ssp = export_ssp(outer, tmp_path / "outer.ssp", step=1e-3, stop=1.0)
    names = ["robot.x", "robot.y", "robot.phi", "pi_L.u", "motor_R.tau", "enc_L.count", "odo_exact.x"]
    t, out, _ = run_libcosim(ssp, 1.0, 1e-3, [f"sys.{n}" for n in names])
    for n in names:
        got = out[f"sys.{n}"]
        assert len(got) == ref.n_rows - 1
        assert np.max(np.abs(got - np.asarray(ref[n], float)[1:])) <= 1e-9, n


def gyro_chain(native, fmi=2):
    """traj -> gyro -> pi, added against that order: two direct feedthroughs at t = 0 (the gyro's
    omega_meas = omega + bias there, an InitialUnknowns dependency), which one sweep in instance
    order does not pass on."""
    s = System("gyro_chain")
    s.add_fmu("pi", native["WheelSpeedPI", fmi], parameters=demo.PI)
    s.add_fmu("gyro", native["Gyro", fmi], parameters={"bias": 0.25})
    s.add_fmu("traj", native["Trajectory", fmi], parameters=dict(r=demo.ROBOT["r"], L=demo.ROBOT["b"],
                                                                  **demo.PATH))
    s.connect("traj.omega_L_ref", "gyro.omega")
    s.connect("gyro.omega_meas", "pi.omega_ref")
    s.record("pi.u", "gyro.omega_meas", "traj.omega_L_ref")
    return s


def test_init_difference_names_the_first_signal_and_is_none_when_consistent(native):
    s = gyro_chain(native)
    name, default, propagated, t = init_difference(s, 1e-3)
    # default: u = K_p (omega_L_ref + bias); the sweep in instance order gives the PI the gyro's 0 + bias
    assert (name, default, propagated, t) == ("pi.u", 8.5 + 0.25, 0.25, 0.0)
    assert init_difference(native_reference(native, 2), 1e-3) is None
    assert init_difference(closed_loop(native, 2), 1e-3) is None


def test_cli_export_warns_in_one_line_when_the_initialisation_differs(native, tmp_path, capsys):
    from co_sim.ssp import export_ssp
    from wmr_fmu.apps.cosim import main
    ssp = export_ssp(gyro_chain(native), tmp_path / "robot.ssp", step=1e-3, stop=0.1)
    capsys.readouterr()
    assert main(["export", str(ssp), "--fmu", str(tmp_path / "robot.fmu")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("co-sim: warning: system 'gyro_chain'") and "pi.u" in err[0]
    assert (tmp_path / "robot.fmu").is_file()


def test_libcosim_runs_the_exported_fmu(native, tmp_path):
    pytest.importorskip("libcosimpy")
    from co_sim.reference import run_libcosim
    from co_sim.ssp import export_ssp
    s = closed_loop(native, 2)
    ref = s.run(stop=1.0, step=1e-3)
    path = s.export_fmu(tmp_path / "wheels.fmu", fmi=2, step=1e-3)
    outer = System("outer")
    outer.add_fmu("sys", path)
    ssp = export_ssp(outer, tmp_path / "outer.ssp", step=1e-3, stop=1.0)
    names = ["robot.x", "robot.phi", "odo_exact.x", "enc_L.count"]
    t, out, _ = run_libcosim(ssp, 1.0, 1e-3, [f"sys.{n}" for n in names])
    for n in names:
        got = out[f"sys.{n}"]
        assert len(got) == ref.n_rows - 1
        assert np.max(np.abs(got - np.asarray(ref[n], float)[1:])) <= 1e-9, n


@pytest.mark.parametrize("fmi", (2, 3))
def test_fmusim_runs_the_exported_fmu(native, fmi, tmp_path):
    if not FMUSIM.is_file():
        pytest.skip(f"Reference-FMUs' fmusim not built at {FMUSIM} (set FMUSIM)")
    s = closed_loop(native, fmi)
    ref = s.run(stop=1.0, step=1e-3)
    path = s.export_fmu(tmp_path / "wheels.fmu", fmi=fmi, step=1e-3)
    csv = tmp_path / "out.csv"
    r = subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", "1", "--output-interval", "1e-3",
                        "--output-file", str(csv), str(path)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    data = np.genfromtxt(csv, delimiter=",", names=True, deletechars="", dtype=float)
    assert len(data) == ref.n_rows
    for n in ("robot.x", "robot.phi", "odo_exact.x", "enc_L.count"):
        assert np.max(np.abs(data[n] - np.asarray(ref[n], float))) <= 1e-9, n


def test_refusals_name_what_the_engine_cannot_carry(native, tmp_path):
    s = native_reference(native, 2, odo_rate=10)
    with pytest.raises(ExportError, match="instance 'odo_euler' steps every 10 base steps: the container engine "
                       r"\(FMU Manipulation Toolbox 2.0\) has one internal step for all its FMUs"):
        s.export_fmu(tmp_path / "x.fmu", step=1e-3)
    s = native_reference(native, 2)
    with pytest.raises(ExportError, match="algorithm 'gauss-seidel'"):
        s.export_fmu(tmp_path / "x.fmu", step=1e-3, algorithm="gauss-seidel")
    with pytest.raises(ExportError, match="step must be a finite number > 0"):
        s.export_fmu(tmp_path / "x.fmu", step=0.0)
    with pytest.raises(ExportError, match=r"exported input 'pi_L.omega_ref' is connected"):
        s.export_fmu(tmp_path / "x.fmu", step=1e-3, inputs=["pi_L.omega_ref"])
    with pytest.raises(ValueError, match=r"exported output 'robot.xx': instance 'robot' has no variable 'xx' \(closest: x"):
        s.export_fmu(tmp_path / "x.fmu", step=1e-3, outputs=["robot.xx"])
    with pytest.raises(ExportError, match=r"exported output 'robot.m' is a parameter"):
        s.export_fmu(tmp_path / "x.fmu", step=1e-3, outputs=["robot.m"])
    s.connections.remove(("robot.theta_L", "enc_L.theta"))
    s.connect("robot.theta_L", "enc_L.theta", factor=2.0)
    with pytest.raises(ExportError, match="connection into enc_L.theta has a linear transformation"):
        s.export_fmu(tmp_path / "x.fmu", step=1e-3)
    assert not (tmp_path / "x.fmu").exists()


def test_cli_export(native, tmp_path, capsys):
    from co_sim.ssp import export_ssp
    from wmr_fmu.apps.cosim import main
    s = closed_loop(native, 3)
    ssp = export_ssp(s, tmp_path / "wheels.ssp", step=1e-3, stop=0.5)
    fmu = tmp_path / "wheels.fmu"
    # FMI 3: robot.b is at its FMU's start (settable); the inputs the system sets are read-only
    # (robot.m, which the system sets, is refused by name: test_fmi3_pinned_variables_are_read_only_and_refused_by_name)
    assert main(["export", str(ssp), "--fmu", str(fmu), "--fmi", "3", "--output", "robot.x",
                 "--output", "enc_R.count", "--parameter", "robot.b"]) == 0
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0"
    exposed = {v.name: v.causality for v in md.modelVariables
               if v.causality in ("input", "output", "parameter", "calculatedParameter")}
    assert exposed == {"robot.x": "output", "enc_R.count": "output", "robot.b": "parameter",
                       "pi_L.omega_ref": "calculatedParameter", "pi_R.omega_ref": "calculatedParameter"}
    out = run_fmpy(fmu, ["robot.x", "enc_R.count"], 0.5, 1e-3)
    ref = s.run(stop=0.5, step=1e-3)
    assert max_diff(ref, out, ["robot.x", "enc_R.count"]) <= 1e-9
    capsys.readouterr()
    assert main(["export", str(ssp), "--fmu", str(tmp_path / "y.fmu"), "--output", "robot.nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot.nope" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "y.fmu").exists()
