"""The bound declaration of a Variable (docs/constraints.md): what it accepts, what it refuses
when a definition is loaded, and the modelDescription min/max it gives."""

from __future__ import annotations

import math
import re

import pytest
from lxml import etree

from wmr_fmu import catalog
from wmr_fmu.fmi.definition import Variable, enum_parameter, int_parameter, parameter
from wmr_fmu.fmi.xml import model_description
from wmr_fmu.native import build


@pytest.mark.parametrize("kw,message", [
    (dict(gt=0.0, ge=0.0), "give gt= or ge=, not both"),
    (dict(lt=1.0, le=1.0), "give lt= or le=, not both"),
    (dict(gt=0.0, min=1.0), "min=1.0 contradicts gt=0.0"),
    (dict(gt=math.inf), "bound gt=inf must be a finite number"),
    (dict(ge=2.0, le=1.0), "the declared bounds leave no value (in [2.0, 1.0])"),
    (dict(gt=1.0, lt=1.0), "the declared bounds leave no value (in (1.0, 1.0))"),
    (dict(gt=0.5), "the start value breaks the declared bounds: r must be in (0.5, inf], got 0.5"),
])
def test_a_bad_declaration_is_refused_naming_the_variable(kw, message):
    with pytest.raises(ValueError, match=f"^variable r: .*{re.escape(message)}$"):
        parameter("r", 0.5, "m", "wheel radius", **kw)


def test_integer_and_enumeration_declarations():
    assert int_parameter("cpr", 4, "counts", gt=0).min == 1
    assert int_parameter("n", 4, "count", lt=10).max == 9
    with pytest.raises(ValueError, match="bound min=1.5 must be a finite integer"):
        int_parameter("n", 4, "count", min=1.5)
    with pytest.raises(ValueError, match="an Integer is always finite"):
        int_parameter("n", 4, "count", finite=True)
    with pytest.raises(ValueError, match=r"variable e: a Enumeration takes no bounds, got \['min'\]"):
        Variable("e", "parameter", type="Enumeration", description="d", start="a", items=("a", "b"),
                 enum_type="E", min=1)
    e = enum_parameter("e", ("a", "b"), "a", "E", "choice")
    assert e.bound_text() == "one of 1=a, 2=b"


def test_a_real_is_finite_unless_declared_otherwise():
    p = parameter("x0", 0.0, "m", "start x")
    with pytest.raises(ValueError, match=r"^x0 must be finite, got nan$"):
        p.check(math.nan)
    q = parameter("u_max", 1.0, "V", "limit", gt=0.0, finite=False)
    q.check(math.inf)
    with pytest.raises(ValueError, match=r"^u_max must be > 0, got nan$"):
        q.check(math.nan)


@pytest.mark.parametrize("fmi", (2, 3))
def test_open_bounds_are_written_as_the_fmi_min_and_max(fmi):
    d = catalog.get("Ackermann")
    root = etree.fromstring(model_description(d, build._skeleton("Ackermann", d, fmi, "{t}"), fmi))
    el = root.find(".//*[@name='alpha_max']")
    el = el if fmi == 3 else el[0]
    assert (el.get("min"), el.get("max")) == ("0.0", repr(math.pi / 2))
    r = root.find(".//*[@name='r']")
    assert (r if fmi == 3 else r[0]).get("min") == "0.0" and (r if fmi == 3 else r[0]).get("max") is None


START_POSE = [(n, p.name) for n in catalog.definition_files() for p in catalog.get(n).parameters
              if p.name in ("x0", "y0", "phi0")]


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name,param", START_POSE)
def test_the_python_fmus_refuse_a_non_finite_start_pose(built_fmus, name, param, fmi):
    """Issue: a NaN/inf start pose gave NaN outputs with status OK; now Error at exitInitializationMode."""
    from fmpy.fmi1 import FMICallException

    from wmr_fmu.fmi import shim
    from wmr_fmu.fmi.host import Instance

    bad = math.nan if param != "y0" else -math.inf
    i = Instance(built_fmus[name, fmi])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode") as e:
            i.initialize({param: bad})
        assert e.value.status == (3 if shim.fingerprint(2) != "no shim" else 4)
        assert (3, f"{name}: {param} must be finite, got {bad!r}") in i.messages
    finally:
        i.close(terminate=False)
