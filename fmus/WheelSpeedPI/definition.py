"""WheelSpeedPI: discrete wheel-speed PI controller with output limits and anti-windup."""

import numpy as np

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, input_, output, parameter, piecewise
from wmr_fmu.models import _checks
from wmr_fmu.models.control import WheelSpeedPI

U = ("omega_ref", "omega_meas")


class Adapter(_Adapter):
    def build(self, p):
        self.model = WheelSpeedPI(K_p=p["K_p"], K_i=p["K_i"], u_min=p["u_min"], u_max=p["u_max"])
        return {"z": [_checks.finite("z0", p["z0"])]}

    def advance(self, t, h, u):
        z = self.model.step(np.asarray(self.state["z"]), u["omega_ref"], u["omega_meas"], h)
        self.state["z"] = [float(v) for v in np.ravel(z)]

    def compute_outputs(self, u):
        return {"u": float(np.ravel(self.model.outputs(np.asarray(self.state["z"]), u["omega_ref"],
                                                        u["omega_meas"]))[0])}


DEFINITION = Definition(
    name="WheelSpeedPI",
    description="Wheel-speed PI controller, u = clip(K_p e + z), anti-windup, e sampled at the step start",
    variables=[
        parameter("K_p", 1.0, "V.s/rad", "proportional gain", ge=0.0),
        parameter("K_i", 5.0, "V/rad", "integral gain", ge=0.0),
        parameter("u_min", -12.0, "V", "lower output limit"),
        parameter("u_max", 12.0, "V", "upper output limit"),
        parameter("z0", 0.0, "V", "start value of the integral part"),
        input_("omega_ref", 0.0, "rad/s", "wheel speed reference"),
        input_("omega_meas", 0.0, "rad/s", "measured wheel speed"),
        output("u", "V", "voltage command for the coming step", depends=U),
    ],
    adapter=Adapter,
    step_size=1e-3,
    script=piecewise((0.0, {"omega_ref": 10.0, "omega_meas": 0.0}), (0.5, {"omega_ref": 10.0, "omega_meas": 6.0}),
                     (1.5, {"omega_ref": -5.0, "omega_meas": 9.0}), (3.0, {"omega_ref": 50.0, "omega_meas": 0.0})),
    cases=(
        dict(K_p=0.0, K_i=40.0, z0=3.0),
        dict(K_p=2.5, K_i=0.0, u_min=-2.0, u_max=5.0),
    ),
)
