"""Unicycle: the synchronous drive, inputs v and omega (docs/models.md §2, §8)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, piecewise, pose_outputs,
                                    pose_parameters)
from wmr_fmu.models.unicycle import Unicycle


class Adapter(PoseAdapter):
    def make_model(self, p):
        return Unicycle()


DEFINITION = Definition(
    name="Unicycle",
    description="Synchronous drive (unicycle kinematics): body speeds to pose (docs/models.md §2, §8)",
    variables=[
        *pose_parameters(),
        integrator_parameter(),
        input_("v", 0.0, "m/s", "forward speed of the reference point, body frame"),
        input_("omega", 0.0, "rad/s", "yaw rate"),
        *pose_outputs(),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"v": 1.0, "omega": 0.0}), (1.2, {"v": 0.8, "omega": 0.9}),
                     (2.7, {"v": 0.0, "omega": -1.5}), (4.0, {"v": -0.5, "omega": 0.3})),
    states=("x", "y", "phi"),
    cases=(dict(x0=-1.0, y0=3.0, phi0=-0.7),),
)
