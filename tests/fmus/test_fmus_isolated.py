"""Every FMU runs from an empty folder in an interpreter that has only numpy and fmpy (the
host) — no wmr-fmu, no pythonfmu — and gives the reference result.

The interpreter is a ``python -m venv`` without system site-packages; instead of a pip
download, numpy and fmpy with the packages fmpy imports are linked in from this
interpreter's site-packages, so nothing else is visible (checked inside the venv).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from wmr_fmu import catalog
from wmr_fmu.fmi.reference import read_reference

PACKAGES = ("numpy", "numpy.libs", "fmpy", "lxml", "attr", "attrs", "msgpack")

DRIVER = r'''
import json, sys
for banned in ("wmr_fmu", "pythonfmu", "pythonfmu3"):
    try:
        __import__(banned)
    except ImportError:
        pass
    else:
        raise SystemExit(f"{banned} is importable in the isolated interpreter")
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

jobs = json.load(open(sys.argv[1]))
out = {}
for job in jobs:
    md = read_model_description(job["path"])
    d = extract(job["path"])
    vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    ident = md.coSimulation.modelIdentifier
    if job["fmi"] == 2:
        f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=ident, instanceName="iso")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        setr, seti = f.setReal, f.setInteger
        getr, geti = f.getReal, f.getInteger
        step = lambda t, h: f.doStep(t, h)
    else:
        f = FMU3Slave(guid=md.instantiationToken, unzipDirectory=d, modelIdentifier=ident, instanceName="iso")
        f.instantiate()
        f.enterInitializationMode(startTime=0.0)
        setr, seti = f.setFloat64, f.setInt32
        getr, geti = f.getFloat64, f.getInt32
        step = lambda t, h: f.doStep(t, h)
    def setu(u):
        for k, v in u.items():
            if vr[k][1] == "UInt64":  # an encoder counter: a signed reading as its two's complement
                f.setUInt64([vr[k][0]], [int(v) % 2 ** 64])
                continue
            (setr if vr[k][1] in ("Real", "Float64") else seti)([vr[k][0]], [v])
    def outs():
        return [f.getUInt64([vr[n][0]])[0] if vr[n][1] == "UInt64" else
                (getr if vr[n][1] in ("Real", "Float64") else geti)([vr[n][0]])[0] for n in job["outputs"]]
    setu(job["schedule"][0][2])
    f.exitInitializationMode()
    rows = [outs()]
    for t, h, u in job["schedule"]:
        setu(u)
        step(t, h)
        rows.append(outs())
    f.terminate()
    f.freeInstance()  # also unloads the binary, as a host should (see the README on pythonfmu at exit)
    out[f'{job["name"]}/{job["fmi"]}'] = rows
json.dump(out, sys.stdout)
'''


@pytest.fixture(scope="module")
def isolated_python(tmp_path_factory):
    env_dir = tmp_path_factory.mktemp("venv") / "numpy_fmpy_only"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    exe = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(exe), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    here = Path(sysconfig.get_paths()["purelib"])
    for p in PACKAGES:
        if (here / p).exists():
            (site / p).symlink_to(here / p)
    return exe


def test_every_fmu_runs_with_only_numpy_and_fmpy_from_an_empty_folder(built_fmus, isolated_python, tmp_path):
    jobs = []
    for (name, fmi), path in sorted(built_fmus.items()):
        d = catalog.get(name)
        jobs.append({"name": name, "fmi": fmi, "path": str(path), "outputs": [v.name for v in d.outputs],
                     "schedule": d.schedule()})
    (tmp_path / "jobs.json").write_text(json.dumps(jobs))
    (tmp_path / "driver.py").write_text(DRIVER)
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(empty)}
    p = subprocess.run([str(isolated_python), "-I", str(tmp_path / "driver.py"), str(tmp_path / "jobs.json")],
                       cwd=empty, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(p.stdout)
    assert list(empty.iterdir()) == []
    for job in jobs:
        d = catalog.get(job["name"])
        _, ref = read_reference(d, job["fmi"])
        ref_out = np.array(ref, dtype=float)[:, 1 + len(d.inputs):]
        np.testing.assert_allclose(np.array(got[f'{job["name"]}/{job["fmi"]}'], dtype=float), ref_out,
                                   rtol=0, atol=1e-12, err_msg=f'{job["name"]} FMI {job["fmi"]}')
