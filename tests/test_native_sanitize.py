"""Native FMUs under AddressSanitizer + UndefinedBehaviorSanitizer (issue 8).

The driver (fmus/native/test/sanitize_driver.c) links one model with one FMI
layer, replays the committed vectors (1e-12 relative against the Python
reference) and runs a fuzzed sequence of NaN/inf/zero/negative steps, state
save/restore/serialise, reset and bad parameters; every status must be the
one the call asks for and the sanitizers must stay silent.
"""

from __future__ import annotations

import shutil
import subprocess

import pytest

from wmr_fmu.native import build
from wmr_fmu.native.sanitize import SAN_FLAGS, build_driver, run_driver

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


def test_sanitizers_are_live_in_this_toolchain(tmp_path):
    """The same flags catch a heap overflow and a leak: a silent run below means something."""
    src = tmp_path / "bad.c"
    src.write_text("#include <stdlib.h>\nint main(int c, char **v) { (void)v; int *p = malloc(4 * sizeof *p);"
                   " p[c + 3] = c; free(p); return 0; }\n")
    exe = tmp_path / "bad"
    subprocess.run(["cc", *SAN_FLAGS, "-o", str(exe), str(src)], check=True)
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode != 0
    assert "runtime error" in r.stderr or "heap-buffer-overflow" in r.stderr
    src.write_text("#include <stdlib.h>\n#include <stdio.h>\nvoid *volatile g;\n"
                   "int main(void) { g = malloc(64); g = 0; printf(\"%p\\n\", g); return 0; }\n")
    subprocess.run(["cc", *SAN_FLAGS, "-o", str(exe), str(src)], check=True)
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode != 0 and "LeakSanitizer" in r.stderr, r.stderr


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", build.native_names())
def test_vectors_and_fuzz_run_clean_under_asan_ubsan(tmp_path, name, fmi):
    exe = build_driver(name, fmi, tmp_path)
    r = run_driver(exe, name, n_fuzz=20000)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ERROR: AddressSanitizer" not in r.stderr and "runtime error" not in r.stderr
    assert " 0 mismatches" in r.stdout and " 0 unexpected statuses" in r.stdout, r.stdout
