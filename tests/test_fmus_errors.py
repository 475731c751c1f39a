"""Error statuses and messages as a host (fmpy) sees them: bad parameters at the end of
initialisation, non-finite inputs and bad step sizes at doStep, for DiffDrive in detail and
for every FMU of the catalog."""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance

NAMES = list(catalog.definition_files())
BOTH = [(n, v) for n in NAMES for v in (2, 3)]
# status the host sees (measured): pythonfmu turns a Python exception into fmi2Fatal/fmi3Fatal;
# pythonfmu3 passes a do_step result's status through, so FMI 3 doStep gives a clean fmi3Error
FATAL, ERROR = 4, 3
STEP_STATUS = {2: FATAL, 3: ERROR}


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


@pytest.mark.parametrize("name,fmi", [(n, v) for n, v in BOTH
                                      if any(i.type == "Real" for i in catalog.get(n).inputs)])
def test_every_fmu_refuses_a_nan_input_at_do_step(built_fmus, name, fmi):
    d = catalog.get(name)
    u = next(i.name for i in d.inputs if i.type == "Real")
    i = Instance(built_fmus[name, fmi])
    try:
        i.initialize()
        before = i.get(*[o.name for o in d.outputs])
        i.set(**{u: math.nan})
        with pytest.raises(FMICallException, match="DoStep") as e:
            i.step(0.0, 0.1)
        assert e.value.status == STEP_STATUS[fmi]
        assert (ERROR, f"{name}: input {u} is not finite (nan) at t=0.0") in i.messages
        i.set(**{u: 0.0})
        assert i.get(*[o.name for o in d.outputs]) == before
    finally:
        i.close(terminate=False)
