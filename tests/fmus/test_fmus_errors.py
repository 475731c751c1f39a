"""Error statuses and messages as a host (fmpy) sees them: bad parameters at the end of
initialisation, non-finite inputs and bad step sizes at doStep, for DiffDrive in detail and
for every FMU of the catalog; what a host can do after the error; and that an unexpected
exception in a model (a bug, tests/fmus_for_tests/Buggy) still gives Fatal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.fmi import shim
from wmr_fmu.fmi.host import Instance

NAMES = list(catalog.definition_files())
BOTH = [(n, v) for n in NAMES for v in (2, 3)]
FATAL, ERROR = 4, 3
# pythonfmu turns every Python exception into Fatal; the status shim in the FMU binary returns
# Error when the model refused a value in that call. Without a C compiler there is no shim: then
# a refused parameter is Fatal, and a refused step too in FMI 2 (pythonfmu3 passes a step
# result's status through)
HAS_SHIM = shim.fingerprint(2) != "no shim"
REFUSED = {2: ERROR if HAS_SHIM else FATAL, 3: ERROR if HAS_SHIM else FATAL}
STEP_REFUSED = {2: ERROR if HAS_SHIM else FATAL, 3: ERROR}
FOLLOW_UP = "Fatal py exception encountered"


def _model(params, sched):
    """Rows of outputs of the Python model of DiffDrive after each step of ``sched``."""
    d = catalog.get("DiffDrive")
    rows = np.array(d.run(params, schedule=sched), dtype=float)
    return rows[1:, 1 + len(d.inputs):]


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
        assert e.value.status == REFUSED[fmi]
        assert (ERROR, f"DiffDrive: {message}") in i.messages
        if HAS_SHIM:  # pythonfmu's Fatal follow-up message is dropped with the status
            assert not [m for s, m in i.messages if s == FATAL or FOLLOW_UP in m], i.messages
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_after_a_refused_parameter_reset_and_good_parameters_give_the_model(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        with pytest.raises(FMICallException) as e:
            i.initialize({"r": -1.0})
        assert e.value.status == REFUSED[fmi]
        i.fmu.reset()
        i.initialize({"r": 0.1, "L": 0.4}, {"omega_L": 1.0, "omega_R": 3.0})
        i.step(0.0, 0.5)
        got = i.get("x", "y", "phi")
        ref = _model({"r": 0.1, "L": 0.4}, [(0.0, 0.5, {"omega_L": 1.0, "omega_R": 3.0})])[0]
        np.testing.assert_allclose(got, ref[[0, 1, 2]], rtol=0, atol=1e-12)
        assert got[2] == pytest.approx(0.5 * 0.1 * (3.0 - 1.0) / 0.4, abs=1e-15)  # docs/models.md §3: phi = h r (wR - wL) / L
    finally:
        i.close()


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
        assert e.value.status == STEP_REFUSED[fmi]
        assert (ERROR, f"DiffDrive: input omega_R is not finite ({bad!r}) at t=0.1") in i.messages
        assert i.get("x", "y", "phi") == before
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_after_a_refused_step_a_finite_input_and_the_same_step_give_the_model(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize({}, {"omega_L": 2.0, "omega_R": 1.0})
        i.step(0.0, 0.1)
        i.set(omega_R=math.nan)
        with pytest.raises(FMICallException) as e:
            i.step(0.1, 0.1)
        assert e.value.status == STEP_REFUSED[fmi]
        i.set(omega_R=4.0)
        i.step(0.1, 0.1)
        i.step(0.2, 0.3)
        got = i.get("x", "y", "phi")
        ref = _model({}, [(0.0, 0.1, {"omega_L": 2.0, "omega_R": 1.0}), (0.1, 0.1, {"omega_L": 2.0, "omega_R": 4.0}),
                          (0.2, 0.3, {"omega_L": 2.0, "omega_R": 4.0})])[-1]
        np.testing.assert_allclose(got, ref[[0, 1, 2]], rtol=0, atol=1e-12)
    finally:
        i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_non_positive_step_is_refused(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize()
        with pytest.raises(FMICallException) as e:
            i.step(0.0, 0.0)
        assert e.value.status == STEP_REFUSED[fmi]
        assert (ERROR, "DiffDrive: step size must be finite and > 0, got 0.0") in i.messages
    finally:
        i.close(terminate=False)


@pytest.mark.skipif(not HAS_SHIM, reason="needs the status shim (a C compiler)")
@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("logging,categories", [(False, None), (True, ["logAll"]), (False, ["logStatusWarning"])])
def test_refusal_is_an_error_whatever_the_host_logs(built_fmus, fmi, logging, categories):
    """The shim sees the refusal even when the host's settings keep the message from the host;
    which messages the host gets follows the library's own rule (pythonfmu 0.7: logging on and
    category listed; pythonfmu3 0.3.4: category listed, whatever loggingOn)."""
    i = Instance(built_fmus["DiffDrive", fmi], logging=logging)
    try:
        if categories is not None:
            i.fmu.setDebugLogging(logging, categories)
        with pytest.raises(FMICallException) as e:
            i.initialize({"L": -1.0})
        assert e.value.status == ERROR
        delivered = fmi == 3 and categories is None
        assert i.messages == ([(ERROR, "DiffDrive: L must be > 0, got -1.0")] if delivered else [])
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
        with pytest.raises(FMICallException, match="ExitInitializationMode") as e:
            i.initialize({param: value})
        assert e.value.status == REFUSED[2]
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
        assert e.value.status == STEP_REFUSED[fmi]
        assert (ERROR, f"{name}: input {u} is not finite (nan) at t=0.0") in i.messages
        i.set(**{u: 0.0})
        assert i.get(*[o.name for o in d.outputs]) == before
    finally:
        i.close(terminate=False)


# --- a bug is not a refusal --------------------------------------------------------------------

@pytest.fixture(scope="module")
def buggy(tmp_path_factory):
    from fmus_for_tests import build_definition_fmu
    d = tmp_path_factory.mktemp("buggy")
    return {v: build_definition_fmu("Buggy", v, d) for v in (2, 3)}


@pytest.mark.parametrize("fmi", (2, 3))
def test_unexpected_exception_at_exit_initialization_stays_fatal(buggy, fmi):
    i = Instance(buggy[fmi])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode") as e:
            i.initialize({"k": 13.0})
        assert e.value.status == FATAL
        assert any(s == FATAL and FOLLOW_UP in m for s, m in i.messages), i.messages
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_unexpected_exception_in_a_step_stays_fatal(buggy, fmi):
    i = Instance(buggy[fmi])
    try:
        i.initialize({"k": 2.0}, {"u": 1.5})
        i.step(0.0, 0.5)
        assert i.get("y") == [1.5]                       # x = k u h
        i.set(u=101.0)
        with pytest.raises(FMICallException, match="DoStep") as e:
            i.step(0.5, 0.5)
        assert e.value.status == FATAL
        assert any(s == FATAL and FOLLOW_UP in m and "RuntimeError" in m for s, m in i.messages), i.messages
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_same_fmu_refuses_a_bad_parameter_with_error(buggy, fmi):
    i = Instance(buggy[fmi])
    try:
        with pytest.raises(FMICallException) as e:
            i.initialize({"k": -1.0})
        assert e.value.status == REFUSED[fmi]
        assert (ERROR, "Buggy: k must be >= 0, got -1.0") in i.messages
    finally:
        i.close(terminate=False)
