"""An FMI 2 FMU in a C host with no Python in it (tests/fmus/c_host/fmi2_host.c, built with gcc here).

What such a host needs for a pythonfmu FMU, checked one by one: libpython loaded with global
symbols — by the FMU binary (the status shim loads the libpython recorded at build time when
Python's symbols are not global yet), LD_PRELOAD or dlopen RTLD_GLOBAL by the host; without
it pythonfmu's library does not load (undefined symbol _Py_NoneStruct, reported at
fmi2Instantiate); PYTHONHOME when the environment does not lead the
interpreter to its prefix; numpy importable by that interpreter (an FMU built in a virtual
environment records its site-packages for this, docs/fmu_integrity.md). The exit of such a host,
with and without freeing the instance, is tested in test_fmus_integrity.py.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from wmr_fmu import catalog
from wmr_fmu.fmi import shim

HOST_SRC = Path(__file__).parent / "c_host" / "fmi2_host.c"
LIBPYTHON = str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))
PREFIX = sysconfig.get_config_var("prefix")

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the C host")


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Werror", "-o", str(exe), str(HOST_SRC), "-ldl"], check=True)
    return exe


@pytest.fixture(scope="module")
def diffdrive(built_fmus, tmp_path_factory):
    d = tmp_path_factory.mktemp("DiffDrive_fmi2")
    zipfile.ZipFile(built_fmus["DiffDrive", 2]).extractall(d)
    md = read_model_description(str(d / "modelDescription.xml"))
    return d, md.guid, {v.name: v.valueReference for v in md.modelVariables}


def run_host(host, fmu, n, h, sets, gets, env):
    d, guid, vr = fmu
    args = [str(host), str(d), "DiffDrive", guid, str(n), repr(h)]
    args += [f"set:{vr[k]}={v!r}" for k, v in sets.items()] + [f"get:{vr[k]}" for k in gets]
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)


def clean_env(**extra):
    """A host environment without this interpreter's variables (PATH only)."""
    return {"PATH": "/usr/bin:/bin", **extra}


PARAMS = {"r": 1.0, "L": 1.0, "omega_L": 1.0, "omega_R": 2.0}


def python_model(n, h):
    d = catalog.get("DiffDrive")
    sched = [(k * h, h, {"omega_L": 1.0, "omega_R": 2.0}) for k in range(n)]
    rows = np.array(d.run({"r": 1.0, "L": 1.0}, schedule=sched), dtype=float)
    return rows[1:, [0, 3, 4, 5]]


def test_without_python_in_the_host_the_shim_loads_the_libpython_recorded_at_build(host, diffdrive):
    d = diffdrive[0]
    assert (d / "resources" / shim.LIBPYTHON_FILE).read_text() == f"{LIBPYTHON}\n"
    env = clean_env(PYTHONHOME=PREFIX, FMI2_HOST_QUICK_EXIT="1")
    p = run_host(host, diffdrive, 5, 1.0, PARAMS, ["x", "y", "phi"], env)
    assert p.returncode == 0, p.stderr
    rows = np.array([[float(x) for x in line.split()] for line in p.stdout.splitlines()])
    np.testing.assert_allclose(rows, python_model(5, 1.0), rtol=0, atol=1e-12)


def test_without_a_loadable_libpython_pythonfmus_library_does_not_load(host, diffdrive, tmp_path):
    """The FMU binary (the status shim) loads; fmi2Instantiate reports why neither the recorded
    libpython nor pythonfmu's library beside it did, at Fatal, and returns NULL."""
    d = tmp_path / "fmu"
    shutil.copytree(diffdrive[0], d)
    (d / "resources" / shim.LIBPYTHON_FILE).write_text("/nonexistent/libpython3.so\n")
    p = run_host(host, (d, *diffdrive[1:]), 1, 1.0, PARAMS, ["x"], clean_env(PYTHONHOME=PREFIX))
    assert p.returncode == 3
    assert "LOG 4 cannot load the libpython recorded at build time (/nonexistent/libpython3.so: " in p.stderr
    assert "status shim: cannot load " in p.stderr
    assert "libpythonfmu-export.so: undefined symbol: _Py_" in p.stderr
    assert "fmi2Instantiate failed" in p.stderr


@pytest.mark.parametrize("how", ["LD_PRELOAD", "FMI2_HOST_LIBPYTHON"])
def test_c_host_runs_the_fmu_with_libpython_and_pythonhome(host, diffdrive, how):
    env = clean_env(PYTHONHOME=PREFIX, FMI2_HOST_QUICK_EXIT="1", **{how: LIBPYTHON})
    p = run_host(host, diffdrive, 5, 1.0, PARAMS, ["x", "y", "phi"], env)
    assert p.returncode == 0, p.stderr
    rows = np.array([[float(x) for x in line.split()] for line in p.stdout.splitlines()])
    # docs/models.md §3 check values after the first step, then the Python model to 1e-12
    np.testing.assert_allclose(rows[0, 1:], (1.26221, 0.68955, 1.0), atol=5e-6)
    np.testing.assert_allclose(rows, python_model(5, 1.0), rtol=0, atol=1e-12)


def test_c_host_sees_the_bad_parameter_status_and_message(host, diffdrive):
    env = clean_env(PYTHONHOME=PREFIX, FMI2_HOST_QUICK_EXIT="1", LD_PRELOAD=LIBPYTHON)
    p = run_host(host, diffdrive, 1, 1.0, {"L": -2.0}, ["x"], env)
    assert p.returncode == 3
    assert "LOG 3 DiffDrive: L must be > 0, got -2.0" in p.stderr
    assert "fmi2ExitInitializationMode failed with status 3" in p.stderr   # Error, from the status shim
    assert "LOG 4" not in p.stderr and "Fatal py exception" not in p.stderr
