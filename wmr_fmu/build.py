"""The catalog as FMI 2.0 and 3.0 pythonfmu FMUs (``wmr-fmu build``: wmr_fmu.apps.build).

Output: ``<out>/fmi2/<Name>.fmu`` and ``<out>/fmi3/<Name>.fmu`` (default out:
``fmus/dist/python``). An FMU is rebuilt only when the hash of its definition,
the models package, the glue, the status shim's sources and the pythonfmu
version changed (stored beside it as ``.<Name>.sha256``).
"""

from __future__ import annotations

import fcntl
import os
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
    for n in unknown:
        if n in _catalog.lsbus_names():
            _catalog.get(n).refuse_lsbus("the Python backend (pythonfmu)")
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
