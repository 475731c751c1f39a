"""BicycleFront: front-wheel-driven bicycle, steered wheel at ground speed v_s (docs/models.md §6)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.bicycle import BicycleFront

U = ("v_s", "alpha")


class Adapter(PoseAdapter):
    def make_model(self, p):
        return BicycleFront(d=p["d"])

    def extra_outputs(self, u):
        v, omega = self.model.forward(u["v_s"], u["alpha"])
        return {"v": v, "omega": omega}


DEFINITION = Definition(
    name="BicycleFront",
    description="Front-wheel-driven bicycle kinematics, reference point mid rear axle (docs/models.md §6)",
    variables=[
        parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
        *pose_parameters(),
        integrator_parameter(),
        input_("v_s", 0.0, "m/s", "ground speed of the driven steered wheel"),
        input_("alpha", 0.0, "rad", "steering angle, positive turns left"),
        *pose_outputs(),
        output("v", "m/s", "forward speed of the rear-axle midpoint", depends=U, init_depends=U),
        output("omega", "rad/s", "yaw rate", depends=U, init_depends=("d",) + U),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"v_s": 1.0, "alpha": 0.0}), (1.0, {"v_s": 1.2, "alpha": 0.4}),
                     (2.5, {"v_s": 0.7, "alpha": 1.5707963267948966}), (3.5, {"v_s": -0.8, "alpha": -0.3})),
    states=("x", "y", "phi"),
    cases=(dict(d=0.35, phi0=1.0),),
)
