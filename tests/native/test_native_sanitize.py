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


NAMES = build.native_names()
# The FMI 3 layer is the same code for every model (only the table sizes differ): it runs
# under the sanitizers with one model of each family, the FMI 2 layer with every model.
FMI3_FAMILIES = ("DiffDrive", "BicycleSteerRate", "TricycleTrailer", "DiffDriveDynamics", "MecanumDynamics",
                 "TrackedDynamics", "BicycleDynamics", "DiffDriveOdometry", "MecanumOdometry", "BicycleOdometry",
                 "WheelEncoder", "Gyro", "Trajectory", "WheelSpeedPI", "DCMotor")
# the stiff tracked slip model takes up to 10^6 RK4 sub-steps per fuzzed step: fewer steps there
N_FUZZ = {"TrackedDynamics": 100}
JOBS = [(n, 2) for n in NAMES] + [(n, 3) for n in FMI3_FAMILIES if n in NAMES]


@pytest.fixture(scope="module")
def drivers(tmp_path_factory):
    """Every model with both layers, built two at a time (gcc runs in subprocesses)."""
    from concurrent.futures import ThreadPoolExecutor

    d = tmp_path_factory.mktemp("san")
    for n, _ in JOBS:
        build.load(n)  # import the definitions here, not in the worker threads
    with ThreadPoolExecutor(2) as ex:
        return dict(zip(JOBS, ex.map(lambda j: build_driver(j[0], j[1], d), JOBS)))


@pytest.mark.parametrize("name,fmi", JOBS)
def test_vectors_and_fuzz_run_clean_under_asan_ubsan(drivers, name, fmi):
    r = run_driver(drivers[name, fmi], name, n_fuzz=N_FUZZ.get(name, 5000))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ERROR: AddressSanitizer" not in r.stderr and "runtime error" not in r.stderr
    assert " 0 mismatches" in r.stdout and " 0 unexpected statuses" in r.stdout, r.stdout
