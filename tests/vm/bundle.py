"""One tar of everything the guest's Python needs, so the VM reads one file over 9p.

Under emulation every file the guest opens on the host's root (a 9p export) costs
round trips; Python's start and imports open hundreds. The host lists the files
the guest script imports (a ``python -S`` subprocess with the guest's imports),
adds libpython, the compiled bytecode beside each source, numpy's bundled
libraries and can_bridge's data files, and writes them, at their absolute paths
below the archive root, into one tar. The guest unpacks it into a tmpfs and runs
Python from there.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tarfile
from importlib.util import cache_from_source
from pathlib import Path

IMPORTS = ("can", "can.interfaces.socketcan", "can.interfaces.virtual", "can.io.canutils", "numpy", "cantools", "crccheck.crc",
           "can_bridge.runner", "can_bridge.replay", "can_bridge.codec", "can_bridge.mapping",
           "encodings.idna", "encodings.cp1252", "encodings.latin_1", "encodings.ascii", "encodings.utf_8",
           "json", "traceback", "tomllib", "csv")


def python_path(repo: Path) -> list[str]:
    paths = sysconfig.get_paths()
    return list(dict.fromkeys([str(repo), paths["purelib"], paths["platlib"]]))


def imported_files(repo: Path) -> list[str]:
    code = ("import json, os, sys\n" + "".join(f"import {m}\n" for m in IMPORTS)
            + "print(json.dumps(sorted({os.path.realpath(m.__file__) for m in list(sys.modules.values())"
              " if getattr(m, '__file__', None)})))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(python_path(repo))}
    out = subprocess.run([sys.executable, "-S", "-B", "-c", code], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


def make(tar_path: Path, repo: Path) -> dict:
    """Write the bundle; returns the absolute paths the guest uses (below the unpack root)."""
    files = set(imported_files(repo))
    for f in list(files):
        if f.endswith(".py"):
            pyc = cache_from_source(f)
            if os.path.exists(pyc):
                files.add(pyc)
    prefix = Path(sys.base_prefix)
    libdir = Path(sysconfig.get_config_var("LIBDIR") or prefix / "lib")
    lib = libdir / (sysconfig.get_config_var("INSTSONAME") or "")
    if lib.is_file():
        files.add(str(lib.resolve()))
    stdlib = Path(sysconfig.get_paths()["stdlib"])
    files.add(str(stdlib / "os.py"))  # the landmark that tells Python its home
    site = Path(sysconfig.get_paths()["platlib"])
    for extra in [*site.glob("numpy.libs/*"), *(repo / "can_bridge").rglob("*"), repo / "tests/vm/guest_socketcan.py"]:
        if extra.is_file() and "__pycache__" not in extra.parts:
            files.add(str(extra.resolve()))
    exe = Path(sys.executable).resolve()
    files.add(str(exe))
    with tarfile.open(tar_path, "w") as tar:
        for f in sorted(files):
            tar.add(f, arcname=f.lstrip("/"), recursive=False)
    return {"python": str(exe), "home": str(prefix), "libdir": str(libdir),
            "pythonpath": os.pathsep.join(python_path(repo)), "files": len(files),
            "bytes": tar_path.stat().st_size}
