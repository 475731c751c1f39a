"""Native FMUs where the Python vectors cannot decide: the gyro's own noise generator
(statistics against the white-noise model of docs/models.md §11) and Model Exchange of the
dynamics (integrated by fmpy's CVode, against the closed-form straight-line run)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from wmr_fmu.native import build
from wmr_fmu.native.replay import Fmu


@pytest.fixture(scope="module")
def fmus():
    names = [n for n in ("Gyro", "DiffDriveDynamics") if n in build.native_names()]
    return {(p.stem, int(p.parent.name[-1])): p for p in build.build_native(names, (2, 3))}


def _gyro_run(path, n, h, params, omega=0.3):
    f = Fmu(path)
    f.start()
    f.set({**params, "omega": omega})
    f.exit_init()
    first = f.get(["omega_meas"])[0]
    ys = np.empty(n)
    t = 0.0
    for k in range(n):
        f.step(t, h)
        t += h
        ys[k] = f.get(["omega_meas"])[0]
    f.stop()
    return first, ys


@pytest.mark.parametrize("fmi", [2, 3])
def test_gyro_noise_is_white_with_variance_psd_over_h(fmus, fmi):
    psd, h, bias, n, omega = 0.04, 0.01, 0.02, 20000, 0.3
    first, y = _gyro_run(fmus["Gyro", fmi], n, h, {"noise_psd": psd, "bias": bias, "seed": 11}, omega)
    assert first == omega + bias  # before the first step: no noise
    e = y - (omega + bias)
    var = psd / h
    assert abs(e.mean()) < 4 * math.sqrt(var / n)
    assert abs(e.var() / var - 1) < 4 * math.sqrt(2 / n)
    rho = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert abs(rho) < 4 / math.sqrt(n)
    # Gaussian: the fraction beyond 2 sigma is 4.55 %
    assert abs(np.mean(np.abs(e) > 2 * math.sqrt(var)) - 0.0455) < 4 * math.sqrt(0.0455 * 0.9545 / n)


@pytest.mark.parametrize("fmi", [2, 3])
def test_gyro_seed_gives_the_sequence_and_state_resumes_it(fmus, fmi):
    p = {"noise_psd": 0.01, "seed": 5}
    _, a = _gyro_run(fmus["Gyro", fmi], 50, 0.02, p)
    _, b = _gyro_run(fmus["Gyro", fmi], 50, 0.02, p)
    _, c = _gyro_run(fmus["Gyro", fmi], 50, 0.02, {**p, "seed": 6})
    np.testing.assert_array_equal(a, b)
    assert np.all(a != c)
    f = Fmu(fmus["Gyro", fmi])
    f.start()
    f.set({**p, "omega": 0.3})
    f.exit_init()
    for k in range(20):
        f.step(0.02 * k, 0.02)
    get_s, set_s = (f.fmu.getFMUstate, f.fmu.setFMUstate) if fmi == 2 else (f.fmu.getFMUState, f.fmu.setFMUState)
    s = get_s()
    tail = []
    for k in range(20, 30):
        f.step(0.02 * k, 0.02)
        tail.append(f.get(["omega_meas"])[0])
    set_s(s)
    again = []
    for k in range(20, 30):
        f.step(0.02 * k, 0.02)
        again.append(f.get(["omega_meas"])[0])
    assert again == tail == list(a[20:30])
    f.stop()


@pytest.mark.parametrize("fmi", [2, 3])
def test_gyro_quantisation_rounds_to_the_quantum(fmus, fmi):
    q = 0.05
    _, y = _gyro_run(fmus["Gyro", fmi], 500, 0.01, {"noise_psd": 1e-3, "quantum": q, "seed": 3})
    k = y / q
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    assert len(set(np.round(k))) > 3


@pytest.mark.parametrize("fmi", [2, 3])
def test_dynamics_model_exchange_matches_the_closed_form(fmus, fmi):
    """Equal torques tau, c_roll = 0: v(t) = v0 + tau t 2/(r m_eff), x = v0 t + tau t²/(r m_eff)."""
    m, r, I_w, tau, v0 = 10.0, 0.05, 0.01, 0.2, 0.1
    m_eff = m + 2 * I_w / r ** 2
    res = simulate_fmu(str(fmus["DiffDriveDynamics", fmi]), fmi_type="ModelExchange", stop_time=2.0,
                       relative_tolerance=1e-10, output_interval=0.05,
                       start_values={"tau_L": tau, "tau_R": tau, "v0": v0, "m": m, "r": r, "I_w": I_w})
    t = res["time"]
    a = 2 * tau / (r * m_eff)
    np.testing.assert_allclose(res["v"], v0 + a * t, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(res["x"], v0 * t + 0.5 * a * t * t, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(res["theta_L"], (v0 * t + 0.5 * a * t * t) / r, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(res["phi"], 0.0, atol=1e-12)
