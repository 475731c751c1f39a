"""The compiled stepping kernel (co_sim/kernel.c) gives the Python loop's results bit for bit:
Jacobi and Gauss-Seidel, FMI 2 and 3, multi-rate, connections with factor/offset, Integer
signals, decimated and chunked recording; a failing step names the instance, time and log and
keeps the rows so far; real-time pacing counts its misses."""

from __future__ import annotations

import numpy as np
import pytest

from co_sim import kernel
from co_sim.component import StepFailed
from co_sim.system import System
from fmus_for_tests import build_all
from wmr_fmu.apps import demo
from wmr_fmu.native.build import build_native

pytestmark = pytest.mark.skipif(kernel.library() is None, reason="no C compiler for the kernel")


@pytest.fixture(scope="module")
def test_fmus(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("kernel_fmus"))


@pytest.fixture(scope="module")
def native(request):
    paths = build_native(list(demo.FMU_NAMES), (2, 3))
    return {(p.stem, int(p.parent.name[-1])): p for p in paths}


def both(make, monkeypatch, **run):
    """(Python-loop result, kernel result, kernel used?) of two fresh systems."""
    out = []
    for flag in ("0", "1"):
        monkeypatch.setenv("CO_SIM_KERNEL", flag)
        sim = make().build(run.pop("algorithm", "jacobi") if flag == "1" else run.get("algorithm", "jacobi"))
        res = sim.run(**{k: v for k, v in run.items() if k != "algorithm"})
        out.append((res, sim.kernel_used))
    (r0, used0), (r1, used1) = out
    assert not used0 and used1
    return r0, r1


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("algorithm", ("jacobi", "gauss-seidel"))
def test_reference_system_is_bit_identical(native, fmi, algorithm, monkeypatch):
    fmus = {n: native[n, fmi] for n in demo.FMU_NAMES}
    res = []
    for flag in ("0", "1"):
        monkeypatch.setenv("CO_SIM_KERNEL", flag)
        sim = demo.reference_system(fmus).build(algorithm)
        res.append((sim.run(stop=2.0, step=1e-3), sim.kernel_used))
    (a, ua), (b, ub) = res
    assert (ua, ub) == (False, True)
    assert a.names == b.names and a.n_rows == b.n_rows == 2001
    np.testing.assert_array_equal(a["time"], b["time"])
    np.testing.assert_array_equal(a.values[:a.n_rows], b.values[:b.n_rows])
    assert np.ptp(b["robot.x"]) > 0.1  # the robot moved: not two equal empty runs


def chain(fmus, factor=1.0, offset=0.0, rate_c=1):
    s = System("chain")
    s.add_fmu("src", fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    s.add_fmu("g", fmus["Gain"], parameters={"k": 3.0, "b": -1.0})
    s.add_fmu("c", fmus["Failing"], parameters={"t_fail": 100.0}, rate=rate_c)
    s.connect("src.y", "g.u", factor=factor, offset=offset)
    return s


@pytest.mark.parametrize("algorithm", ("jacobi", "gauss-seidel"))
def test_transforms_rates_integers_and_decimation_are_bit_identical(test_fmus, algorithm, monkeypatch):
    res = []
    for flag in ("0", "1"):
        monkeypatch.setenv("CO_SIM_KERNEL", flag)
        sim = chain(test_fmus, factor=0.3, offset=-0.7, rate_c=3).build(algorithm)
        res.append((sim.run(stop=3.0, step=0.01, record_every=7), sim.kernel_used))
    (a, ua), (b, ub) = res
    assert (ua, ub) == (False, True)
    np.testing.assert_array_equal(a["time"], b["time"])
    np.testing.assert_array_equal(a.values[:a.n_rows], b.values[:b.n_rows])
    # closed form of the chain: g.y = 3 (0.3 src.y - 0.7) - 1, c.n counts its macro steps
    t = b["time"]
    src = 1.0 + 0.5 * (t - (0.01 if algorithm == "jacobi" else 0.0)).clip(0)
    np.testing.assert_allclose(b["g.y"][1:], (3 * (0.3 * src - 0.7) - 1)[1:], atol=1e-12)
    np.testing.assert_array_equal(b["c.n"], np.floor(np.round(t / 0.01) / 3))


def test_chunked_recording_is_the_same_as_one_buffer(test_fmus, monkeypatch):
    from co_sim import results
    monkeypatch.setenv("CO_SIM_KERNEL", "1")
    one = chain(test_fmus).run(stop=5.0, step=0.001)
    monkeypatch.setattr(results, "CHUNK_BYTES", 4096)  # 128 rows a chunk: 40 flushes
    many = chain(test_fmus).run(stop=5.0, step=0.001)
    np.testing.assert_array_equal(np.asarray(one.values[:one.n_rows]), np.asarray(many.values[:many.n_rows]))


def test_a_failed_step_names_instance_time_and_log_and_keeps_the_rows(test_fmus, monkeypatch, tmp_path):
    monkeypatch.setenv("CO_SIM_KERNEL", "1")
    s = System("f")
    s.add_fmu("src", test_fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    s.add_fmu("motor", test_fmus["Failing"], parameters={"t_fail": 0.35})
    sim = s.build("jacobi")
    with pytest.raises(StepFailed, match=r"(?s)instance 'motor' failed its step at t = 0\.4 s: doStep\(0\.4, 0\.1\) "
                                         r"returned DISCARD.*motor stalled at t=0\.400") as e:
        sim.run(stop=1.0, step=0.1, out=tmp_path / "partial.csv")
    assert sim.kernel_used
    r = e.value.result
    assert r.n_rows == 5
    np.testing.assert_allclose(r["src.y"], 1.0 + 0.5 * np.arange(5) * 0.1, atol=1e-14)


def test_realtime_pacing_in_c_counts_misses(test_fmus, monkeypatch):
    monkeypatch.setenv("CO_SIM_KERNEL", "1")
    sim = chain(test_fmus).build("jacobi")
    res = sim.run(stop=0.2, step=0.01, realtime=True)
    assert sim.kernel_used and res.realtime["steps"] == 20
    assert res.wall_time >= 0.2 - 1e-3  # paced to the wall clock
    fast = chain(test_fmus).build("jacobi").run(stop=0.2, step=0.01, realtime=True, rt_factor=1e6)
    assert fast.realtime["deadline_misses"] > 0  # 10 ns per step cannot be kept


def test_python_components_keep_the_python_loop(test_fmus, monkeypatch):
    from co_sim.component import Component, Variable

    class Twice(Component):
        def __init__(self, name):
            self.name = name
            self.variables = {"u": Variable("u", "input", unit="m"),
                              "y": Variable("y", "output", unit="m", depends_on=("u",))}

        def do_step(self, t, h):
            self.set_output("y", 2.0 * self.input("u"))
    monkeypatch.setenv("CO_SIM_KERNEL", "1")
    s = chain(test_fmus)
    s.add_component(Twice("k"))
    s.connect("g.y", "k.u")
    sim = s.build("gauss-seidel")
    res = sim.run(stop=0.1, step=0.01)
    assert not sim.kernel_used
    np.testing.assert_allclose(res["k.y"], 2 * res["g.y"], atol=1e-15)


# -- issue 18: pacing to absolute deadlines, misses against a tolerance -----------------------------
class _SleepyProgram:
    """A kernel program of one 'FMU' whose doStep is a Python callback that sleeps ``late``
    step sizes at the steps in ``slow`` (the kernel calls it through its function pointer)."""

    def __init__(self, h, slow, late):
        import ctypes
        import time
        self.calls = []

        def step(comp, t, hh, flag):
            k = int(round(t / h))
            t0 = time.monotonic()
            if k in slow:
                time.sleep(late * h)
            self.calls.append((k, t0, time.monotonic()))
            return 0
        self._cb = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                    ctypes.c_int)(step)
        op = kernel.Op(kernel.OP_STEP2, 1, 0, 0, ctypes.cast(self._cb, ctypes.c_void_p).value, None, None, 0,
                       None, None, None, None, h)
        self.ops, self.n_ops, self.names, self.kinds = (kernel.Op * 1)(op), 1, ["sleepy"], ["step"]


def _paced(h, n, slow, late, **pacing):
    from co_sim.results import Recorder, Result
    prog = _SleepyProgram(h, slow, late)
    res = Result(np.zeros(0), [], [], [], np.zeros((0, 0)))
    rec = Recorder(res, n + 2)
    old = kernel.configure(**pacing)
    try:
        misses, worst, _, lateness = kernel.run(prog, np.zeros(1), rec, [], 0.0, h, n, 1, True, 1.0, None, 0.0,
                                                None)
    finally:
        kernel.configure(**old)
    return misses, worst, lateness, kernel.last_run(), prog.calls


def test_a_step_forced_late_is_a_miss_and_the_misses_follow_the_tolerance():
    h, n, slow = 2e-3, 60, {20, 40}
    misses, worst, lateness, info, calls = _paced(h, n, slow, 3.0, tolerance=0.0)
    assert len(calls) == n and info["steps"] == n and info["misses"] == misses
    wall0 = info["wall0"]
    for k in slow:
        # step k starts no earlier than its start time wall0 + k h and sleeps 3 h: it ends >= 2 h late
        _, t0, t1 = calls[k]
        assert t0 >= wall0 + k * h - 1e-6 and lateness[k] >= t1 - (wall0 + (k + 1) * h) - 1e-6
        assert lateness[k] >= 2 * h - 1e-6
    # a miss is a step ending more than the tolerance after its deadline, and nothing else
    assert misses == int(np.sum(lateness > 0.0)) >= len(slow)
    assert worst == pytest.approx(lateness.max())
    # no drift: after the catch-up the steps start at their absolute start times again
    on_time = [k for k in range(n) if lateness[k] <= 0]
    assert all(calls[k + 1][1] >= wall0 + (k + 1) * h - 1e-6 for k in on_time if k + 1 < n)
    # the same run against a tolerance above the forced lateness (3 h sleep: at most ~2 h late)
    misses_tol, _, lat_tol, info_tol, _ = _paced(h, n, slow, 3.0, tolerance=25 * h)
    assert misses_tol == int(np.sum(lat_tol > 25 * h)) and info_tol["tolerance"] == 25 * h
    assert all(lat_tol[k] >= 2 * h - 1e-6 for k in slow)


def test_pacing_settings_are_checked_and_a_refused_sched_fifo_is_a_note(monkeypatch):
    with pytest.raises(ValueError, match="tolerance must be a finite number of seconds >= 0"):
        kernel.configure(tolerance=-1e-4)
    with pytest.raises(KeyError, match="pacing has no setting 'jitter'"):
        kernel.configure(jitter=1)
    import os

    def refuse(*a):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    *_, info, calls = _paced(1e-3, 5, set(), 0.0, priority=10)
    assert len(calls) == 5 and info["notes"] == ["SCHED_FIFO refused (Operation not permitted)"]
