"""Buggy: x' = k*u, y = x, with planted bugs, to tell refused values from bugs in the status tests.

- k < 0 is refused like in the catalog models (ValueError naming k): status Error;
- k == 13 makes setup raise a TypeError, u > 100 makes a step raise a RuntimeError: not
  refusals but unexpected exceptions, which stay Fatal.
"""

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, input_, output, parameter


class Adapter(_Adapter):
    def build(self, p):
        if p["k"] < 0.0:
            raise ValueError(f"k must be >= 0, got {p['k']!r}")
        if p["k"] == 13.0:
            raise TypeError("planted bug in setup (k == 13)")
        return {"x": 0.0}

    def compute_outputs(self, inputs):
        return {"y": self.state["x"]}

    def advance(self, t, h, inputs):
        if inputs["u"] > 100.0:
            raise RuntimeError("planted bug in a step (u > 100)")
        self.state["x"] += h * self.params["k"] * inputs["u"]


DEFINITION = Definition(
    name="Buggy",
    description="Integrator x' = k*u with planted bugs (test FMU)",
    variables=[
        parameter("k", 1.0, "1", "gain"),
        input_("u", 0.0, "m/s", "rate"),
        output("y", "m", "integral of k*u"),
    ],
    adapter=Adapter,
)
