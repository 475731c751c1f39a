"""The C host (fmus/_native/host/wmr_host.c): build it, and step an FMU in it.

``run_host(fmu, n_steps, h, values={name: value}, get=[names])`` extracts the
FMU, runs it in a separate process that has no Python in it (unless the FMU
itself loads Python, as the pythonfmu ones do) and returns
``{"ns_per_step", "seconds", "python_in_process", <output name>: value}``.

Other platforms: ``build_host(dir, platform="win64")`` cross-compiles the host (mingw, static;
``linux-aarch64`` with aarch64-linux-gnu-gcc), ``runner(platform)`` says how to start it here
(wine64, qemu-aarch64-static) and ``run_script(exe, platform, lines)`` runs the host's script
mode (many FMUs in one process start, see wmr_host.c) and returns its stdout lines.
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


def build_host(out_dir: Path, cc: str | None = None, platform: str | None = None) -> Path:
    """Compile the C host for ``platform`` (default the host machine's, with ``cc`` or $CC)."""
    from .platforms import PLATFORMS, host_key

    if platform and platform != host_key():
        plat = PLATFORMS[platform]
        argv = plat.compiler()
        if not argv:
            raise RuntimeError(f"no toolchain for {platform} (install {plat.debian})")
        exe = Path(out_dir) / f"wmr_host-{platform}{'.exe' if plat.ext == '.dll' else ''}"
        libs = ["-static", "-s"] if plat.ext == ".dll" else ["-ldl"]
        cmd = [*argv, "-O2", "-std=c99", "-Wall", "-Wextra", f"-I{INCLUDE}", "-o", str(exe), str(HOST_SRC), *libs]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0 or r.stderr.strip():
            raise RuntimeError(f"building the C host for {platform} failed:\n{' '.join(cmd)}\n{r.stderr}")
        return exe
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


WINE = ("/usr/lib/wine/wine64", "wine64", "wine")
QEMU_AARCH64 = "qemu-aarch64-static"
AARCH64_SYSROOT = "/usr/aarch64-linux-gnu"


def _wine() -> str | None:
    for w in WINE:
        path = shutil.which(w) or (w if os.path.isfile(w) and os.access(w, os.X_OK) else None)
        if path:
            return path
    return None


def runner(platform: str | None):
    """(argv prefix, environment additions) that run a ``platform`` executable here, or
    (None, reason) when this machine cannot."""
    from .platforms import host_key

    if not platform or platform == host_key():
        return [], {}
    if platform == "win64":
        w = _wine()
        if not w:
            return None, "wine64 not installed (Debian package wine64)"
        return [w], {"WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}
    if platform == "linux-aarch64":
        q = shutil.which(QEMU_AARCH64)
        if not q:
            return None, f"{QEMU_AARCH64} not installed (Debian package qemu-user-static)"
        if not os.path.isdir(AARCH64_SYSROOT):
            return None, f"no aarch64 C library in {AARCH64_SYSROOT} (Debian package libc6-arm64-cross)"
        return [q], {"QEMU_LD_PREFIX": AARCH64_SYSROOT}
    return None, f"{platform} binaries cannot run on this machine"


def host_path(path, platform: str | None) -> str:
    """``path`` as the ``platform`` host sees it (wine maps / to drive Z:)."""
    p = str(Path(path).resolve())
    return "Z:" + p if platform == "win64" else p


def run_script(exe, platform: str | None, lines, timeout=600.0, env=None) -> list[str]:
    """Run the C host's script mode on ``lines`` (see wmr_host.c) under ``runner(platform)``;
    its stdout lines. RuntimeError with the host's reason when it fails."""
    prefix, extra = runner(platform)
    if prefix is None:
        raise RuntimeError(extra)
    with tempfile.NamedTemporaryFile("w", suffix=".txt", prefix="wmr_script_", delete=False) as f:
        f.write("\n".join(lines) + "\n")
    # output into files, not pipes: wine's services started by the first run inherit the handles
    # and would hold a pipe open long after the host exits
    try:
        with tempfile.TemporaryFile("w+") as so, tempfile.TemporaryFile("w+") as se:
            r = subprocess.run([*prefix, str(exe), "script", host_path(f.name, platform)], stdout=so, stderr=se,
                               stdin=subprocess.DEVNULL, timeout=timeout, env={**os.environ, **extra, **(env or {})})
            so.seek(0)
            se.seek(0)
            out, err = so.read().splitlines(), se.read()
    finally:
        os.unlink(f.name)
    if r.returncode != 0:
        reason = next((ln[2:] for ln in out if ln.startswith("X ")), err.strip()[-2000:])
        raise RuntimeError(f"C host ({platform or 'native'}) failed with status {r.returncode}: {reason}")
    return out


_TAG = {"Real": "r", "Float64": "r", "Integer": "i", "Int32": "i", "Enumeration": "e", "Boolean": "b"}
_TAG["UInt64"] = "u"  # encoder counters (FMI 3)


def _fmt(tag, value):
    return repr(float(value)) if tag == "r" else str(int(value))


def replay_script(unzipdir, platform, defn, rows):
    """(script lines, [(case, n_rows)]) replaying the vector ``rows`` (wmr_fmu.native.vectors.read)
    through the extracted FMU ``unzipdir`` exactly as wmr_fmu.native.replay does in fmpy: per case
    parameters and first inputs in initialisation mode, then per row inputs, doStep, outputs."""
    from .replay import split_cases

    md = read_model_description(str(unzipdir))
    fmi = int(md.fmiVersion[0])
    token = md.guid if fmi == 2 else md.instantiationToken
    by = {v.name: (_TAG[v.type], v.valueReference) for v in md.modelVariables if v.type in _TAG}
    pnames = [p.name for p in defn.parameters]
    inames = [v.name for v in defn.inputs]
    get = "get " + " ".join(f"{by[v.name][0]}{by[v.name][1]}" for v in defn.outputs)

    def sets(r, names):
        return "set " + " ".join(f"{by[n][0]}{by[n][1]}={_fmt(by[n][0], r[n])}" for n in names)

    lines = [f"load {fmi} {host_path(unzipdir, platform)} {md.coSimulation.modelIdentifier} {token}"]
    cases = []
    for case, rs in split_cases(rows).items():
        lines += ["inst", f"init {rs[0]['time']!r}"]
        if pnames:
            lines.append(sets(rs[0], pnames))
        if inames:
            lines.append(sets(rs[0], inames))
        lines += ["exit", get]
        for prev, r in zip(rs, rs[1:]):
            if inames:
                lines.append(sets(r, inames))
            lines += [f"step {prev['time']!r} {r['h']!r}", get]
        lines.append("free")
        cases.append((case, len(rs)))
    return lines, cases


def parse_replay(out_lines, jobs):
    """Split the host's output by ``jobs`` = [(key, [(case, n_rows)])] into
    {key: {case: (outputs array (n_rows, n_outputs), [non-OK status and log lines])}}."""
    import numpy as np

    it = iter(out_lines)
    result = {}
    for key, cases in jobs:
        per = {}
        for case, n in cases:
            got, notes = [], []
            while len(got) < n:
                line = next(it, None)
                if line is None:
                    raise RuntimeError(f"C host output ends in {key} case {case} after {len(got)} of {n} rows")
                if line.startswith("G"):
                    got.append([float(x) for x in line.split()[1:]])
                else:
                    notes.append(line)
            per[case] = (np.array(got, dtype=float), notes)
        result[key] = per
    return result
