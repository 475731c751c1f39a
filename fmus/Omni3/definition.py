"""Omni3: three omni wheels (90° rollers) on radius R_b (docs/models.md §8)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.omni import Omni

U = ("omega_1", "omega_2", "omega_3")


class Adapter(PoseAdapter):
    def make_model(self, p):
        return Omni(r=p["r"], R_b=p["R_b"], theta_0=p["theta_0"], n=3)

    def _u(self, inputs):
        return [[inputs[n] for n in U]]

    def extra_outputs(self, u):
        return dict(zip(("v_x", "v_y", "omega"), self.model.forward([u[n] for n in U])))


DEFINITION = Definition(
    name="Omni3",
    description="Three-wheeled omnidirectional platform, wheel i at theta_0 + 2 pi i/3 (docs/models.md §8)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("R_b", 0.2, "m", "distance from the centre to each wheel", gt=0.0),
        parameter("theta_0", 0.0, "rad", "angular position of wheel 1 from body x"),
        *pose_parameters(),
        integrator_parameter(),
        *[input_(n, 0.0, "rad/s", f"wheel {n[-1]} angular speed") for n in U],
        *pose_outputs(),
        output("v_x", "m/s", "forward speed, body frame", depends=U),
        output("v_y", "m/s", "lateral speed (left), body frame", depends=U),
        output("omega", "rad/s", "yaw rate", depends=U),
    ],
    adapter=Adapter,
    script=piecewise((0.0, dict(zip(U, (0.0, 8.66, -8.66)))), (1.0, dict(zip(U, (5.0, 5.0, 5.0)))),
                     (2.0, dict(zip(U, (-10.0, 5.0, 5.0)))), (3.0, dict(zip(U, (3.0, -7.0, 2.0))))),
    states=("x", "y", "phi"),
    cases=(dict(theta_0=0.4, R_b=0.33, r=0.07),),
)
