"""``wmr-fmu build`` and ``wmr-fmu list``: the catalog as FMI 2.0 and 3.0 FMUs.

Output: ``<out>/fmi2/<Name>.fmu`` and ``<out>/fmi3/<Name>.fmu`` (default out:
``fmus/dist/python``). An FMU is rebuilt only when the hash of its definition,
the models package, the glue, the status shim's sources and the pythonfmu
version changed (stored beside it as ``.<Name>.sha256``).
"""

from __future__ import annotations

import argparse
import fcntl
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from . import catalog as _catalog

DIST = _catalog.DIST_ROOT / "python"


def _target(out: Path, name: str, fmi: int) -> Path:
    return out / f"fmi{fmi}" / f"{name}.fmu"


def _stamp(fmu: Path) -> Path:
    return fmu.with_name(f".{fmu.stem}.sha256")


def _build_one(job):
    name, fmi, dest, shim = job
    from .fmi.package import build_fmu, source_hash
    defn = _catalog.get(name)
    h = source_hash(defn, fmi)
    build_fmu(defn, fmi, dest, shim=shim)
    _stamp(dest).write_text(h + "\n")
    return dest


def build(names=None, fmi=(2, 3), out=None, jobs=None, force=False, log=None) -> list[Path]:
    """Build (or reuse) the FMUs ``names`` (default: all) for the FMI versions ``fmi``."""
    cat = _catalog.catalog()
    names = list(cat) if names is None else list(names)
    unknown = [n for n in names if n not in cat]
    if unknown:
        raise ValueError(f"unknown FMU name(s) {', '.join(unknown)}; the catalog has {', '.join(cat)}")
    versions = (fmi,) if isinstance(fmi, int) else tuple(fmi)
    for v in versions:
        if v not in (2, 3):
            raise ValueError(f"fmi must be 2 or 3, got {v!r}")
    out = Path(out) if out is not None else DIST
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".build.lock", "w") as lock:  # one build per output folder at a time
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            return _build_locked(cat, names, versions, out, jobs, force, log)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _build_locked(cat, names, versions, out, jobs, force, log):
    from .fmi.package import source_hash
    paths, todo = [], []
    for name in names:
        for v in versions:
            dest = _target(out, name, v)
            paths.append(dest)
            stamp = _stamp(dest)
            fresh = (not force and dest.exists() and stamp.exists()
                     and stamp.read_text().strip() == source_hash(cat[name], v))
            if not fresh:
                todo.append((name, v, dest))
    if todo:
        from .fmi.package import shim_library
        shims = {v: shim_library(v) for v in {job[1] for job in todo}}  # compiled (or warned) once, here
        todo = [(name, v, dest, shims[v]) for name, v, dest in todo]
        n = jobs or min(len(todo), os.cpu_count() or 1, 2)
        if n > 1 and len(todo) > 2:
            with ProcessPoolExecutor(n) as ex:
                built = list(ex.map(_build_one, todo))
        else:
            built = [_build_one(job) for job in todo]
        if log:
            for p in built:
                log(f"built {p}")
    return paths


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu build", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all)")
    p.add_argument("--fmi", type=int, choices=(2, 3), action="append",
                   help="FMI version (repeatable; default: both)")
    p.add_argument("--out", type=Path, default=None, help=f"output folder (default: {DIST})")
    p.add_argument("--force", action="store_true", help="rebuild even when nothing changed")
    p.add_argument("-j", "--jobs", type=int, default=None, help="parallel build processes")
    p.add_argument("--backend", choices=("python", "native"), default="python",
                   help="python: pythonfmu/pythonfmu3 (default); native: C (wmr_fmu.native, fmus/dist/native)")
    a = p.parse_args(argv)
    if a.backend == "native":
        from .native.build import main as native_main
        return native_main([*a.names, *(["--fmi", str(a.fmi[0])] if a.fmi and len(a.fmi) == 1 else []),
                            *(["--out", str(a.out)] if a.out else []), *(["--force"] if a.force else [])])
    try:
        paths = build(a.names or None, tuple(a.fmi or (2, 3)), a.out, a.jobs, a.force, log=print)
    except ValueError as e:
        p.error(str(e))
    print(f"{len(paths)} FMU(s) up to date in {a.out or DIST}")
    return 0


def _fmt(v):
    if v.type == "Enumeration":
        return f"{v.start} ({'|'.join(v.items)})" if v.start is not None else "|".join(v.items)
    return "" if v.start is None else repr(v.start)


def list_main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="wmr-fmu list", description="print the FMU catalog")
    p.add_argument("names", nargs="*", metavar="NAME")
    a = p.parse_args(argv)
    cat = _catalog.catalog()
    for name in a.names or cat:
        if name not in cat:
            p.error(f"unknown FMU {name!r}; the catalog has {', '.join(cat)}")
        d = cat[name]
        print(f"{name}: {d.description}")
        for v in d.variables:
            unit = v.unit or ("-" if v.type != "Enumeration" else v.enum_type)
            default = f" default={_fmt(v)}" if v.causality in ("parameter", "input") else ""
            print(f"  {v.causality:<9} {v.name:<12} {v.type:<11} [{unit}]{default}  {v.description}")
        print()
    sys.stdout.flush()
    return 0
