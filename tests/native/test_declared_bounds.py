"""Each parameter bound is declared once (docs/constraints.md): for every parameter of every
catalog FMU, a value just outside each declared bound (the bound itself for > and <, the next
float beyond it for >= and <=, nan/inf for a finite Real, min-1/max+1 for an Integer, 0 and n+1
for an Enumeration) is refused by the Python FMU's adapter and by the native FMU
(exitInitializationMode, fmpy) with the same message, and by the model itself; a value just
inside is accepted by all three."""

from __future__ import annotations

import math
import shutil

import pytest
from fmpy import extract
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance
from wmr_fmu.native import build

NAMES = build.native_names()
ERROR = 3

# Where the model alone (wmr_fmu.models, called by the adapter's build) does not refuse a value
# outside the declared bounds with the same message: start values of the state, which the adapter
# copies into the state (the Trajectory's model says "pose0 must be finite"); parameters the
# default drive ignores; DCMotor u_max, which the model allows to be inf; and the encoder counter
# width, which the models allow up to 62/64 bits while the FMU's counts are Int32.
MODEL_DIFFERS = {
    ("*", "x0"), ("*", "y0"), ("*", "phi0"), ("*", "v0"), ("*", "omega0"),
    ("DCMotor", "u_max"), ("TricycleTrailer", "theta_t0"),
    *(("Trajectory", n) for n in ("d", "l", "alpha_max", "l_x", "l_y", "R_b", "theta_0", "B", "chi", "x_v")),
    ("*", "bits"),
}


def _model_differs(name, param):
    return (name, param) in MODEL_DIFFERS or ("*", param) in MODEL_DIFFERS


def _values(p):
    """(outside, inside) raw FMI values around the declared bounds of parameter p; inside an open
    bound by 1e-9 relative (the next float, 5e-324 for > 0, overflows 1/r in the models)."""
    out, ins = [], []
    if p.type == "Real":
        if p.finite:
            out += [math.nan, math.inf, -math.inf]
        for b, beyond, opened in ((p.gt, -math.inf, True), (p.ge, -math.inf, False),
                                  (p.lt, math.inf, True), (p.le, math.inf, False)):
            if b is not None:
                out.append(b if opened else math.nextafter(b, beyond))
                ins.append(b - math.copysign(1e-9 * max(1.0, abs(b)), beyond) if opened else b)
    elif p.type == "Integer":
        for b, d in ((p.min, -1), (p.max, 1)):
            if b is not None:
                out.append(b + d)
                ins.append(b)
    elif p.type == "Enumeration":
        out += [0, len(p.items) + 1]
        ins += [1, len(p.items)]
    return out, ins


def _cases(kind):
    return [pytest.param(name, p.name, v, id=f"{name}-{p.name}-{v!r}")
            for name in NAMES for p in catalog.get(name).parameters for v in _values(p)[kind == "inside"]]


def _python(name, param, raw):
    """(message or None from the adapter's setup, message or None from the model alone), as the
    slave does it: FMI values to adapter values (an enumeration index out of range is refused
    there), then setup; the model alone is the adapter's build."""
    d = catalog.get(name)
    raws = {v.name: v.to_raw(v.start) for v in d.parameters}
    raws[param] = raw
    res = []
    for run in ("setup", "build"):
        try:
            params = {v.name: v.to_value(raws[v.name]) for v in d.parameters}
            getattr(d.adapter(), run)(params)
            res.append(None)
        except ValueError as e:
            res.append(str(e))
    return res


@pytest.fixture(scope="module")
def native():
    paths = build.build_native(NAMES, (2, 3))
    dirs = {(p.stem, int(p.parent.name[-1])): (p, extract(str(p))) for p in paths}
    yield dirs
    for _, d in dirs.values():
        shutil.rmtree(d, ignore_errors=True)


def _native(native, name, fmi, param, raw):
    """The error message of the native FMU's exitInitializationMode, None if it succeeded."""
    path, unzipped = native[name, fmi]
    i = Instance(path, unzip_dir=unzipped)
    try:
        try:
            i.initialize({param: raw})
        except FMICallException:
            errors = [m for s, m in i.messages if s == ERROR]
            assert len(errors) == 1, i.messages
            return errors[0]
        assert not [m for s, m in i.messages if s >= ERROR], i.messages
        return None
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("name,param,raw", _cases("outside"))
def test_a_value_just_outside_a_declared_bound_is_refused_alike(native, name, param, raw):
    by_setup, by_model = _python(name, param, raw)
    assert by_setup is not None and by_setup.startswith(f"{param} must be "), by_setup
    assert by_setup.endswith(f", got {raw!r}") or by_setup.endswith(f", got {float(raw)!r}"), by_setup
    for fmi in (2, 3):
        assert _native(native, name, fmi, param, raw) == by_setup
    if not _model_differs(name, param):
        assert by_model == by_setup


@pytest.mark.parametrize("name,param,raw", _cases("inside"))
def test_a_value_just_inside_the_declared_bounds_is_accepted(native, name, param, raw):
    assert _python(name, param, raw) == [None, None]
    for fmi in (2, 3):
        assert _native(native, name, fmi, param, raw) is None


def test_the_bounds_named_in_the_task_are_declared_as_the_models_check_them():
    """Spot checks against the models' own _checks calls (docs/models.md)."""
    d = catalog.get("DCMotor").by_name
    assert (d["R_a"].gt, d["L_a"].ge, d["eta"].gt, d["eta"].le, d["u_max"].gt) == (0.0, 0.0, 0.0, 1.0, 0.0)
    a = catalog.get("Ackermann").by_name["alpha_max"]
    assert (a.gt, a.lt, a.min, a.max) == (0.0, math.pi / 2, 0.0, math.pi / 2)
    assert catalog.get("Tracked").by_name["chi"].bound_text() == "in [1.0, inf]"
    assert catalog.get("WheelEncoder").by_name["bits"].bound_text() == "in 2..32"
    assert catalog.get("DiffDriveOdometry").by_name["cpr"].bound_text() == "> 0"
    for name in NAMES:
        for p in catalog.get(name).parameters:
            assert p.finite is (p.type == "Real" or None), (name, p.name)


def test_every_catalog_fmu_has_a_native_implementation():
    """Otherwise the refusals above would not cover the catalog."""
    assert NAMES == list(catalog.definition_files())


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_native_message_prints_the_value_as_pythons_repr(native, fmi):
    """param_check.h's wmr_repr: shortest round-trip digits, positional for 1e-4 <= |x| < 1e16."""
    for x in (-0.0, -1e-4, -1e-5, -0.1, -1 / 3, -2 / 3, -1234.5, -1e15, -9999999999999998.0, -1e16,
              -123456789012345680.0, -1e22, -1.7976931348623157e308, -2.5e-310, -5e-324, -1.5e-7, -100.0):
        assert _native(native, "DiffDrive", fmi, "r", x) == f"r must be > 0, got {x!r}"


def test_every_listed_model_difference_is_real():
    """MODEL_DIFFERS hides nothing: each entry names a parameter whose model check does differ."""
    differ = set()
    for name in NAMES:
        for p in catalog.get(name).parameters:
            if any(len(set(_python(name, p.name, raw))) > 1 for raw in _values(p)[0]):
                differ |= {(name, p.name), ("*", p.name)}
    assert MODEL_DIFFERS <= differ, MODEL_DIFFERS - differ
