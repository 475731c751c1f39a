"""UnicycleDynamics: synchronous-drive dynamics, traction force and yaw torque in (docs/models.md §10, §8)."""

from wmr_fmu.fmi.adapters import DynamicsAdapter
from wmr_fmu.fmi.definition import (Definition, input_, int_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.dynamics import UnicycleDynamics


class Adapter(DynamicsAdapter):
    def make_model(self, p):
        return UnicycleDynamics(m=p["m"], J=p["J"], c_v=p["c_v"], c_omega=p["c_omega"], n_sub=p["n_sub"])


DEFINITION = Definition(
    name="UnicycleDynamics",
    description="Unicycle / synchronous drive dynamics: v' = (F - c_v v)/m, omega' = (tau - c_omega omega)/J",
    variables=[
        parameter("m", 10.0, "kg", "mass", gt=0.0),
        parameter("J", 0.5, "kg.m2", "yaw inertia", gt=0.0),
        parameter("c_v", 0.0, "N.s/m", "viscous resistance on v", ge=0.0),
        parameter("c_omega", 0.0, "N.m.s/rad", "viscous resistance on omega", ge=0.0),
        int_parameter("n_sub", 4, "fixed RK4 sub-steps per communication step", min=1),
        *pose_parameters(),
        parameter("v0", 0.0, "m/s", "start forward speed"),
        parameter("omega0", 0.0, "rad/s", "start yaw rate"),
        input_("F", 0.0, "N", "traction force along the heading"),
        input_("tau", 0.0, "N.m", "yaw torque"),
        *pose_outputs(),
        output("v", "m/s", "forward speed", init_depends=("v0",)),
        output("omega", "rad/s", "yaw rate", init_depends=("omega0",)),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"F": 5.0, "tau": 0.0}), (1.0, {"F": 2.0, "tau": 0.4}),
                     (2.5, {"F": -4.0, "tau": -0.2}), (3.5, {"F": 0.0, "tau": 0.0})),
    states=("x", "y", "phi", "v", "omega"),
    cases=(
        dict(c_v=2.0, c_omega=0.3, v0=0.5, omega0=-0.4, n_sub=1),
        dict(m=2.0, J=0.05, n_sub=11, phi0=1.0),
    ),
)
