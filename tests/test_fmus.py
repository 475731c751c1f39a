"""Every FMU of the catalog, FMI 2.0 and 3.0, through fmpy: validation, the scripted
reference to 1e-12, closed-form check values, errors (instances, state and reset:
test_fmus_state.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance, run_scripted
from wmr_fmu.fmi.reference import read_reference

NAMES = list(catalog.definition_files())
# status the host sees (measured): pythonfmu turns a Python exception into fmi2Fatal/fmi3Fatal;
# pythonfmu3 passes a do_step result's status through, so FMI 3 doStep gives a clean fmi3Error
FATAL, ERROR = 4, 3
STEP_STATUS = {2: FATAL, 3: ERROR}
BOTH = [(n, v) for n in NAMES for v in (2, 3)]


@pytest.mark.parametrize("name,fmi", BOTH)
def test_fmpy_validate_reports_no_problem(built_fmus, name, fmi):
    assert validate_fmu(str(built_fmus[name, fmi])) == []


@pytest.mark.parametrize("name", NAMES)
def test_reference_csv_is_the_current_python_model(name):
    d = catalog.get(name)
    cols, ref = read_reference(d)
    assert cols == d.columns()
    np.testing.assert_allclose(np.array(d.run(), dtype=float), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name,fmi", BOTH)
def test_fmu_matches_python_model_on_scripted_inputs(built_fmus, name, fmi):
    d = catalog.get(name)
    _, ref = read_reference(d)
    got = np.array(run_scripted(built_fmus[name, fmi], d), dtype=float)
    assert got.shape == np.shape(ref)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("method,expected", [
    ("exact", (1.26221, 0.68955, 1.0)),
    ("rk2", (1.31637, 0.71914, 1.0)),
    ("euler", (1.5, 0.0, 1.0)),
])
def test_diffdrive_fmu_models_md_check_values(built_fmus, fmi, method, expected):
    """MODELS.md §3: r = L = 1, omega_L = 1, omega_R = 2 rad/s, one step of 1 s from zero."""
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize({"r": 1.0, "L": 1.0, "integrator": method}, {"omega_L": 1.0, "omega_R": 2.0})
        assert i.get("v", "omega") == [1.5, 1.0]
        i.step(0.0, 1.0)
        np.testing.assert_allclose(i.get("x", "y", "phi"), expected, atol=5e-6)
    finally:
        i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_diffdrive_fmu_closed_form_circle_with_start_pose(built_fmus, fmi):
    """Constant wheel speeds: the exact integrator lands on the arc of radius v/omega."""
    r, L, wl, wr, x0, y0, phi0 = 0.1, 0.4, 3.0, 5.0, 1.0, -2.0, 0.7
    v, w = r * (wl + wr) / 2, r * (wr - wl) / L
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize({"r": r, "L": L, "x0": x0, "y0": y0, "phi0": phi0}, {"omega_L": wl, "omega_R": wr})
        t = 0.0
        for h in (0.3, 0.01, 1.7, 0.25):
            i.step(t, h)
            t += h
        R = v / w
        phi = phi0 + w * t
        np.testing.assert_allclose(i.get("x", "y", "phi"),
                                   [x0 + R * (math.sin(phi) - math.sin(phi0)),
                                    y0 - R * (math.cos(phi) - math.cos(phi0)), phi], rtol=0, atol=1e-13)
    finally:
        i.close()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("param,value,message", [
    ("r", -1.0, "r must be > 0, got -1.0"),
    ("L", 0.0, "L must be > 0, got 0.0"),
    ("integrator", 7, "integrator must be one of 1=euler, 2=rk2, 3=exact, got 7"),
])
def test_bad_parameter_is_refused_at_exit_initialization(built_fmus, fmi, param, value, message):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode") as e:
            i.initialize({param: value})
        assert e.value.status == FATAL
        assert (3, f"DiffDrive: {message}") in i.messages
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_gives_error_status_and_message_not_nan(built_fmus, fmi, bad):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize({}, {"omega_L": 1.0, "omega_R": 1.0})
        i.step(0.0, 0.1)
        before = i.get("x", "y", "phi")
        i.set(omega_R=bad)
        with pytest.raises(FMICallException, match="DoStep") as e:
            i.step(0.1, 0.1)
        assert e.value.status == STEP_STATUS[fmi]
        assert (3, f"DiffDrive: input omega_R is not finite ({bad!r}) at t=0.1") in i.messages
        assert i.get("x", "y", "phi") == before
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_non_positive_step_is_refused(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize()
        with pytest.raises(FMICallException) as e:
            i.step(0.0, 0.0)
        assert e.value.status == STEP_STATUS[fmi]
        assert (3, "DiffDrive: step size must be finite and > 0, got 0.0") in i.messages
    finally:
        i.close(terminate=False)


def _bounded_parameters():
    out = []
    for name in NAMES:
        for p in catalog.get(name).parameters:
            if p.type in ("Real", "Integer") and p.min is not None:
                out.append((name, p.name, p.min - 1 if p.type == "Integer" else p.min - 1.0))
    return out


@pytest.mark.parametrize("name,param,value", _bounded_parameters())
def test_every_declared_lower_bound_is_enforced_by_the_model(built_fmus, name, param, value):
    """A value below a parameter's declared min fails initialisation with a message naming it (FMI 2)."""
    i = Instance(built_fmus[name, 2])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode"):
            i.initialize({param: value})
        assert any(s == ERROR and m.startswith(f"{name}: {param} must") for s, m in i.messages), i.messages
    finally:
        i.close(terminate=False)
