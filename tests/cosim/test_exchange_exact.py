"""Integer values in co_sim's float64 exchange (co_sim/exchange.py, kernel.c to_buf/from_buf):
an Int64/UInt64 output of magnitude >= 2^53, or a value an integer input cannot take exactly
(negative into unsigned, out of range, a fraction after factor/offset), stops the run with one
line naming instance, variable, connection and time, rows so far kept, in the Python loop and
in the compiled kernel alike; counts that fit pass unchanged (checked against closed forms)."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from co_sim import exchange, kernel
from co_sim.exchange import ExchangeError
from co_sim.system import System

HERE = Path(__file__).resolve().parent
H = 1e-3
B53 = 2 ** 53


@pytest.fixture(scope="module")
def counter(tmp_path_factory):
    from wmr_fmu.fmi.package import installed_library
    builder = installed_library("pythonfmu3")[1]
    return Path(builder.build_FMU(HERE / "exact_fmus" / "Counter64.py", dest=tmp_path_factory.mktemp("exact")))


def pair(path, src, params, factor=1.0, offset=0.0, rec=("b.seen", "b.echo")):
    s = System("exact")
    s.add_fmu("a", path, parameters=params)
    s.add_fmu("b", path)
    s.connect(src, "b.cnt", factor=factor, offset=offset)
    s.record(*rec)
    return s


LOOPS = [("python", "0"), pytest.param("kernel", "1", marks=pytest.mark.skipif(
    kernel.library() is None, reason="no C compiler for the kernel"))]


def run(system, flag, monkeypatch, stop=5 * H, algorithm="jacobi"):
    """(result or None, error or None, kernel used?)."""
    monkeypatch.setenv("CO_SIM_KERNEL", flag)
    sim = system.build(algorithm)
    try:
        return sim.run(stop=stop, step=H), None, sim.kernel_used
    except ExchangeError as e:
        return e.result, e, getattr(sim, "kernel_used", None)


@pytest.mark.parametrize("loop,flag", LOOPS)
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_counts_that_fit_pass_unchanged(counter, loop, flag, algorithm, monkeypatch):
    # a.n after step k is n0 + (k + 1); b.echo is the cnt b was set to at its step k
    for n0 in (1000, B53 - 10):
        res, err, used = run(pair(counter, "a.n", {"n0": n0}), flag, monkeypatch, algorithm=algorithm)
        assert err is None and used == (flag == "1")
        echo = [int(v) for v in res.values[:, 1]]
        lag = 1 if algorithm == "jacobi" else 0   # Jacobi: b sees a's outputs of the previous step
        want = [n0] + [n0 + k + 1 - lag for k in range(5)]   # t = 0: cnt = a.n(0) = n0 (initialisation exchange)
        assert echo == want
        assert np.array_equal(res.values[:, 0], res.values[:, 1])


def test_kernel_and_python_loop_agree_bit_for_bit(counter, monkeypatch):
    if kernel.library() is None:
        pytest.skip("no C compiler for the kernel")
    # cnt = 2 n - 3, just below 2^53 (b.echo is exact, b.seen too)
    runs = [run(pair(counter, "a.n", {"n0": B53 // 2 - 100}, factor=2.0, offset=-3.0), f, monkeypatch) for f in "01"]
    assert [(e, used) for _, e, used in runs] == [(None, False), (None, True)]
    out = [r for r, _, _ in runs]
    assert np.array_equal(out[0].values, out[1].values) and np.array_equal(out[0].time, out[1].time)
    # t = 0: b.cnt from a.n(0) in the initialisation exchange; step k: a.n of the previous point (Jacobi)
    assert [int(v) for v in out[1].values[:, 1]] == [2 * (B53 // 2 - 100) - 3] + [2 * (B53 // 2 - 100 + k) - 3 for k in range(5)]


@pytest.mark.parametrize("loop,flag", LOOPS)
def test_uint64_beyond_2_53_is_refused_in_one_line(counter, loop, flag, monkeypatch):
    # n = 1 + 2^53 * (k + 1): the first step's output 2^53 + 1 is not exact in float64
    res, err, used = run(pair(counter, "a.n", {"n0": 1, "dn": B53}), flag, monkeypatch)
    assert err is not None and used == (flag == "1")
    msg = str(err)
    assert "\n" not in msg
    assert msg.startswith("instance 'a' failed its step at t = 0 s: output a.n (UInt64) "
                          "(connection a.n -> b.cnt): the value 9007199254740993 ")
    assert (err.instance, err.variable, err.time) == ("a", "n", 0.0)
    assert np.array_equal(res.time, [0.0]) and np.array_equal(res.values, [[1.0, 1.0]])  # rows so far kept (t=0: cnt = n0)


@pytest.mark.parametrize("loop,flag", LOOPS)
def test_a_start_value_beyond_2_53_is_refused_at_the_start(counter, loop, flag, monkeypatch):
    res, err, _ = run(pair(counter, "a.n", {"n0": B53 + 1}), flag, monkeypatch)
    assert err is not None and err.time == 0.0 and "value 9007199254740993 " in str(err)
    assert len(res.time) == 0


@pytest.mark.parametrize("loop,flag", LOOPS)
def test_int64_below_minus_2_53_is_refused_mid_run(counter, loop, flag, monkeypatch):
    # m = m0 - (k + 1): -2^53 + 1 at step 0 is exact, -2^53 at step 1 is refused
    res, err, _ = run(pair(counter, "a.n", {"m0": -B53 + 2}, rec=("a.m",)), flag, monkeypatch)
    assert str(err).startswith("instance 'a' failed its step at t = 0.001 s: output a.m (Int64): the value "
                               "-9007199254740992 has magnitude >= 2^53")
    assert err.time == pytest.approx(H, abs=1e-15)
    assert [int(v) for v in res.values[:, 0]] == [-B53 + 2, -B53 + 1]


@pytest.mark.parametrize("loop,flag", LOOPS)
def test_negative_int32_into_uint64_is_refused(counter, loop, flag, monkeypatch):
    res, err, _ = run(pair(counter, "a.neg", {"k0": -1}), flag, monkeypatch)
    msg = str(err)
    assert "\n" not in msg
    # the initialisation exchange already carries a.neg(0) = -1 (docs/cosim.md, Initialisation): no row yet
    assert msg == ("instance 'b' failed its step at t = 0 s: in initialisation mode, input b.cnt (UInt64) "
                   "(connection a.neg -> b.cnt): the value -1.0 cannot be set exactly: a negative value into an "
                   "unsigned input; the run stops instead of passing a wrong value")
    assert res.values.shape == (0, 2)


@pytest.mark.parametrize("loop,flag", LOOPS)
def test_a_count_turning_negative_is_refused_at_its_step(counter, loop, flag, monkeypatch):
    # m = 2, 1, 0, -1 after steps 0..2; Jacobi sets b.cnt = -1 at step 3 (t = 3 ms)
    res, err, _ = run(pair(counter, "a.m", {"m0": 2}), flag, monkeypatch)
    assert err.instance == "b" and err.variable == "cnt" and err.time == pytest.approx(3 * H, abs=1e-15)
    assert [int(v) for v in res.values[:, 1]] == [2, 2, 1, 0]   # t = 0: cnt = a.m(0) = m0


@pytest.mark.parametrize("loop,flag", LOOPS)
def test_a_fraction_after_factor_is_refused(counter, loop, flag, monkeypatch):
    res, err, _ = run(pair(counter, "a.n", {"n0": 1000}, factor=0.5), flag, monkeypatch)
    # cnt = 0.5 n: 500 at step 0, 500.5 at step 1
    assert "the value 500.5 cannot be set exactly: not a whole number" in str(err)
    assert err.time == pytest.approx(H, abs=1e-15) and [int(v) for v in res.values[:, 1]] == [500, 500]  # t = 0: 0.5 n0


def test_the_rules_match_exact_integer_arithmetic():
    """bad_input/bad_output against Python's exact int: a float64 fits an integer type iff it is
    a whole number in [lo, hi]; an int64/uint64 is exact in float64 here iff |v| < 2^53."""
    rng = random.Random(5)
    ranges = {np.int8: (-2 ** 7, 2 ** 7 - 1), np.uint8: (0, 2 ** 8 - 1), np.int32: (-2 ** 31, 2 ** 31 - 1),
              np.uint32: (0, 2 ** 32 - 1), np.int64: (-2 ** 63, 2 ** 63 - 1), np.uint64: (0, 2 ** 64 - 1)}
    for dtype, (lo, hi) in ranges.items():
        edges = [lo, hi, lo - 1, hi + 1, 0, -1, 2 ** 53, 2 ** 63, 2 ** 64, -2 ** 63 - 2 ** 11]
        vals = [float(e) for e in edges] + [rng.uniform(-2.0 ** 65, 2.0 ** 65) for _ in range(200)] + \
               [x + 0.5 for x in range(-3, 3)] + [float("nan"), float("inf"), -0.0]
        for v in vals:
            fits = v == v and abs(v) != float("inf") and v.is_integer() and lo <= int(v) <= hi
            assert (exchange.bad_input(np.array([v]), dtype) == -1) == fits, (dtype, v)
    for dtype in (np.int64, np.uint64):
        info = np.iinfo(dtype)
        for v in [0, 1, B53 - 1, B53, B53 + 1, info.max, info.min, -B53 + 1, -B53]:
            if info.min <= v <= info.max:
                assert (exchange.bad_output(np.array([v], dtype=dtype)) == -1) == (abs(v) < B53), (dtype, v)
