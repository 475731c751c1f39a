"""Native FMUs: outputs that become non-finite from extreme but accepted values are an Error
naming the output (fmus/_native/layer_core.h, core_check_outputs), at the end of
initialisation, after a step and at a getter after an input changed; the instance is then in
the error state until reset. The reference for which output overflows is the pure-Python
model (numpy with floating-point errors ignored), the same equations as the C model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance
from wmr_fmu.native import build

ERROR = 3
GOOD = {"r": 0.1, "L": 0.4}
TOO_EXTREME = ": the parameters or inputs are too extreme for the model"


@pytest.fixture(scope="module")
def diffdrive():
    paths = build.build_native(["DiffDrive"], (2, 3))
    return {int(p.parent.name[-1]): p for p in paths}


def _first_non_finite(params, inputs, step=None):
    d = catalog.get("DiffDrive")
    p = {**d.defaults(), **params}
    a = d.adapter()
    u = {**{v.name: p[v.name] for v in d.inputs}, **inputs}
    with np.errstate(all="ignore"):
        a.setup({v.name: p[v.name] for v in d.parameters})
        y = a.outputs(u) if step is None else a.do_step(0.0, step[0], {**u, **step[1]})
    bad = [(v.name, y[v.name]) for v in d.outputs if not math.isfinite(y[v.name])]
    return bad[0] if bad else None


def _c(value):
    return "inf" if value > 0 else "-inf"        # printf %g of ±inf


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("params,inputs", [
    ({"r": 1e308}, {"omega_L": 2.0, "omega_R": 2.0}),            # v = r (wL + wR)/2
    ({"L": 5e-324}, {"omega_L": 1.0, "omega_R": 2.0}),           # omega = r (wR - wL)/L
])
def test_non_finite_output_at_initialisation_is_an_error_naming_it(diffdrive, fmi, params, inputs):
    name, value = _first_non_finite(params, inputs)
    i = Instance(diffdrive[fmi])
    try:
        with pytest.raises(FMICallException) as e:
            i.initialize(params, inputs)
        assert e.value.status == ERROR
        assert (ERROR, f"output {name} is not finite ({_c(value)}) at t=0{TOO_EXTREME}") in i.messages, i.messages
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_non_finite_output_after_a_step_is_an_error_and_the_instance_stops(diffdrive, fmi):
    params, u0, h = {"r": 1e308}, {"omega_L": 0.5, "omega_R": 0.5}, 4.0   # x = v h = 2e308
    assert _first_non_finite(params, u0) is None
    name, value = _first_non_finite(params, u0, (h, {}))
    i = Instance(diffdrive[fmi])
    try:
        i.initialize(params, u0)
        with pytest.raises(FMICallException) as e:
            i.step(0.0, h)
        assert e.value.status == ERROR
        assert (ERROR, f"output {name} is not finite ({_c(value)}) at t=4{TOO_EXTREME}") in i.messages, i.messages
        with pytest.raises(FMICallException):     # the error state: no value with status OK
            i.get(name)
        i.fmu.reset()
        i.initialize(GOOD, {"omega_L": 1.0, "omega_R": 3.0})
        i.step(0.0, 0.5)
        assert i.get("phi")[0] == pytest.approx(0.5 * 0.1 * 2.0 / 0.4, abs=1e-15)   # docs/models.md §3
    finally:
        i.close(terminate=False)


@pytest.mark.parametrize("fmi", (2, 3))
def test_non_finite_feedthrough_output_is_an_error_at_get(diffdrive, fmi):
    u = {"omega_L": -1e308, "omega_R": 1e308}
    name, value = _first_non_finite({**GOOD, "integrator": "euler"}, u)
    i = Instance(diffdrive[fmi])
    try:
        i.initialize({**GOOD, "integrator": "euler"}, {"omega_L": 1.0, "omega_R": 1.0})
        i.set(**u)
        with pytest.raises(FMICallException) as e:
            i.get(name)
        assert e.value.status == ERROR
        assert (ERROR, f"output {name} is not finite ({_c(value)}) at t=0{TOO_EXTREME}") in i.messages, i.messages
        assert i.get("x", "y", "phi") == [0.0, 0.0, 0.0]   # the finite outputs still read with OK
        i.set(omega_L=1.0, omega_R=3.0)
        assert i.get("omega")[0] == pytest.approx(0.1 * 2.0 / 0.4, abs=1e-15)
    finally:
        i.close(terminate=False)
