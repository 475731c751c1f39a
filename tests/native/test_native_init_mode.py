"""Native FMUs answer getters in initialisation mode (fmus/_native/layer_core.h, core_init_preview):
the outputs exitInitializationMode would give from the current parameters and inputs, checked
against the pure-Python model of the catalog and against the same FMU after exitInitializationMode;
the preview leaves no trace, and invalid parameters make the getter an Error naming them."""

from __future__ import annotations

import pytest
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance
from wmr_fmu.native import build

CASES = {
    "WheelSpeedPI": ({"K_p": 2.0, "z0": 0.5}, {"omega_ref": 3.0, "omega_meas": 1.0}),
    "Trajectory": ({"r": 0.05, "L": 0.3, "size": 1.0, "speed": 0.5}, {}),
    "DCMotor": ({"i0": 1.5, "N": 15.0}, {"u": 6.0, "omega_w": 2.0}),
}


@pytest.fixture(scope="module")
def fmus():
    paths = build.build_native(list(CASES), (2, 3))
    return {(p.stem, int(p.parent.name[-1])): p for p in paths}


def python_outputs(name, params, inputs):
    d = catalog.get(name)
    p = {**d.defaults(), **params}
    a = d.adapter()
    a.setup({v.name: p[v.name] for v in d.parameters})
    y = a.outputs({**{v.name: p[v.name] for v in d.inputs}, **inputs})
    return {v.name: y[v.name] for v in d.outputs}


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", list(CASES))
def test_init_mode_getter_gives_the_outputs_of_exit_initialisation(fmus, name, fmi):
    params, inputs = CASES[name]
    want = python_outputs(name, params, inputs)
    outs = list(want)
    i = Instance(fmus[name, fmi])
    try:
        i.enter_initialization()
        i.set(**params, **inputs)
        during = dict(zip(outs, i.get(*outs)))
        i.fmu.exitInitializationMode()
        after = dict(zip(outs, i.get(*outs)))
    finally:
        i.close()
    assert during == after
    assert during == pytest.approx(want, abs=1e-12, rel=1e-12)
    if name == "WheelSpeedPI":
        assert during["u"] == 2.0 * (3.0 - 1.0) + 0.5     # u = K_p (omega_ref - omega_meas) + z0


@pytest.mark.parametrize("fmi", (2, 3))
def test_init_mode_getter_leaves_no_trace(fmus, fmi):
    """A preview with other inputs, then new inputs: the same outputs and steps as without the preview."""
    path = fmus["DCMotor", fmi]
    params, inputs = CASES["DCMotor"]
    runs = []
    for preview in (False, True):
        i = Instance(path)
        try:
            i.enter_initialization()
            i.set(**params)
            if preview:
                i.set(u=-3.0, omega_w=9.0)
                i.get("tau", "omega_m")
            i.set(**inputs)
            i.fmu.exitInitializationMode()
            row = i.get("tau", "omega_m")
            i.step(0.0, 0.01)
            runs.append(row + i.get("tau", "omega_m", "i"))
        finally:
            i.close()
    assert runs[0] == runs[1]


@pytest.mark.parametrize("fmi", (2, 3))
def test_init_mode_getter_with_invalid_parameters_is_an_error_naming_them(fmus, fmi):
    i = Instance(fmus["WheelSpeedPI", fmi])
    try:
        i.enter_initialization()
        i.set(u_min=5.0, u_max=1.0)
        with pytest.raises(FMICallException):
            i.get("u")
        assert (3, "get in initialization mode: u_min must be < u_max, got u_min=5, u_max=1") in i.messages, \
            i.messages
        i.set(u_min=-12.0, u_max=12.0)       # still in initialisation mode: fixed, and it goes on
        assert i.get("u") == [0.0]
        i.fmu.exitInitializationMode()
    finally:
        i.close()
