"""Tricycle: the bicycle plus the rear-wheel speeds (track l, radius r), front or rear drive (docs/models.md §6)."""

import math

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, integrator_parameter, output, parameter,
                                    piecewise, pose_outputs, pose_parameters)
from wmr_fmu.models import _checks
from wmr_fmu.models.bicycle import Tricycle

U = ("v_s", "alpha")


class Adapter(PoseAdapter):
    def make_model(self, p):
        # checked in every drive mode, also where the model ignores it (front drive)
        _checks.in_range("alpha_max", p["alpha_max"], 0.0, math.pi / 2, lo_open=True, hi_open=True)
        return Tricycle(d=p["d"], l=p["l"], r=p["r"], drive=p["drive"], alpha_max=p["alpha_max"])

    def extra_outputs(self, u):
        v, omega = self.model.forward(u["v_s"], u["alpha"])
        w_rl, w_rr = self.model.rear_wheel_speeds(v, omega)
        return {"v": v, "omega": omega, "omega_RL": w_rl, "omega_RR": w_rr}


DEFINITION = Definition(
    name="Tricycle",
    description="Tricycle kinematics (the bicycle) with rear-wheel speeds, front or rear drive (docs/models.md §6)",
    variables=[
        parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
        parameter("l", 0.5, "m", "rear track (distance between the rear wheels)", gt=0.0),
        parameter("r", 0.1, "m", "rear wheel radius", gt=0.0),
        enum_parameter("drive", ("front", "rear"), "front", "TricycleDrive",
                       "front: v_s is the steered wheel's ground speed; rear: v_s is the rear-axle-midpoint speed"),
        parameter("alpha_max", 1.4, "rad", "steering saturation of the rear drive, in (0, pi/2)",
                  gt=0.0, lt=1.5707963267948966),
        *pose_parameters(),
        integrator_parameter(),
        input_("v_s", 0.0, "m/s", "driving speed (steered wheel for front drive, rear-axle midpoint for rear)"),
        input_("alpha", 0.0, "rad", "steering angle, positive turns left"),
        *pose_outputs(),
        output("v", "m/s", "forward speed of the rear-axle midpoint", depends=U),
        output("omega", "rad/s", "yaw rate", depends=U),
        output("omega_RL", "rad/s", "rear-left wheel angular speed", depends=U),
        output("omega_RR", "rad/s", "rear-right wheel angular speed", depends=U),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"v_s": 1.0, "alpha": 0.0}), (1.0, {"v_s": 1.3, "alpha": 0.5}),
                     (2.5, {"v_s": 0.8, "alpha": -0.9}), (3.5, {"v_s": -0.6, "alpha": 0.2})),
    states=("x", "y", "phi"),
    cases=(
        dict(drive="rear", alpha_max=0.5, l=0.8, r=0.2),
        dict(drive="rear"),
    ),
)
