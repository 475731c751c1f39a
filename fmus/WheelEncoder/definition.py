"""WheelEncoder: count = floor(cpr theta / 2 pi) in a bits-wide counter register (docs/models.md §11, §4),
with the error model of ``wmr_fmu.models.sensors.WheelEncoder`` (radius bias, slip, missing counts, noise).
The register n mod 2^bits is an FMI 3 UInt64; in FMI 2 its signed reading (docs/fmus_counters.md)."""

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, counter_output, input_, int_parameter, parameter, piecewise
from wmr_fmu.models.sensors import WheelEncoder

_ERRORS = ("radius_bias", "slip_sigma", "slip_gain", "count_noise", "miss_every", "miss_prob")


class Adapter(_Adapter):
    def build(self, p):
        self.model = WheelEncoder(cpr=p["cpr"], bits=p["bits"], signed=False, seed=p["seed"],
                                  **{k: p[k] for k in _ERRORS})
        return {"st": dict(self.model.st, started=0), "rng": self.model.rng.bit_generator.state}

    def advance(self, t, h, u):
        self.model.st = self.state["st"]
        self.model.rng.bit_generator.state = self.state["rng"]
        self.model.step(u["theta"], h)
        self.state["st"]["started"] = int(self.model.st["started"])
        self.state["rng"] = self.model.rng.bit_generator.state

    def compute_outputs(self, u):
        self.model.st = self.state["st"]
        return {"count": int(self.model.reading(u["theta"]))}


DEFINITION = Definition(
    name="WheelEncoder",
    description="Incremental wheel encoder with a wrapping bits-wide counter register and an error model "
                "(radius bias, slip, missing counts, count noise; docs/models.md §11)",
    variables=[
        int_parameter("cpr", 1024, "counts per wheel revolution", min=1),
        int_parameter("bits", 16, "counter width (2..32: the register is a signed FMI 2 Integer)", min=2, max=32),
        parameter("radius_bias", 0.0, "1", "actual wheel radius r(1+radius_bias) for the nominal r that "
                  "theta assumes: the encoder turns theta/(1+radius_bias)", min=-0.5, max=0.5),
        parameter("slip_sigma", 0.0, "1", "random longitudinal slip: std of kappa per step (the step's "
                  "angle increment is scaled by 1+kappa)", min=0.0),
        parameter("slip_gain", 0.0, "1", "speed-dependent slip [s/rad]: kappa += slip_gain |dtheta/dt|", min=0.0),
        parameter("count_noise", 0.0, "1", "std of the reading noise [counts], rounded, not accumulating", min=0.0),
        int_parameter("miss_every", 0, "every miss_every-th count edge is lost (fixed pattern; 0: none)", min=0),
        parameter("miss_prob", 0.0, "1", "probability that any other count edge is lost (seeded)", min=0.0, max=1.0),
        int_parameter("seed", 0, "noise generator seed (same seed, same sequence)", min=0),
        input_("theta", 0.0, "rad", "wheel angle"),
        counter_output("count", "counter register: FMI 3 the count modulo 2^bits (0..2^bits-1); FMI 2 its "
                       "signed reading, wrapping at 2^(bits-1)", depends=("theta",)),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"theta": 0.0}), (0.3, {"theta": 1.0}), (1.0, {"theta": 250.0}),
                     (2.0, {"theta": 421.7}), (3.0, {"theta": -7.5})),
    # deterministic errors only: the seeded noise generator is not numpy's (statistics: tests/fmus)
    cases=(
        dict(bits=8, cpr=4096),
        dict(bits=32, cpr=1),
        dict(bits=2, cpr=7),
        dict(radius_bias=0.02, miss_every=7),
        dict(radius_bias=-0.013, slip_gain=1e-4, miss_every=3, bits=12),
    ),
)
