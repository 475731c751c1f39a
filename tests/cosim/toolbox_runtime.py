"""FMU Manipulation Toolbox 2.0 with third_party/fmu_manipulation_toolbox/ls-bus-clocks.patch, for the tests.

- ``runtime(cache_root)``: the container runtime (``container.so``, linux64) built with gcc from the toolbox 2.0
  sdist's ``container/*.c`` and ``fmu_manipulation_toolbox/resources/fmi`` headers with the patch's C hunks;
  cached under ``cache_root/fmt_runtime/<sha256 of sdist + patch + flags>/``. The sdist is taken from
  ``cache_root`` (or fetched once with ``pip download``) and checked against its sha256.
- ``patched_builder()``: the installed ``fmu_manipulation_toolbox.container.builder`` module, copied and patched
  with the patch's builder hunk, loaded as ``fmu_manipulation_toolbox.container._builder_ls_bus_clocks``
  (site-packages is not touched).
- ``substitute_runtime(fmu, so)``: the container FMU with ``so`` as its ``binaries/x86_64-linux`` library.
"""

from __future__ import annotations

import hashlib
import importlib.util
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PATCH = ROOT / "third_party" / "fmu_manipulation_toolbox" / "ls-bus-clocks.patch"
SDIST = "fmu_manipulation_toolbox-2.0.tar.gz"
SDIST_SHA256 = "1dc34810f6d6c4eb126baf30e4a815308a1333fa1765884f6a2f3b1f354e21ef"
SOURCES = ("config.c", "container.c", "convert.c", "datalog.c", "fmi2.c", "fmi3.c", "fmu.c", "hash.c",
           "library.c", "logger.c", "profile.c", "solver.c", "thread.c")
CFLAGS = ("-std=gnu2x", "-O2", "-fPIC", "-shared")
VERSION_TAG = "V2.0+ls-bus-clocks"
BUILDER = "fmu_manipulation_toolbox/container/builder.py"


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def sdist(cache_root: Path) -> Path:
    """The toolbox 2.0 sdist in cache_root (pip download if absent), checked by sha256."""
    path = cache_root / SDIST
    if not path.is_file():
        cache_root.mkdir(parents=True, exist_ok=True)
        r = subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
                            "fmu-manipulation-toolbox==2.0", "-d", str(cache_root)],
                           capture_output=True, text=True)
        if r.returncode or not path.is_file():
            raise RuntimeError(f"pip download fmu-manipulation-toolbox==2.0 failed:\n{r.stdout}\n{r.stderr}")
    if _sha(path) != SDIST_SHA256:
        raise RuntimeError(f"{path}: sha256 {_sha(path)}, expected {SDIST_SHA256} (the patch's base)")
    return path


def _apply(patch_dir: Path, include: str) -> None:
    r = subprocess.run(["git", "apply", "-p1", f"--include={include}", "--verbose", str(PATCH)],
                       cwd=patch_dir, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"{PATCH} does not apply to {include} in {patch_dir}:\n{r.stderr}")


def runtime(cache_root: Path, cc: str = "gcc") -> Path:
    """The patched container.so for linux64 (RuntimeError with the compiler output on failure)."""
    key = hashlib.sha256("\n".join([SDIST_SHA256, _sha(PATCH), cc, *CFLAGS, VERSION_TAG]).encode()).hexdigest()[:16]
    out = cache_root / "fmt_runtime" / key / "container.so"
    if out.is_file():
        return out
    src = sdist(cache_root)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        prefix = "fmu_manipulation_toolbox-2.0/"
        with tarfile.open(src) as tar:
            members = [m for m in tar.getmembers() if m.isfile() and (
                m.name.startswith(prefix + "container/") or
                m.name.startswith(prefix + "fmu_manipulation_toolbox/resources/fmi/"))]
            for m in members:
                m.name = m.name[len(prefix):]
            tar.extractall(work, members=members, filter="data")
        _apply(work, "container/*")
        (work / "version.h").write_text(f'#ifndef VERSION_H\n#define VERSION_H\n#define VERSION_TAG "{VERSION_TAG}"\n'
                                        "#endif\n")
        so = work / "container.so"
        r = subprocess.run([cc, *CFLAGS, "-I", str(work / "fmu_manipulation_toolbox/resources/fmi"), "-I", str(work),
                            "-o", str(so), *[str(work / "container" / s) for s in SOURCES], "-lpthread", "-ldl", "-lm"],
                           capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"building the patched container runtime failed:\n{r.stdout}\n{r.stderr}")
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(so, out.with_suffix(".tmp"))
        out.with_suffix(".tmp").replace(out)
    return out


def patched_builder():
    """The installed builder module with the patch's builder hunk (must be toolbox 2.0's builder.py)."""
    import fmu_manipulation_toolbox.container.builder as stock
    name = "fmu_manipulation_toolbox.container._builder_ls_bus_clocks"
    if name in sys.modules:
        return sys.modules[name]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / BUILDER).parent.mkdir(parents=True)
        shutil.copyfile(stock.__file__, work / BUILDER)
        _apply(work, BUILDER)
        spec = importlib.util.spec_from_file_location(name, work / BUILDER)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        try:
            spec.loader.exec_module(mod)
            mod.__file__ = stock.__file__  # the builder finds the toolbox resources from its own path
        except BaseException:
            del sys.modules[name]
            raise
    return mod


def substitute_runtime(fmu: Path, so: Path) -> Path:
    """Replace the container FMU's binaries/x86_64-linux/*.so by ``so`` (in place); returns ``fmu``."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        libs = [i.filename for i in zin.infolist() if i.filename.startswith("binaries/x86_64-linux/")
                and i.filename.endswith(".so")]
        if len(libs) != 1:
            raise RuntimeError(f"{fmu}: expected one binaries/x86_64-linux/*.so, found {libs}")
        for i in zin.infolist():
            zout.writestr(i, so.read_bytes() if i.filename == libs[0] else zin.read(i.filename))
    tmp.replace(fmu)
    return fmu


if __name__ == "__main__":
    print(runtime(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "tmp" / "cache"))
