"""Mecanum: four 45° roller wheels, holonomic (docs/models.md §8)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.omni import Mecanum

U = ("omega_FL", "omega_FR", "omega_RL", "omega_RR")


class Adapter(PoseAdapter):
    def make_model(self, p):
        return Mecanum(r=p["r"], l_x=p["l_x"], l_y=p["l_y"])

    def extra_outputs(self, u):
        return dict(zip(("v_x", "v_y", "omega"), self.model.forward(*(u[n] for n in U))))


_W = {"FL": "front-left", "FR": "front-right", "RL": "rear-left", "RR": "rear-right"}

DEFINITION = Definition(
    name="Mecanum",
    description="Mecanum-wheeled platform (4 wheels, 45° rollers), reference point at the centre (docs/models.md §8)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("l_x", 0.2, "m", "half wheelbase", gt=0.0),
        parameter("l_y", 0.15, "m", "half track", gt=0.0),
        *pose_parameters(),
        integrator_parameter(),
        *[input_(f"omega_{k}", 0.0, "rad/s", f"{w} wheel angular speed") for k, w in _W.items()],
        *pose_outputs(),
        output("v_x", "m/s", "forward speed, body frame", depends=U),
        output("v_y", "m/s", "lateral speed (left), body frame", depends=U),
        output("omega", "rad/s", "yaw rate", depends=U),
    ],
    adapter=Adapter,
    script=piecewise((0.0, dict(zip(U, (10.0, 10.0, 10.0, 10.0)))), (1.0, dict(zip(U, (-8.0, 8.0, 8.0, -8.0)))),
                     (2.0, dict(zip(U, (-5.0, 5.0, -5.0, 5.0)))), (3.0, dict(zip(U, (3.0, 12.0, 7.0, -2.0))))),
    states=("x", "y", "phi"),
    cases=(dict(r=0.03, l_x=0.35, l_y=0.1, phi0=0.5),),
)
