"""Gyro: omega_meas = omega + bias + white noise, quantised; seeded, reproducible (docs/models.md §11)."""

import math

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, input_, int_parameter, output, parameter, piecewise
from wmr_fmu.models import _checks
from wmr_fmu.models.sensors import Gyro


class Adapter(_Adapter):
    def build(self, p):
        psd = _checks.nonnegative("noise_psd", p["noise_psd"])
        self.model = Gyro(bias=p["bias"], noise_density=math.sqrt(psd), quantum=p["quantum"], seed=p["seed"])
        return {"y": None, "rng": self.model.state}

    def advance(self, t, h, u):
        self.model.state = self.state["rng"]
        self.state["y"] = float(self.model.measure(u["omega"], h))
        self.state["rng"] = self.model.state

    def compute_outputs(self, u):
        y = self.state["y"]
        return {"omega_meas": u["omega"] + self.model.bias if y is None else y}


DEFINITION = Definition(
    name="Gyro",
    description="Yaw-rate gyro: bias, white noise sampled once per communication step, quantisation (docs/models.md §11)",
    variables=[
        parameter("bias", 0.0, "rad/s", "constant bias"),
        parameter("noise_psd", 0.0, "rad2/s", "white-noise power spectral density (density squared); "
                  "one sample over a step h has variance noise_psd/h", ge=0.0),
        parameter("quantum", 0.0, "rad/s", "output resolution (0: none)", ge=0.0),
        int_parameter("seed", 0, "noise generator seed (same seed, same sequence)", min=0),
        input_("omega", 0.0, "rad/s", "true yaw rate"),
        output("omega_meas", "rad/s", "measured yaw rate over the last step (at start: omega + bias)",
               init_depends=("bias", "omega")),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"omega": 0.0}), (1.0, {"omega": 0.5}), (2.5, {"omega": -1.2}), (4.0, {"omega": 0.1})),
    # noise-free cases only: the noise generator is not numpy's (statistics: tests/native)
    cases=(
        dict(bias=0.013),
        dict(bias=-0.2, quantum=0.0125),
        dict(quantum=0.3, seed=7),
    ),
)
