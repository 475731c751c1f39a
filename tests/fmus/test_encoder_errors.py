"""WheelEncoder error model: closed forms for the deterministic errors, statistics for the seeded ones.

Both backends run the same checks: the Python adapter (the code of the pythonfmu FMU) and the
native FMU (its own noise generator, so its seeded sequences differ from numpy's: only the
statistics can agree)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.WheelEncoder.definition import DEFINITION
from wmr_fmu.models.sensors import WheelEncoder
from wmr_fmu.native import build
from wmr_fmu.native.replay import Fmu

CPR = 1 << 20
K = CPR / (2 * math.pi)  # counts per rad


@pytest.fixture(scope="module")
def native():
    return {int(p.parent.name[-1]): p for p in build.build_native(["WheelEncoder"], (2, 3))}


class _Python:
    def __init__(self, params):
        self.a = DEFINITION.adapter()
        self.a.setup({**DEFINITION.defaults(), **params})

    def run(self, theta, h):
        out = []
        for k, th in enumerate(theta):
            out.append(self.a.do_step(k * h, h, {"theta": float(th)})["count"])
        return np.array(out, dtype=np.int64)


class _Native:
    def __init__(self, path, params):
        self.f = Fmu(path)
        self.f.start()
        self.f.set({**params, "theta": 0.0})
        self.f.exit_init()

    def run(self, theta, h):
        out = []
        for k, th in enumerate(theta):
            self.f.set({"theta": float(th)})
            self.f.step(k * h, h)
            out.append(self.f.get(["count"])[0])
        self.f.stop()
        return np.array(out, dtype=np.int64)


BACKENDS = ["python", "native2", "native3"]


def run(backend, native, params, theta, h=0.01):
    p = {"cpr": CPR, "bits": 32, **params}
    enc = _Python(p) if backend == "python" else _Native(native[int(backend[-1])], p)
    return enc.run(theta, h)


def test_deterministic_errors_are_the_closed_forms():
    theta = np.linspace(0.0, 40.0, 801)  # 50 rad/s at 0.02 s
    b, M, g = 0.02, 7, 1e-3
    n = WheelEncoder(CPR, 32, radius_bias=b).measure_series(theta, 0.02)
    np.testing.assert_array_equal(n, np.floor(theta / (1 + b) * K).astype(np.int64))
    n = WheelEncoder(CPR, 32, radius_bias=b, miss_every=M).measure_series(theta, 0.02)
    ideal = np.floor(theta / (1 + b) * K).astype(np.int64)
    np.testing.assert_array_equal(n, ideal - ideal // M)
    # speed-dependent slip at a constant 2.5 rad/s: every increment scaled by 1 + g·2.5
    g = 0.01
    n = WheelEncoder(CPR, 32, slip_gain=g).measure_series(theta, 0.02)
    np.testing.assert_allclose(n, np.floor(theta * (1 + g * 2.5) * K), atol=1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_count_noise_is_white_with_the_rounded_normal_variance(backend, native):
    sigma, N = 2.0, 20000
    theta = 0.013 * np.arange(N)
    n = run(backend, native, {"count_noise": sigma, "seed": 3}, theta)
    e = n - np.floor(theta * K).astype(np.int64)
    var = sigma ** 2 + 1.0 / 12.0  # round(sigma·N(0,1)): Sheppard's correction
    assert abs(e.mean()) < 4 * math.sqrt(var / N)
    assert abs(e.var() / var - 1) < 4 * math.sqrt(2 / N)
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 4 / math.sqrt(N)
    assert np.all(e == np.round(e))


@pytest.mark.parametrize("backend", BACKENDS)
def test_random_slip_scales_each_increment_by_one_plus_kappa(backend, native):
    s, N, dth = 0.01, 20000, 0.05
    n = run(backend, native, {"slip_sigma": s, "seed": 4}, dth * np.arange(N))
    inc = np.diff(n)[1:] / (dth * K) - 1.0  # kappa of each step (quantisation 1/(dth K) ~ 1e-4)
    assert abs(inc.mean()) < 4 * s / math.sqrt(len(inc))
    assert abs(inc.var() / s ** 2 - 1) < 4 * math.sqrt(2 / len(inc)) + 1e-3
    assert abs(np.corrcoef(inc[:-1], inc[1:])[0, 1]) < 4 / math.sqrt(len(inc))


@pytest.mark.parametrize("backend", BACKENDS)
def test_random_missing_counts_lose_the_fraction_miss_prob(backend, native):
    p, N, dth = 0.01, 5000, 0.0005  # about 83 edges per step
    theta = dth * np.arange(N)
    n = run(backend, native, {"miss_prob": p, "seed": 5, "cpr": 1 << 20}, theta)
    ideal = np.floor(theta * K).astype(np.int64)
    lost = ideal[-2] - n[-1]  # misses of the last step show from the next reading
    edges = ideal[-2]
    assert abs(lost / edges - p) < 4 * math.sqrt(p * (1 - p) / edges), (lost, edges)
    assert np.all(np.diff(n) >= 0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_seed_gives_the_sequence(backend, native):
    theta = 0.02 * np.arange(300)
    p = {"count_noise": 1.5, "slip_sigma": 0.01, "seed": 8}
    a, b = run(backend, native, p, theta), run(backend, native, p, theta)
    c = run(backend, native, {**p, "seed": 9}, theta)
    np.testing.assert_array_equal(a, b)
    assert np.mean(a != c) > 0.5


def test_bad_error_parameter_is_refused_naming_it(native):
    with pytest.raises(ValueError, match="radius_bias must be in"):
        _Python({"radius_bias": 0.9})
    import ctypes

    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE, calloc, free)
    from fmpy.logging import addLoggerProxy
    f = Fmu(native[2])
    msgs = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: msgs.append(message.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(cb))
    f.fmu.instantiate(callbacks=cb, loggingOn=True)
    f.fmu.setupExperiment(startTime=0.0)
    f.fmu.enterInitializationMode()
    f.set({"radius_bias": 0.9, "theta": 1.0})
    with pytest.raises(FMICallException):  # a declared bound: refused when initialisation ends
        f.exit_init()
    assert any("radius_bias must be in [-0.5, 0.5]" in m and "0.9" in m for m in msgs), msgs
    f.fmu.freeInstance()
