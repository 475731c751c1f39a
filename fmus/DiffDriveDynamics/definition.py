"""DiffDriveDynamics: Lagrange dynamics of the differential drive, wheel torques in (docs/models.md §10)."""

import numpy as np

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import (Definition, input_, int_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models import _checks
from wmr_fmu.models.dynamics import DiffDriveDynamics

OUT = ("x", "y", "phi", "v", "omega", "omega_L", "omega_R", "theta_L", "theta_R")


class Adapter(_Adapter):
    def build(self, p):
        self.model = DiffDriveDynamics(m=p["m"], J=p["J"], r=p["r"], b=p["b"], I_w=p["I_w"],
                                       c_roll=p["c_roll"], n_sub=p["n_sub"])
        q = [p["x0"], p["y0"], p["phi0"], 0.0, 0.0]
        nu = [_checks.finite("v0", p["v0"]), _checks.finite("omega0", p["omega0"])]
        return {"s": [float(v) for v in self.model.join(np.array(q), np.array(nu))]}

    def advance(self, t, h, u):
        s = self.model.step(np.asarray(self.state["s"]), u["tau_L"], u["tau_R"], T=h)
        self.state["s"] = [float(v) for v in s]

    def compute_outputs(self, u):
        y = self.model.outputs(np.asarray(self.state["s"]))
        return {k: float(y[k]) for k in OUT}


DEFINITION = Definition(
    name="DiffDriveDynamics",
    description="Differential drive Lagrange dynamics: wheel torques to pose, speeds, wheel angles (docs/models.md §10)",
    variables=[
        parameter("m", 10.0, "kg", "mass (centre of mass on the axle)", gt=0.0),
        parameter("J", 0.5, "kg.m2", "yaw inertia about the axle midpoint", gt=0.0),
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("b", 0.3, "m", "track (wheel separation)", gt=0.0),
        parameter("I_w", 0.01, "kg.m2", "spin inertia of each wheel", ge=0.0),
        parameter("c_roll", 0.0, "N.s/m", "viscous rolling resistance per wheel", ge=0.0),
        int_parameter("n_sub", 4, "fixed RK4 sub-steps per communication step", min=1),
        *pose_parameters(),
        parameter("v0", 0.0, "m/s", "start forward speed"),
        parameter("omega0", 0.0, "rad/s", "start yaw rate"),
        input_("tau_L", 0.0, "N.m", "left wheel torque"),
        input_("tau_R", 0.0, "N.m", "right wheel torque"),
        *pose_outputs(),
        output("v", "m/s", "forward speed", init_depends=("v0",)),
        output("omega", "rad/s", "yaw rate", init_depends=("omega0",)),
        output("omega_L", "rad/s", "left wheel angular speed"),
        output("omega_R", "rad/s", "right wheel angular speed"),
        output("theta_L", "rad", "left wheel angle", init_depends=()),
        output("theta_R", "rad", "right wheel angle", init_depends=()),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"tau_L": 0.2, "tau_R": 0.2}), (1.0, {"tau_L": 0.1, "tau_R": 0.3}),
                     (2.5, {"tau_L": -0.2, "tau_R": 0.0}), (3.5, {"tau_L": 0.0, "tau_R": -0.1})),
    states=("x", "y", "phi", "v", "omega", "theta_L", "theta_R"),
    cases=(
        dict(c_roll=0.8, I_w=0.0, n_sub=1, v0=0.3, omega0=-0.2),
        dict(m=3.0, J=0.08, b=0.45, n_sub=9),
    ),
)
