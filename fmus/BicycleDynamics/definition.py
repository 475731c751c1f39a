"""BicycleDynamics: bicycle / tricycle / Ackermann mean-model dynamics, drive torque and steering in (docs/models.md §10)."""

from wmr_fmu.fmi.adapters import DynamicsAdapter
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, int_parameter, output, parameter,
                                    piecewise, pose_outputs, pose_parameters)
from wmr_fmu.models.dynamics import BicycleDynamics


class Adapter(DynamicsAdapter):
    def make_model(self, p):
        return BicycleDynamics(m=p["m"], J=p["J"], d=p["d"], r=p["r"], a=p["a"], J_s=p["J_s"], drive=p["drive"],
                               steering="angle", alpha_max=p["alpha_max"], n_sub=p["n_sub"])


DEFINITION = Definition(
    name="BicycleDynamics",
    description="Bicycle dynamics without tyre slip, steering angle imposed at each step (docs/models.md §6, §10)",
    variables=[
        parameter("m", 20.0, "kg", "mass", gt=0.0),
        parameter("J", 2.0, "kg.m2", "yaw inertia about the centre of mass", gt=0.0),
        parameter("d", 1.0, "m", "wheelbase", gt=0.0),
        parameter("r", 0.2, "m", "driven wheel radius", gt=0.0),
        parameter("a", 0.0, "m", "centre of mass ahead of the rear axle"),
        parameter("J_s", 0.0, "kg.m2", "steering (fork) inertia", ge=0.0),
        enum_parameter("drive", ("rear", "front"), "rear", "BicycleDrive", "driven wheel: rear or front (steered)"),
        parameter("alpha_max", 1.4, "rad", "steering saturation, in (0, pi/2)", gt=0.0, lt=1.5707963267948966),
        int_parameter("n_sub", 4, "fixed RK4 sub-steps per communication step", min=1),
        *pose_parameters(),
        parameter("v0", 0.0, "m/s", "start rear-axle speed"),
        input_("tau", 0.0, "N.m", "drive torque on the driven wheel"),
        input_("alpha", 0.0, "rad", "steering angle, saturated to ±alpha_max, imposed at the step start"),
        *pose_outputs(),
        output("v", "m/s", "rear-axle-midpoint speed", init_depends=("v0",)),
        output("omega", "rad/s", "yaw rate"),
        output("v_s", "m/s", "steered wheel ground speed"),
        output("omega_w", "rad/s", "driven wheel angular speed"),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"tau": 4.0, "alpha": 0.0}), (1.0, {"tau": 2.0, "alpha": 0.3}),
                     (2.5, {"tau": -3.0, "alpha": -0.4}), (3.5, {"tau": 0.0, "alpha": 0.1})),
    cases=(
        dict(drive="front", a=0.4, J_s=0.3, v0=0.5),
        dict(alpha_max=0.25, n_sub=1),
    ),
)
