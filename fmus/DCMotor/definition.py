"""DCMotor: DC motor with gearbox, exact current step for held inputs (docs/models.md §11)."""

import numpy as np

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, input_, output, parameter, piecewise
from wmr_fmu.models import _checks
from wmr_fmu.models.motor import DCMotor


class Adapter(_Adapter):
    def build(self, p):
        self.model = DCMotor(R_a=p["R_a"], L_a=p["L_a"], k_t=p["k_t"], k_e=p["k_e"], N=p["N"], eta=p["eta"],
                             u_max=p["u_max"])
        return {"i": [_checks.finite("i0", p["i0"])]}

    def advance(self, t, h, u):
        i = self.model.step(np.asarray(self.state["i"]), u["u"], u["omega_w"], h)
        self.state["i"] = [float(v) for v in np.ravel(i)]

    def compute_outputs(self, u):
        y = self.model.outputs(np.asarray(self.state["i"]), u["omega_w"])
        return {k: float(y[k]) for k in ("tau", "i", "omega_m")}


DEFINITION = Definition(
    name="DCMotor",
    description="DC motor with gearbox: L_a i' = u - R_a i - k_e N omega_w, tau = eta N k_t i (docs/models.md §11)",
    variables=[
        parameter("R_a", 1.0, "Ohm", "armature resistance", gt=0.0),
        parameter("L_a", 5e-4, "H", "armature inductance (0: current follows the voltage at once)", ge=0.0),
        parameter("k_t", 0.05, "N.m/A", "torque constant", gt=0.0),
        parameter("k_e", 0.05, "V.s/rad", "back-emf constant", gt=0.0),
        parameter("N", 20.0, "1", "gear ratio, motor speed = N wheel speed", gt=0.0),
        parameter("eta", 0.9, "1", "gearbox efficiency in (0, 1]", gt=0.0, le=1.0),
        parameter("u_max", 24.0, "V", "supply limit |u| <= u_max", gt=0.0),
        parameter("i0", 0.0, "A", "start armature current"),
        input_("u", 0.0, "V", "armature voltage command (clipped to ±u_max)"),
        input_("omega_w", 0.0, "rad/s", "wheel angular speed"),
        output("tau", "N.m", "wheel torque at the communication point", init_depends=("i0", "eta", "N", "k_t")),
        output("i", "A", "armature current", init_depends=("i0",)),
        output("omega_m", "rad/s", "motor speed N omega_w", depends=("omega_w",), init_depends=("N", "omega_w")),
    ],
    adapter=Adapter,
    step_size=1e-3,
    script=piecewise((0.0, {"u": 12.0, "omega_w": 0.0}), (0.5, {"u": 12.0, "omega_w": 5.0}),
                     (1.5, {"u": -6.0, "omega_w": 8.0}), (3.0, {"u": 30.0, "omega_w": -2.0})),
    steps=(0.1, 0.0005, 0.2, 0.013, 0.137),
    cases=(
        dict(L_a=0.0),
        dict(L_a=0.02, eta=0.6, u_max=8.0, i0=1.5),
    ),
)
