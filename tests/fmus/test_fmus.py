"""Every FMU of the catalog, FMI 2.0 and 3.0, through fmpy: validation, the scripted
reference to 1e-12, closed-form check values (errors: test_fmus_errors.py; instances,
state and reset: test_fmus_state.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance, run_scripted
from wmr_fmu.fmi.reference import read_reference

NAMES = list(catalog.definition_files())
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
    _, ref = read_reference(d, fmi)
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
    """docs/models.md §3: r = L = 1, omega_L = 1, omega_R = 2 rad/s, one step of 1 s from zero."""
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
