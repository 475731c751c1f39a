"""DiffDriveGyroOdometry through fmpy, Python and native backends, FMI 2 and 3, against closed forms:
a straight line read by a gyro whose bias is known (no rotation, no correction: the exact distance),
a constant-rate turn with a biased gyro (the fused bias estimate converges to the true bias), and
gyro-only mode (heading = phi0 + sum of (omega_g - bias0) dt, bias held, its variance growing by
bias_walk_psd per second); the C port against the Python vectors."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance
from wmr_fmu.native.replay import rel_error, replay

NAME = "DiffDriveGyroOdometry"
R, L, CPR = 0.05, 0.3, 4096
KEYS = [("python", 2), ("python", 3), ("native", 2), ("native", 3)]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from wmr_fmu.fmi.package import build_fmu
    from wmr_fmu.native.build import build_one

    out = tmp_path_factory.mktemp("gyro_odometry")
    d = catalog.get(NAME)
    paths = {}
    for fmi in (2, 3):
        paths["python", fmi] = build_fmu(d, fmi, out / "python" / f"fmi{fmi}" / f"{NAME}.fmu")
        paths["native", fmi] = build_one(NAME, fmi, out / "native" / f"fmi{fmi}", defn=d, force=True,
                                         platforms="linux64")
    return paths


def run(path, params, counts, gyro, h):
    """Outputs after each doStep(k h): counts[k] and gyro[k] set at k h."""
    names = ["x", "y", "phi", "bias", "var_x", "var_y", "var_phi", "var_bias"]
    i = Instance(path)
    try:
        i.initialize({"r": R, "L": L, "cpr": CPR, "bits": 32, **params},
                     {"count_L": int(counts[0][0]), "count_R": int(counts[0][1]), "omega_g": float(gyro[0])})
        out = []
        for k in range(len(gyro)):
            i.set(count_L=int(counts[k][0]), count_R=int(counts[k][1]), omega_g=float(gyro[k]))
            i.step(k * h, h)
            out.append(i.get(*names))
        return {n: np.array([row[j] for row in out]) for j, n in enumerate(names)}
    except Exception as e:
        raise AssertionError(f"{path}: {e}: {i.messages}") from e
    finally:
        i.close()


@pytest.mark.parametrize("key", KEYS)
def test_straight_line_with_a_known_bias_is_the_exact_distance(fmus, key):
    n, b, h = 200, 0.013, 0.02
    counts = [(37 * k, 37 * k) for k in range(n)]
    y = run(fmus[key], {"bias0": b, "k": 1e-5}, counts, [b] * n, h)
    dist = R * 2 * math.pi * 37 * np.arange(n) / CPR
    np.testing.assert_allclose(y["x"], dist, rtol=1e-13, atol=1e-15)
    assert np.all(y["y"] == 0.0) and np.all(y["phi"] == 0.0)
    assert np.all(y["bias"] == b)


@pytest.mark.parametrize("key", KEYS)
def test_turn_with_a_biased_gyro_the_bias_estimate_converges(fmus, key):
    n, h, b_true = 2000, 0.01, 0.05
    dl, dr = 20, 60                                  # counts per step: a constant-rate left turn
    w = R * 2 * math.pi * (dr - dl) / (CPR * L * h)  # its yaw rate [rad/s]
    counts = [(dl * k, dr * k) for k in range(n)]
    y = run(fmus[key], {"k": 1e-7, "noise_psd": 1e-8, "bias_walk_psd": 1e-10, "bias_sigma0": 0.1},
            counts, [w + b_true] * n, h)
    assert abs(y["bias"][-1] - b_true) < 1e-3 * b_true, y["bias"][-1]
    assert y["var_bias"][-1] < 1e-3 * y["var_bias"][0]
    # the heading follows the wheels' (exact here) once the bias is known: within 1 mrad at 20 s
    phi_wheels = w * h * np.arange(n)
    assert abs(y["phi"][-1] - phi_wheels[-1]) < 1e-3


@pytest.mark.parametrize("key", KEYS)
def test_gyro_mode_heading_is_the_integral_of_the_bias_corrected_rate(fmus, key):
    n, h, b0, q_b, s0 = 300, 0.05, 0.02, 1e-6, 0.01
    t = h * np.arange(n)
    gyro = 0.3 + 0.2 * np.sin(0.7 * t)
    counts = [(int(50 * k), int(80 * k)) for k in range(n)]  # the wheels disagree: ignored in gyro mode
    y = run(fmus[key], {"mode": "gyro", "bias0": b0, "bias_walk_psd": q_b, "bias_sigma0": s0, "phi0": 0.4},
            counts, gyro, h)
    # doStep(k h) applies the rate set at (k-1) h over ((k-1) h, k h]
    phi = 0.4 + np.concatenate([[0.0], np.cumsum((gyro[:-1] - b0) * h)])
    np.testing.assert_allclose(y["phi"], phi, rtol=0, atol=1e-12)
    assert np.all(y["bias"] == b0)
    np.testing.assert_allclose(y["var_bias"], s0 ** 2 + q_b * t, rtol=1e-12)


@pytest.mark.parametrize("fmi", (2, 3))
def test_native_reproduces_the_python_vectors(fmus, fmi):
    d = catalog.get(NAME)
    with open(d.path.replace("definition.py", "vectors.csv")) as f:
        rows = [{k: (v if k == "case" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
    res = replay(fmus["native", fmi], None, rows, d)
    assert len(res) == 7
    for case, (ref, got) in res.items():
        assert rel_error(ref, got) <= 1e-12, case


@pytest.mark.parametrize("key", KEYS)
def test_fmpy_validate(fmus, key):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus[key])) == []


def test_units_and_descriptions(fmus):
    from fmpy import read_model_description

    for key in KEYS:
        v = {x.name: x for x in read_model_description(str(fmus[key])).modelVariables}
        assert {n: v[n].unit for n in ("omega_g", "bias", "var_bias", "noise_psd", "bias_walk_psd")} == {
            "omega_g": "rad/s", "bias": "rad/s", "var_bias": "rad2/s2", "noise_psd": "rad2/s",
            "bias_walk_psd": "rad2/s3"}, key
        assert all(x.description for x in v.values() if x.name != "time"), key
        assert v["mode"].type == "Enumeration" and v["count_L"].type == ("UInt64" if key[1] == 3 else "Integer")
