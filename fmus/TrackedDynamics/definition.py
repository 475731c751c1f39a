"""TrackedDynamics: skid-steer dynamics with a track slip model, sprocket torques in (docs/models.md §8, §10)."""

from wmr_fmu.fmi.adapters import DynamicsAdapter
from wmr_fmu.fmi.definition import (Definition, input_, output, parameter, piecewise, pose_outputs,
                                    pose_parameters)
from wmr_fmu.models.dynamics import TrackedDynamics


class Adapter(DynamicsAdapter):
    def make_model(self, p):
        return TrackedDynamics(m=p["m"], J=p["J"], r=p["r"], B=p["B"], l_t=p["l_t"], mu=p["mu"],
                               mu_lat=p["mu_lat"], I_s=p["I_s"], v_eps=p["v_eps"], g=p["g"])


DEFINITION = Definition(
    name="TrackedDynamics",
    description="Tracked (skid-steer) vehicle dynamics with longitudinal and lateral track slip (docs/models.md §8, §10)",
    variables=[
        parameter("m", 50.0, "kg", "mass", gt=0.0),
        parameter("J", 5.0, "kg.m2", "yaw inertia about the centre", gt=0.0),
        parameter("r", 0.1, "m", "sprocket radius", gt=0.0),
        parameter("B", 0.5, "m", "track separation (centre to centre)", gt=0.0),
        parameter("l_t", 0.6, "m", "track contact length", gt=0.0),
        parameter("mu", 0.8, "1", "longitudinal friction coefficient", ge=0.0),
        parameter("mu_lat", 0.5, "1", "lateral friction coefficient", ge=0.0),
        parameter("I_s", 0.05, "kg.m2", "sprocket and track inertia per side", gt=0.0),
        parameter("v_eps", 0.05, "m/s", "slip regularisation speed", gt=0.0),
        parameter("g", 9.80665, "m/s2", "gravity", gt=0.0),
        *pose_parameters(),
        input_("tau_L", 0.0, "N.m", "left sprocket torque"),
        input_("tau_R", 0.0, "N.m", "right sprocket torque"),
        *pose_outputs(),
        output("v_x", "m/s", "forward speed, body frame", init_depends=()),
        output("v_y", "m/s", "lateral speed (left), body frame", init_depends=()),
        output("omega", "rad/s", "yaw rate", init_depends=()),
        output("omega_L", "rad/s", "left sprocket speed", init_depends=()),
        output("omega_R", "rad/s", "right sprocket speed", init_depends=()),
        output("theta_L", "rad", "left sprocket angle", init_depends=()),
        output("theta_R", "rad", "right sprocket angle", init_depends=()),
    ],
    adapter=Adapter,
    n_steps=20,  # the slip model needs many internal sub-steps: a shorter run keeps the tests fast
    script=piecewise((0.0, {"tau_L": 2.0, "tau_R": 2.0}), (1.0, {"tau_L": 1.0, "tau_R": 3.0}),
                     (2.5, {"tau_L": -2.0, "tau_R": 2.0}), (3.5, {"tau_L": 0.0, "tau_R": 0.0})),
    states=("x", "y", "phi", "v_x", "v_y", "omega", "omega_L", "omega_R", "theta_L", "theta_R"),
    cases=(
        dict(mu=0.4, mu_lat=0.9, v_eps=0.2),
        dict(m=20.0, J=1.5, B=0.7, I_s=0.2),
    ),
)
