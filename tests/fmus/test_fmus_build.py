"""The build API and command: outputs, rebuild only on change, errors, the listing."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest
from fmpy import read_model_description

from wmr_fmu import catalog
from wmr_fmu.build import build


def test_build_writes_both_versions_and_rebuilds_only_what_changed(tmp_path):
    paths = build(["DiffDrive", "Unicycle"], out=tmp_path)  # no log: the serial path builds too
    assert paths == [tmp_path / f"fmi{v}" / f"{n}.fmu" for n in ("DiffDrive", "Unicycle") for v in (2, 3)]
    stamps = {p: p.stat().st_mtime_ns for p in paths}
    assert build(["DiffDrive", "Unicycle"], out=tmp_path) == paths
    assert {p: p.stat().st_mtime_ns for p in paths} == stamps
    # a changed stamp (as after an edit of the definition or the models) rebuilds that one only
    (tmp_path / "fmi3" / ".Unicycle.sha256").write_text("stale\n")
    build(["DiffDrive", "Unicycle"], out=tmp_path)
    changed = [p for p in paths if p.stat().st_mtime_ns != stamps[p]]
    assert changed == [tmp_path / "fmi3" / "Unicycle.fmu"]
    md = read_model_description(str(changed[0]))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "Unicycle"


def test_fmu_carries_the_definition_and_the_models_in_its_resources(tmp_path):
    (p,) = build(["DiffDrive"], fmi=2, out=tmp_path)
    names = set(zipfile.ZipFile(p).namelist())
    assert {"resources/fmus/DiffDrive/definition.py", "resources/wmr_fmu/models/diffdrive.py",
            "resources/wmr_fmu/models/integrate.py", "resources/wmr_fmu/fmi/definition.py",
            "binaries/linux64/DiffDrive.so", "modelDescription.xml"} <= names
    assert zipfile.ZipFile(p).read("resources/fmus/DiffDrive/definition.py") == \
        open(catalog.get("DiffDrive").path, "rb").read()


def test_model_description_units_enumeration_and_structure(built_fmus):
    for fmi in (2, 3):
        md = read_model_description(str(built_fmus["DiffDrive", fmi]))
        units = {u.name: u.baseUnit for u in md.unitDefinitions}
        assert (units["rad/s"].rad, units["rad/s"].s, units["m/s"].m, units["m/s"].s) == (1, -1, 1, -1)
        v = {x.name: x for x in md.modelVariables}
        assert all(x.description for x in md.modelVariables)
        assert all(x.unit for x in md.modelVariables if x.type in ("Real", "Float64"))
        assert v["integrator"].type == "Enumeration"
        assert [i.name for i in v["integrator"].declaredType.items] == ["euler", "rk2", "exact"]
        assert v["integrator"].start == "3"
        deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
        assert deps["x"] == [] and deps["v"] == ["omega_L", "omega_R"]
        init = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.initialUnknowns}
        assert init["x"] == ["x0"] and init["omega"] == ["L", "omega_L", "omega_R", "r"]
        assert md.defaultExperiment.stopTime == "10.0"
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_unknown_names_and_versions_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown FMU name.*NoSuchRobot; the catalog has .*DiffDrive"):
        build(["NoSuchRobot"], out=tmp_path)
    with pytest.raises(ValueError, match="fmi must be 2 or 3, got 4"):
        build(["DiffDrive"], fmi=4, out=tmp_path)


def test_cli_build_and_list(tmp_path):
    exe = shutil.which("wmr-fmu")
    cmd = [exe] if exe else [sys.executable, "-m", "wmr_fmu.apps.wmr"]
    p = subprocess.run(cmd + ["build", "Tracked", "--fmi", "2", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "fmi2" / "Tracked.fmu").exists() and not (tmp_path / "fmi3").exists()
    p = subprocess.run(cmd + ["list", "Tracked"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0
    assert "parameter chi          Real        [1] default=1.0" in p.stdout
    assert "output    v_y          Real        [m/s]  lateral speed (left), body frame" in p.stdout
    p = subprocess.run(cmd + ["build", "Nope", "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "unknown FMU name(s) Nope" in p.stderr


_POLLUTED_BUILD = r"""
import sys, zipfile
from fmpy import simulate_fmu
from wmr_fmu.build import build
out = sys.argv[1]
for p in sys.argv[2:]:  # a Python host loads the FMUs: their pythonfmu copies and slave modules land here
    simulate_fmu(p, stop_time=0.05)
assert "resources" in sys.modules["pythonfmu"].__file__, sys.modules["pythonfmu"].__file__
for p in build(["DiffDrive"], out=out, force=True):
    print(p.name, sorted(n for n in zipfile.ZipFile(p).namelist() if n.startswith("binaries/")))
sys.stdout.flush()
import os; os._exit(0)  # pythonfmu's exit-time destructor may corrupt the heap (README, FMUs)
"""


def test_build_after_loading_fmus_in_the_same_process_still_packs_the_binaries(tmp_path):
    first = [str(p) for p in build(["DiffDrive"], out=tmp_path / "a")]
    r = subprocess.run([sys.executable, "-c", _POLLUTED_BUILD, str(tmp_path / "b"), *first],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 2
    assert "'binaries/linux64/DiffDrive.so'" in lines[0]
    assert "'binaries/x86_64-linux/DiffDrive.so'" in lines[1]


_RUN_ONE_STEP = r'''
import os
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
path, where = sys.argv[1], sys.argv[2]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
ident = md.coSimulation.modelIdentifier
if md.fmiVersion.startswith("2"):
    f = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier=ident, instanceName="pyc")
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
    setr, getr = f.setReal, f.getReal
else:
    f = FMU3Slave(guid=md.instantiationToken, unzipDirectory=where, modelIdentifier=ident, instanceName="pyc")
    f.instantiate(); f.enterInitializationMode(startTime=0.0)
    setr, getr = f.setFloat64, f.getFloat64
setr([vr["omega_L"], vr["omega_R"]], [8.0, 12.0])
f.exitInitializationMode()
f.doStep(0.0, 0.5)
print(repr(getr([vr["x"], vr["y"], vr["phi"]])), flush=True)
f.terminate(); f.freeInstance()
os._exit(0)  # README: pythonfmu's library can corrupt the heap at interpreter exit
'''


def test_fmu_resources_carry_unchecked_hash_bytecode_that_the_fmu_imports(tmp_path):
    import importlib.util
    import math
    import struct
    paths = build(["DiffDrive"], out=tmp_path / "a")
    tag = sys.implementation.cache_tag
    for p in paths:
        z = zipfile.ZipFile(p)
        sources = [n for n in z.namelist() if n.startswith("resources/") and n.endswith(".py")]
        assert len(sources) > 30 and "resources/wmr_fmu/models/odometry.py" in sources
        for n in sources:
            folder, _, file = n.rpartition("/")
            pyc = z.read(f"{folder}/__pycache__/{file[:-3]}.{tag}.pyc")
            magic, flags = pyc[:4], struct.unpack("<I", pyc[4:8])[0]
            assert magic == importlib.util.MAGIC_NUMBER
            assert flags == 0b01  # PEP 552: hash-based, source not checked
            assert pyc[8:16] == importlib.util.source_hash(z.read(n))
        # the imports use the bytecode: with every source replaced by an error the FMU still runs
        # (all but the slave script, whose text pythonfmu's loader reads to find the class)
        where = tmp_path / f"x_{p.parent.name}"
        z.extractall(where)
        slave = "resources/" + z.read("resources/slavemodule.txt").decode().strip() + ".py"
        for n in sources:
            if n != slave:
                (where / n).write_text("raise ImportError('the source was compiled, not its bytecode')\n")
        out = subprocess.run([sys.executable, "-c", _RUN_ONE_STEP, str(p), str(where)],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr[-2000:]
        x, y, phi = eval(out.stdout.strip().splitlines()[-1])
        # docs/models.md §2 closed form: v = r (wL + wR)/2, omega = r (wR - wL)/L, exact arc over 0.5 s
        r, L = 0.05, 0.3
        v, w = r * 10.0, r * 4.0 / L
        assert (x, y, phi) == pytest.approx((v / w * math.sin(w * 0.5), v / w * (1 - math.cos(w * 0.5)),
                                             w * 0.5), rel=1e-12, abs=1e-12)


def test_fmu_bytecode_is_the_same_from_another_build_folder_and_process(tmp_path):
    (a,) = build(["DiffDrive"], fmi=(2,), out=tmp_path / "a")
    subprocess.run([sys.executable, "-m", "wmr_fmu.apps.wmr", "build", "DiffDrive", "--fmi", "2",
                    "--out", str(tmp_path / "b")], check=True, capture_output=True)
    b = tmp_path / "b" / "fmi2" / "DiffDrive.fmu"
    za, zb = zipfile.ZipFile(a), zipfile.ZipFile(b)
    pycs = [n for n in za.namelist() if n.endswith(".pyc")]
    assert len(pycs) > 30 and sorted(pycs) == sorted(n for n in zb.namelist() if n.endswith(".pyc"))
    assert [za.read(n) for n in pycs] == [zb.read(n) for n in pycs]
