"""AddressSanitizer + UndefinedBehaviorSanitizer build of a native FMU with its test driver.

``build_driver(name, fmi, workdir)`` stages the FMU sources and links them
statically with ``fmus/_native/test/sanitize_driver.c`` under
``-fsanitize=address,undefined -fno-sanitize-recover=all``; ``run_driver``
runs it on the model's vectors.csv plus a fuzzed sequence and returns the
CompletedProcess (exit 0 and an empty sanitizer report mean clean).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from .build import COMMON, c_sources, model_dir, stage

DRIVER = COMMON / "test" / "sanitize_driver.c"

SAN_FLAGS = ("-g", "-O0", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
             "-fno-sanitize-recover=all", "-fsanitize=float-cast-overflow")


def build_driver(name, fmi: int, workdir: Path, cc: str | None = None) -> Path:
    from .build import load

    root = stage(name, fmi, Path(workdir) / f"{name}_fmi{fmi}", load(name))
    src = root / "sources"
    exe = root / f"driver_{name}_fmi{fmi}"
    cc = cc or os.environ.get("CC", "cc")
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", *SAN_FLAGS, f"-DWMR_FMI={fmi}", f"-I{src}", "-o", str(exe),
           str(DRIVER), *[str(src / f) for f in c_sources(name, fmi)], "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip():
        raise RuntimeError(f"sanitizer build of {name} (FMI {fmi}) failed:\n{' '.join(cmd)}\n{r.stderr}")
    return exe


def run_driver(exe: Path, name: str, n_fuzz: int = 5000, timeout: float = 120.0):
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:halt_on_error=1",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    return subprocess.run([str(exe), str(model_dir(name) / "vectors.csv"), str(n_fuzz)],
                          capture_output=True, text=True, timeout=timeout, env=env)


LSBUS_DRIVER = COMMON / "test" / "lsbus_sanitize_driver.c"


def build_lsbus_driver(name, workdir: Path, cc: str | None = None) -> Path:
    """The sanitizer build of an FMI-LS-BUS FMU (FMI 3) with ``fmus/_native/test/lsbus_sanitize_driver.c``:
    random valid, invalid and broken bus operations in Event Mode (run: ``exe n_events seed``)."""
    from .build import load

    root = stage(name, 3, Path(workdir) / f"{name}_lsbus", load(name))
    src = root / "sources"
    exe = root / f"lsbus_driver_{name}"
    cc = cc or os.environ.get("CC", "cc")
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", *SAN_FLAGS, f"-I{src}", "-o", str(exe), str(LSBUS_DRIVER),
           *[str(src / f) for f in c_sources(name, 3)], "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip():
        raise RuntimeError(f"sanitizer build of {name} (LS-BUS) failed:\n{' '.join(cmd)}\n{r.stderr}")
    return exe
