"""fmus/_native/kinematics.c, the one copy of each drive's forward and inverse kinematics that the
drive FMUs, their odometry and the Trajectory call: built alone with the FMU flags and checked
against the Python models (wmr_fmu.models) and against itself (forward of inverse is the identity)."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from wmr_fmu.models.ackermann import Ackermann
from wmr_fmu.models.bicycle import BicycleFront, BicycleRear
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.omni import Mecanum, Omni
from wmr_fmu.models.tracked import Tracked
from wmr_fmu.native import build

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")

RTOL = 1e-12
D = ctypes.c_double
P = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def kin(tmp_path_factory):
    so = tmp_path_factory.mktemp("kin") / "kinematics.so"
    src = [str(build.COMMON / f) for f in ("kinematics.c", "wmr_math.c")]
    flags = [f for f in build.CFLAGS if f != "-fvisibility=hidden"]
    r = subprocess.run(["cc", *flags, "-shared", "-o", str(so), *src, "-lm"], capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    return ctypes.CDLL(str(so))


def call(lib, name, *args, n_out):
    """lib.name(*args, &out_1, ..., &out_n) with double arguments (lists are passed as arrays)."""
    outs = [D() for _ in range(n_out)]
    cargs = [(D * len(a))(*a) if isinstance(a, (list, tuple)) else (ctypes.c_int(a) if isinstance(a, int) else D(a))
             for a in args]
    getattr(lib, name)(*cargs, *[ctypes.byref(o) for o in outs])
    return [o.value for o in outs]


def call_array(lib, name, *args, n):
    """lib.name(*args, out[n]) returning out."""
    out = (D * n)()
    cargs = [(D * len(a))(*a) if isinstance(a, (list, tuple)) else D(a) for a in args]
    getattr(lib, name)(*cargs, out)
    return list(out)


RNG = np.random.default_rng(8)
SAMPLES = [tuple(RNG.uniform(-3.0, 3.0, 4)) for _ in range(20)] + [(0.0, 0.0, 0.0, 0.0), (-1.0, 0.0, 2.0, -0.5)]


@pytest.mark.parametrize("a,b,c,_", SAMPLES)
def test_diffdrive_and_tracked_match_the_python_models(kin, a, b, c, _):
    dd = DiffDrive(r=0.07, L=0.4)
    np.testing.assert_allclose(call(kin, "wmr_diffdrive_forward", 0.07, 0.4, a, b, n_out=2), dd.forward(a, b), rtol=RTOL)
    np.testing.assert_allclose(call(kin, "wmr_diffdrive_inverse", 0.07, 0.4, a, b, n_out=2), dd.inverse(a, b), rtol=RTOL)
    tr = Tracked(r=0.1, B=0.5, chi=1.3, x_v=0.05)
    np.testing.assert_allclose(call(kin, "wmr_tracked_forward", 0.1, 0.5, 1.3, 0.05, a, b, n_out=3),
                               tr.forward(a, b), rtol=RTOL, atol=1e-15)
    np.testing.assert_allclose(call(kin, "wmr_tracked_inverse", 0.1, 0.5, 1.3, a, c, n_out=2), tr.inverse(a, c),
                               rtol=RTOL)
    # forward of inverse: the twist back (v_y = -x_v omega for the tracked drive)
    np.testing.assert_allclose(dd.forward(*call(kin, "wmr_diffdrive_inverse", 0.07, 0.4, a, c, n_out=2)), (a, c),
                               rtol=1e-12, atol=1e-14)
    w = call(kin, "wmr_tracked_inverse", 0.1, 0.5, 1.3, a, c, n_out=2)
    np.testing.assert_allclose(call(kin, "wmr_tracked_forward", 0.1, 0.5, 1.3, 0.05, *w, n_out=3), (a, -0.05 * c, c),
                               rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("a,b,c,d", SAMPLES)
def test_mecanum_and_omni3_match_the_python_models(kin, a, b, c, d):
    me = Mecanum(r=0.05, l_x=0.2, l_y=0.15)
    np.testing.assert_allclose(call(kin, "wmr_mecanum_forward", 0.05, 0.2, 0.15, [a, b, c, d], n_out=3),
                               me.forward(a, b, c, d), rtol=RTOL, atol=1e-15)
    w = call_array(kin, "wmr_mecanum_inverse", 0.05, 0.2, 0.15, a, b, c, n=4)
    np.testing.assert_allclose(w, me.inverse(a, b, c), rtol=RTOL)
    np.testing.assert_allclose(call(kin, "wmr_mecanum_forward", 0.05, 0.2, 0.15, w, n_out=3), (a, b, c),
                               rtol=1e-12, atol=1e-14)
    W = np.array(call_array(kin, "wmr_mecanum_jacobian", 0.05, 0.2, 0.15, n=12)).reshape(4, 3)
    np.testing.assert_allclose(W @ [a, b, c], w, rtol=1e-12, atol=1e-13)
    om = Omni(r=0.04, R_b=0.18, theta_0=d)
    np.testing.assert_allclose(np.array(call_array(kin, "wmr_omni3_jacobian", d, 0.18, 0.04, n=9)).reshape(3, 3), om.J,
                               rtol=RTOL, atol=1e-15)
    w = call_array(kin, "wmr_omni3_inverse", d, 0.18, 0.04, a, b, c, n=3)
    np.testing.assert_allclose(w, om.inverse(a, b, c), rtol=RTOL, atol=1e-13)
    np.testing.assert_allclose(call(kin, "wmr_omni3_forward", d, 0.18, 0.04, w, n_out=3), om.forward(np.array(w)),
                               rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(call(kin, "wmr_omni3_forward", d, 0.18, 0.04, w, n_out=3), (a, b, c),
                               rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("a,b,c,_", SAMPLES)
def test_steered_drives_match_the_python_models(kin, a, b, c, _):
    alpha = b / 3.0  # |alpha| <= 1 rad, some past alpha_max = 0.6
    bf, br = BicycleFront(d=1.2), BicycleRear(d=1.2, alpha_max=0.6)
    np.testing.assert_allclose(call(kin, "wmr_bicycle_front_forward", a, alpha, 1.2, n_out=2), bf.forward(a, alpha),
                               rtol=RTOL, atol=1e-15)
    np.testing.assert_allclose(call(kin, "wmr_bicycle_front_inverse", 1.2, a, c, n_out=2), bf.inverse(a, c), rtol=RTOL,
                               atol=1e-15)
    np.testing.assert_allclose(call(kin, "wmr_bicycle_rear_forward", a, alpha, 0.6, 1.2, n_out=2), br.forward(a, alpha),
                               rtol=RTOL, atol=1e-15)
    np.testing.assert_allclose(call(kin, "wmr_bicycle_rear_inverse", 1.2, 0.6, a, c, n_out=2), br.inverse(a, c),
                               rtol=RTOL, atol=1e-15)
    for drive, ref in ((1, bf), (2, br)):
        np.testing.assert_allclose(call(kin, "wmr_steered_forward", drive, a, alpha, 0.6, 1.2, n_out=2),
                                   ref.forward(a, alpha), rtol=RTOL, atol=1e-15)
        np.testing.assert_allclose(call(kin, "wmr_steered_inverse", drive, 1.2, 0.6, a, c, n_out=2),
                                   ref.inverse(a, c), rtol=RTOL, atol=1e-15)
    # the front drive reaches every twist: forward of inverse is the identity
    np.testing.assert_allclose(bf.forward(*call(kin, "wmr_bicycle_front_inverse", 1.2, a, c, n_out=2)), (a, c),
                               rtol=1e-12, atol=1e-14)
    car = Ackermann(d=2.5, l=1.5, r=0.3, alpha_max=0.6)
    sat = float(np.clip(alpha, -0.6, 0.6))
    np.testing.assert_allclose(call(kin, "wmr_ackermann_angles", sat, 2.5, 1.5, n_out=2), car.steering_angles(alpha),
                               rtol=RTOL, atol=1e-15)
    v, w = car.forward(a, alpha)
    np.testing.assert_allclose(call_array(kin, "wmr_ackermann_wheel_speeds", v, w, 2.5, 1.5, 0.3, n=4),
                               car.wheel_speeds(a, alpha), rtol=RTOL, atol=1e-15)
    out = (D * 4)()
    al = D()
    kin.wmr_ackermann_inverse(D(2.5), D(1.5), D(0.3), D(0.6), D(a), D(c), ctypes.byref(al), out)
    np.testing.assert_allclose(al.value, car.inverse(a, c)[1], rtol=RTOL, atol=1e-15)
    np.testing.assert_allclose(list(out), car.wheel_speeds(a, al.value), rtol=RTOL, atol=1e-15)


def test_models_md_ackermann_check_values(kin):
    """docs/models.md §7: alpha = 0.3, d = 2, l = 1 gives outer 0.279609, inner 0.323487 (left turn: L inner)."""
    inner, outer = call(kin, "wmr_ackermann_angles", 0.3, 2.0, 1.0, n_out=2)
    assert inner == pytest.approx(0.323487, abs=1e-6)
    assert outer == pytest.approx(0.279609, abs=1e-6)
