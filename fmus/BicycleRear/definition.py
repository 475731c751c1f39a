"""BicycleRear: rear-wheel-driven bicycle, steering saturated to ±alpha_max (docs/models.md §6)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.bicycle import BicycleRear

U = ("v_r", "alpha")


class Adapter(PoseAdapter):
    def make_model(self, p):
        return BicycleRear(d=p["d"], alpha_max=p["alpha_max"])

    def extra_outputs(self, u):
        v, omega = self.model.forward(u["v_r"], u["alpha"])
        return {"v": v, "omega": omega}


DEFINITION = Definition(
    name="BicycleRear",
    description="Rear-wheel-driven bicycle kinematics, reference point mid rear axle (docs/models.md §6)",
    variables=[
        parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
        parameter("alpha_max", 1.4, "rad", "steering saturation, in (0, pi/2)", gt=0.0, lt=1.5707963267948966),
        *pose_parameters(),
        integrator_parameter(),
        input_("v_r", 0.0, "m/s", "ground speed of the driven rear wheel"),
        input_("alpha", 0.0, "rad", "steering angle, positive turns left; saturated to ±alpha_max"),
        *pose_outputs(),
        output("v", "m/s", "forward speed of the rear-axle midpoint", depends=U, init_depends=U),
        output("omega", "rad/s", "yaw rate", depends=U, init_depends=("d", "alpha_max") + U),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"v_r": 1.0, "alpha": 0.0}), (1.0, {"v_r": 1.5, "alpha": 0.5}),
                     (2.5, {"v_r": 0.6, "alpha": 1.55}), (3.5, {"v_r": -1.0, "alpha": -0.7})),
    states=("x", "y", "phi"),
    cases=(dict(d=2.2, alpha_max=0.45, y0=1.0),),
)
