"""The C host (fmus/_native/host/wmr_host.c): build it, and step an FMU in it.

``run_host(fmu, n_steps, h, values={name: value}, get=[names])`` extracts the
FMU, runs it in a separate process that has no Python in it (unless the FMU
itself loads Python, as the pythonfmu ones do) and returns
``{"ns_per_step", "seconds", "python_in_process", <output name>: value}``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from fmpy import extract, read_model_description

from .build import COMMON, INCLUDE

HOST_SRC = COMMON / "host" / "wmr_host.c"


def build_host(out_dir: Path, cc: str | None = None) -> Path:
    exe = Path(out_dir) / "wmr_host"
    cc = cc or os.environ.get("CC", "cc")
    cmd = [cc, "-O2", "-std=c99", "-Wall", "-Wextra", f"-I{INCLUDE}", "-o", str(exe), str(HOST_SRC), "-ldl"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip():
        raise RuntimeError(f"building the C host failed:\n{' '.join(cmd)}\n{r.stderr}")
    return exe


def libpython() -> str:
    """The shared libpython of this interpreter (what a pythonfmu FMU needs in a C host)."""
    import sysconfig

    return str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))


def run_host(exe, fmu, n_steps: int, h: float, values=None, get=(), timeout=600.0, preload=None, strict=True):
    """Run ``fmu`` in the C host; ``preload`` a library to load first (``libpython()`` for pythonfmu FMUs).

    ``strict=False`` accepts a complete result line followed by a crash at process
    exit (seen with pythonfmu3 FMUs tearing down the embedded interpreter); the
    exit status is returned as ``exit_status``.
    """
    md = read_model_description(str(fmu))
    fmi = int(md.fmiVersion[0])
    token = md.guid if fmi == 2 else md.instantiationToken
    by = {v.name: v for v in md.modelVariables}
    args = []
    for name, value in (values or {}).items():
        v = by[name]
        tag = {"Real": "r", "Float64": "r", "Integer": "i", "Int32": "i", "Enumeration": "e"}[v.type]
        args.append(f"{tag}{v.valueReference}={value!r}" if tag == "r" else f"{tag}{v.valueReference}={int(value)}")
    if get:
        args.append("get=" + ",".join(str(by[n].valueReference) for n in get))
    d = tempfile.mkdtemp(prefix="wmr_host_")
    try:
        unzip = extract(str(fmu), d)
        env = {k: v for k, v in os.environ.items() if k != "WMR_HOST_PRELOAD"}
        if preload:
            env["WMR_HOST_PRELOAD"] = str(preload)
        r = subprocess.run([str(exe), str(fmi), str(unzip), md.coSimulation.modelIdentifier, token,
                            str(int(n_steps)), repr(float(h)), *args],
                           capture_output=True, text=True, timeout=timeout, env=env)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    complete = r.stdout.startswith("steps=") and r.stdout.endswith("\n")
    if r.returncode != 0 and (strict or not complete):
        raise RuntimeError(f"C host failed on {fmu}: {r.stderr.strip()}")
    out = {"exit_status": float(r.returncode)}
    vr_name = {f"v{by[n].valueReference}": n for n in get}
    for kv in r.stdout.split():
        k, v = kv.split("=")
        out[vr_name.get(k, k)] = float(v)
    return out
