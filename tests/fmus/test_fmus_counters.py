"""Wide encoder counters through fmpy (docs/fmus_counters.md): FMI 3 UInt64 inputs, FMI 2 Integer
(32 bits, signed readings) and the FMI 2 ``wide_counters`` build (Real, whole counts below 2^53),
in the Python and the native backend; readings around 2^31, 2^32, 2^53 and a 64-bit wrap, against
the closed-form arc of DiffDriveOdometry (constant count rates: a circle, exact integrator)."""

from __future__ import annotations

import math
import pytest

from wmr_fmu import catalog
from wmr_fmu.fmi.definition import wide_counters
from wmr_fmu.fmi.host import Instance

NAME = "DiffDriveOdometry"
R, L, CPR = 0.05, 0.3, 1000
VARIANTS = ("fmi3", "fmi2", "fmi2wide")
ERROR = 3


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """{(backend, variant): path} of DiffDriveOdometry built in a temporary folder."""
    from wmr_fmu.fmi.package import build_fmu
    from wmr_fmu.native.build import build_one

    out = tmp_path_factory.mktemp("counters")
    d = catalog.get(NAME)
    defs = {"fmi3": (d, 3), "fmi2": (d, 2), "fmi2wide": (wide_counters(d), 2)}
    paths = {}
    for variant, (defn, fmi) in defs.items():
        paths["python", variant] = build_fmu(defn, fmi, out / "python" / variant / f"{NAME}.fmu")
        paths["native", variant] = build_one(NAME, fmi, out / "native" / variant, defn=defn, force=True,
                                             platforms="linux64")
    return paths


def as_host_value(n, variant):
    """The reading n (an unbounded integer count) as the host passes it."""
    if variant == "fmi2":
        return ((n + 2 ** 31) % 2 ** 32) - 2 ** 31     # a 32-bit signed Integer
    if variant == "fmi2wide":
        return float(n)
    return n % 2 ** 64


def closed_form(dn_l, dn_r):
    """Pose after the wheels turned dn_l, dn_r counts at constant rates (exact integrator)."""
    sl, sr = (R * 2 * math.pi * dn / CPR for dn in (dn_l, dn_r))
    s, phi = (sl + sr) / 2, (sr - sl) / L
    if phi == 0:
        return s, 0.0, 0.0
    rho = s / phi
    return rho * math.sin(phi), rho * (1 - math.cos(phi)), phi


def drive(path, variant, n0, steps, bits, rate=(300, 420), h=0.1):
    """Poses after each step, from readings n0 + k*rate (unbounded integers)."""
    i = Instance(path)
    try:
        start = {"count_L": as_host_value(n0[0], variant), "count_R": as_host_value(n0[1], variant)}
        i.initialize({"r": R, "L": L, "cpr": CPR, "bits": bits}, start)
        out = []
        for k in range(steps + 1):
            i.set(count_L=as_host_value(n0[0] + k * rate[0], variant),
                  count_R=as_host_value(n0[1] + k * rate[1], variant))
            i.step(k * h, h)
            out.append(i.get("x", "y", "phi"))
        return out
    except Exception as e:
        raise AssertionError(f"{path}: {e}: {i.messages}") from e
    finally:
        i.close()


# readings that start below and end above a power of two (or, bits=64, wrap past 2^64)
CROSSINGS = {
    "fmi3": [(2 ** 31 - 2000, 64), (2 ** 32 - 2000, 64), (2 ** 53 - 2000, 64), (2 ** 64 - 2000, 64),
             (2 ** 32 - 2000, 32)],
    "fmi2": [(2 ** 31 - 2000, 32), (2 ** 32 - 2000, 32), (2 ** 53 - 2000, 64)],
    "fmi2wide": [(2 ** 31 - 2000, 64), (2 ** 32 - 2000, 64), (2 ** 53 - 6000, 64), (-(2 ** 53) + 10, 64)],
}


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("variant", VARIANTS)
def test_readings_across_powers_of_two_give_the_closed_form_arc(fmus, backend, variant):
    steps = 12
    for n, bits in CROSSINGS[variant]:
        got = drive(fmus[backend, variant], variant, (n, n + 7), steps, bits)
        for k, pose in enumerate(got):
            want = closed_form(300 * k, 420 * k)  # the first step latches n0: k increments after step k
            assert pose == pytest.approx(want, rel=1e-12, abs=1e-12), (n, bits, k)
        assert got[-1][0] > 0.5  # it moved: 11 increments of ~0.1 m


@pytest.mark.parametrize("backend", ["python", "native"])
def test_64_bit_counter_unwraps_backwards_through_zero(fmus, backend):
    got = drive(fmus[backend, "fmi3"], "fmi3", (500, 500), 6, 64, rate=(-200, -200))
    assert [p[0] for p in got] == pytest.approx([closed_form(-200 * k, -200 * k)[0] for k in range(7)], rel=1e-12)
    assert got[-1][0] < 0  # reversed, not 2^64 counts forward


def test_fmi2_integer_counters_wrap_where_the_wide_ones_do_not(fmus):
    # bits=64 with 32-bit Integer readings: the host wraps the reading at 2^31, so the odometry sees
    # a jump of -2^32 counts; the wide build carries the reading exactly
    n = 2 ** 31 - 700
    narrow = drive(fmus["native", "fmi2"], "fmi2", (n, n), 3, 64, rate=(300, 300))
    wide = drive(fmus["native", "fmi2wide"], "fmi2wide", (n, n), 3, 64, rate=(300, 300))
    assert wide[-1][0] == pytest.approx(closed_form(900, 900)[0], rel=1e-12)
    assert narrow[-1][0] < -1e6


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("bad", [2.0 ** 53, -(2.0 ** 53), 1.5, 2.0 ** 60])
def test_wide_counter_that_is_not_exact_is_refused_naming_the_input(fmus, backend, bad):
    i = Instance(fmus[backend, "fmi2wide"])
    try:
        i.initialize({"bits": 64}, {"count_L": 0.0, "count_R": 0.0})
        i.step(0.0, 0.1)
        i.set(count_R=bad)
        with pytest.raises(Exception, match="DoStep"):
            i.step(0.1, 0.1)
        msgs = [m for s, m in i.messages if s == ERROR]
        want = (f"input count_R must be a whole number of counts of magnitude below 2^53 "
                f"(an FMI 2 wide counter is a Real, exact only there), got ")
        # the Python FMU's messages start with the model name, the native FMU's do not
        assert any(m.removeprefix(f"{NAME}: ").startswith(want) and float(m.split("got ")[-1]) == bad
                   for m in msgs), i.messages
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("variant", VARIANTS)
def test_fmpy_validate(fmus, backend, variant):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus[backend, variant])) == []


def test_model_descriptions_declare_the_counter_types(fmus):
    from fmpy import read_model_description

    types = {key: {v.name: v.type for v in read_model_description(str(p)).modelVariables}["count_L"]
             for key, p in fmus.items()}
    assert types == {("python", "fmi3"): "UInt64", ("native", "fmi3"): "UInt64",
                     ("python", "fmi2"): "Integer", ("native", "fmi2"): "Integer",
                     ("python", "fmi2wide"): "Real", ("native", "fmi2wide"): "Real"}


COUNTER_FMUS = sorted(n for n, d in catalog.catalog().items()
                      if any(v.type == "UInt64" and v.causality == "input" for v in d.variables))


def test_every_odometry_fmu_takes_counters():
    assert COUNTER_FMUS == sorted(n for n in catalog.catalog() if n.endswith("Odometry"))
    assert len(COUNTER_FMUS) == 8


@pytest.fixture(scope="module")
def native_counter_fmus():
    from wmr_fmu.native.build import build_native

    return {(p.stem, int(p.parent.name[-1])): p for p in build_native(COUNTER_FMUS, (2, 3))}


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", COUNTER_FMUS)
def test_fmpy_validate_every_counter_fmu(built_fmus, native_counter_fmus, name, fmi):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for path in (built_fmus[name, fmi], native_counter_fmus[name, fmi]):
        assert validate_fmu(str(path)) == [], path
        counts = [v for v in read_model_description(str(path)).modelVariables if v.name.startswith("count")]
        assert counts and {v.type for v in counts} == {"UInt64" if fmi == 3 else "Integer"}, path
        bits = next(v for v in read_model_description(str(path)).modelVariables if v.name == "bits")
        assert (bits.min, bits.max) == ("2", "64") or (int(bits.min), int(bits.max)) == (2, 64), path


@pytest.fixture(scope="module")
def native_encoder():
    from wmr_fmu.native.build import build_native

    return {int(p.parent.name[-1]): p for p in build_native(["WheelEncoder"], (2, 3))}


@pytest.mark.parametrize("fmi", (2, 3))
def test_wheel_encoder_count_is_a_counter_register(built_fmus, native_encoder, fmi):
    """FMI 3: the count modulo 2^bits as a UInt64; FMI 2: its signed reading as an Integer, both
    backends; fmpy validates both; the only counter output of the catalog is the encoder's."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert [n for n, d in catalog.catalog().items()
            if any(v.type == "UInt64" and v.causality == "output" for v in d.variables)] == ["WheelEncoder"]
    cpr, bits = 4096, 12
    thetas = [0.0, 1.0, -0.001, -7.5, 2 * math.pi * 2047.5 / cpr, 2 * math.pi * 2048.5 / cpr, 2 * math.pi * -2049.5 / cpr,
              2 * math.pi * 123456.25 / cpr]
    for path in (built_fmus["WheelEncoder", fmi], native_encoder[fmi]):
        assert validate_fmu(str(path)) == [], path
        (count,) = [v for v in read_model_description(str(path)).modelVariables if v.name == "count"]
        assert count.type == ("UInt64" if fmi == 3 else "Integer") and count.causality == "output", path
        for theta in thetas:
            n = math.floor(cpr * theta / (2 * math.pi))
            want = n % 2 ** bits if fmi == 3 else (n + 2 ** (bits - 1)) % 2 ** bits - 2 ** (bits - 1)
            i = Instance(path)
            try:
                i.initialize({"cpr": cpr, "bits": bits}, {"theta": theta})
                i.step(0.0, 0.1)
                assert i.get("count") == [want], (path, theta)
            finally:
                i.close()


def test_wide_counters_make_the_wheel_encoder_count_a_real_signed_reading(tmp_path):
    """FMI 2 wide_counters: count is a Real holding the signed reading, both backends."""
    from fmpy import read_model_description
    from wmr_fmu.fmi.package import build_fmu
    from wmr_fmu.native.build import build_one

    d = wide_counters(catalog.get("WheelEncoder"))
    paths = [build_fmu(d, 2, tmp_path / "python" / "WheelEncoder.fmu"),
             build_one("WheelEncoder", 2, tmp_path / "native", defn=d, force=True, platforms="linux64")]
    cpr, bits = 4096, 12
    for path in paths:
        (count,) = [v for v in read_model_description(str(path)).modelVariables if v.name == "count"]
        assert count.type == "Real", path
        for theta in (-0.001, 2 * math.pi * 2048.5 / cpr, 1.0):
            n = math.floor(cpr * theta / (2 * math.pi))
            i = Instance(path)
            try:
                i.initialize({"cpr": cpr, "bits": bits}, {"theta": theta})
                i.step(0.0, 0.1)
                assert i.get("count") == [float((n + 2 ** (bits - 1)) % 2 ** bits - 2 ** (bits - 1))], (path, theta)
            finally:
                i.close()
