"""Tracked: skid-steer vehicle with track slip (terrain factor chi, ICR offset x_v) (docs/models.md §8)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.tracked import Tracked

U = ("omega_L", "omega_R")


class Adapter(PoseAdapter):
    def make_model(self, p):
        return Tracked(r=p["r"], B=p["B"], chi=p["chi"], x_v=p["x_v"])

    def extra_outputs(self, u):
        return dict(zip(("v_x", "v_y", "omega"), self.model.forward(u["omega_L"], u["omega_R"])))


DEFINITION = Definition(
    name="Tracked",
    description="Tracked (skid-steer) vehicle kinematics with slip, reference point at the centre (docs/models.md §8)",
    variables=[
        parameter("r", 0.1, "m", "sprocket radius (track speed = r omega)", gt=0.0),
        parameter("B", 0.5, "m", "track separation", gt=0.0),
        parameter("chi", 1.0, "1", "terrain factor >= 1: track ICRs at ±chi B/2", ge=1.0),
        parameter("x_v", 0.0, "m", "longitudinal position of the vehicle ICR"),
        *pose_parameters(),
        integrator_parameter(),
        input_("omega_L", 0.0, "rad/s", "left sprocket angular speed"),
        input_("omega_R", 0.0, "rad/s", "right sprocket angular speed"),
        *pose_outputs(),
        output("v_x", "m/s", "forward speed, body frame", depends=U),
        output("v_y", "m/s", "lateral speed (left), body frame", depends=U),
        output("omega", "rad/s", "yaw rate", depends=U),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"omega_L": 5.0, "omega_R": 5.0}), (1.0, {"omega_L": 3.0, "omega_R": 7.0}),
                     (2.5, {"omega_L": -4.0, "omega_R": 4.0}), (3.5, {"omega_L": 6.0, "omega_R": -1.0})),
    states=("x", "y", "phi"),
    cases=(dict(chi=1.6, x_v=0.12, B=0.8),),
)
