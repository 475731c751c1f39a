"""WheelEncoder: count = floor(cpr theta / 2 pi) wrapped to a bits-wide signed counter (MODELS.md §11, §4)."""

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, input_, int_output, int_parameter, piecewise
from wmr_fmu.models.sensors import WheelEncoder


class Adapter(_Adapter):
    def build(self, p):
        self.model = WheelEncoder(cpr=p["cpr"], bits=p["bits"], signed=True)
        return {}

    def advance(self, t, h, u):
        pass

    def compute_outputs(self, u):
        return {"count": int(self.model.count(u["theta"]))}


DEFINITION = Definition(
    name="WheelEncoder",
    description="Incremental wheel encoder with a wrapping two's-complement counter (MODELS.md §11)",
    variables=[
        int_parameter("cpr", 1024, "counts per wheel revolution", min=1),
        int_parameter("bits", 16, "counter width (2..32, a signed FMI Integer)", min=2, max=32),
        input_("theta", 0.0, "rad", "wheel angle"),
        int_output("count", "counter reading, wraps at 2^(bits-1)", depends=("theta",)),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"theta": 0.0}), (0.3, {"theta": 1.0}), (1.0, {"theta": 250.0}),
                     (2.0, {"theta": 421.7}), (3.0, {"theta": -7.5})),
    cases=(
        dict(bits=8, cpr=4096),
        dict(bits=32, cpr=1),
        dict(bits=2, cpr=7),
    ),
)
