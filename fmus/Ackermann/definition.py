"""Ackermann: car steering with a virtual mean angle, wheel angles and speeds (docs/models.md §7)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.ackermann import Ackermann

U = ("v", "alpha")


class Adapter(PoseAdapter):
    def make_model(self, p):
        return Ackermann(d=p["d"], l=p["l"], r=p["r"], alpha_max=p["alpha_max"])

    def extra_outputs(self, u):
        a_l, a_r = self.model.steering_angles(u["alpha"])
        w = self.model.wheel_speeds(u["v"], u["alpha"])
        return {"alpha_L": a_l, "alpha_R": a_r, **dict(zip(("omega_RL", "omega_RR", "omega_FL", "omega_FR"), w))}


DEFINITION = Definition(
    name="Ackermann",
    description="Ackermann-steered car, reference point mid rear axle (docs/models.md §7)",
    variables=[
        parameter("d", 2.5, "m", "wheelbase", gt=0.0),
        parameter("l", 1.5, "m", "track", gt=0.0),
        parameter("r", 0.3, "m", "wheel radius", gt=0.0),
        parameter("alpha_max", 0.6, "rad", "saturation of the virtual steering angle", gt=0.0,
                  lt=1.5707963267948966),
        *pose_parameters(),
        integrator_parameter(),
        input_("v", 0.0, "m/s", "speed of the rear-axle midpoint"),
        input_("alpha", 0.0, "rad", "virtual (mean) steering angle, positive turns left"),
        *pose_outputs(),
        output("alpha_L", "rad", "front-left wheel steering angle", depends=("alpha",)),
        output("alpha_R", "rad", "front-right wheel steering angle", depends=("alpha",)),
        output("omega_RL", "rad/s", "rear-left wheel angular speed", depends=U),
        output("omega_RR", "rad/s", "rear-right wheel angular speed", depends=U),
        output("omega_FL", "rad/s", "front-left wheel angular speed", depends=U),
        output("omega_FR", "rad/s", "front-right wheel angular speed", depends=U),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"v": 2.0, "alpha": 0.0}), (1.0, {"v": 3.0, "alpha": 0.3}),
                     (2.5, {"v": 1.5, "alpha": -0.55}), (3.5, {"v": -1.0, "alpha": 0.8})),
    states=("x", "y", "phi"),
    cases=(dict(d=1.2, l=0.9, r=0.15, alpha_max=0.25),),
)
