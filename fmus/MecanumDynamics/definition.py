"""MecanumDynamics: Mecanum platform dynamics, four wheel torques in (docs/models.md §8, §10)."""

from wmr_fmu.fmi.adapters import DynamicsAdapter
from wmr_fmu.fmi.definition import (Definition, input_, int_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.dynamics import MecanumDynamics

W = ("FL", "FR", "RL", "RR")


class Adapter(DynamicsAdapter):
    def make_model(self, p):
        return MecanumDynamics(m=p["m"], J=p["J"], r=p["r"], l_x=p["l_x"], l_y=p["l_y"], I_w=p["I_w"],
                               c_w=p["c_w"], n_sub=p["n_sub"])


DEFINITION = Definition(
    name="MecanumDynamics",
    description="Mecanum platform dynamics through the roller Jacobian (docs/models.md §8, §10)",
    variables=[
        parameter("m", 10.0, "kg", "mass", gt=0.0),
        parameter("J", 0.5, "kg.m2", "yaw inertia about the centre", gt=0.0),
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("l_x", 0.2, "m", "half wheelbase", gt=0.0),
        parameter("l_y", 0.15, "m", "half track", gt=0.0),
        parameter("I_w", 0.005, "kg.m2", "wheel spin inertia", ge=0.0),
        parameter("c_w", 0.0, "N.m.s/rad", "wheel bearing friction", ge=0.0),
        int_parameter("n_sub", 4, "fixed RK4 sub-steps per communication step", min=1),
        *pose_parameters(),
        *[input_(f"tau_{w}", 0.0, "N.m", f"{w} wheel torque") for w in W],
        *pose_outputs(),
        output("v_x", "m/s", "forward speed, body frame", init_depends=()),
        output("v_y", "m/s", "lateral speed (left), body frame", init_depends=()),
        output("omega", "rad/s", "yaw rate", init_depends=()),
        *[output(f"omega_{w}", "rad/s", f"{w} wheel angular speed", init_depends=()) for w in W],
    ],
    adapter=Adapter,
    script=piecewise((0.0, dict(zip([f"tau_{w}" for w in W], (0.1, 0.1, 0.1, 0.1)))),
                     (1.0, dict(zip([f"tau_{w}" for w in W], (-0.1, 0.1, 0.1, -0.1)))),
                     (2.5, dict(zip([f"tau_{w}" for w in W], (0.05, -0.02, 0.08, 0.0))))),
    states=("x", "y", "phi", "v_x", "v_y", "omega"),
    cases=(
        dict(c_w=0.02, I_w=0.0, n_sub=1),
        dict(m=4.0, J=0.1, l_x=0.3, phi0=0.7, n_sub=6),
    ),
)
