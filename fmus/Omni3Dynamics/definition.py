"""Omni3Dynamics: three-wheeled omnidirectional platform dynamics (docs/models.md §8, §10)."""

import numpy as np

from wmr_fmu.fmi.adapters import DynamicsAdapter
from wmr_fmu.fmi.definition import (Definition, input_, int_parameter, output, parameter, piecewise,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.dynamics import OmniDynamics

U = ("tau_1", "tau_2", "tau_3")


class Adapter(DynamicsAdapter):
    def make_model(self, p):
        return OmniDynamics(m=p["m"], J=p["J"], r=p["r"], R_b=p["R_b"], theta_0=p["theta_0"], n=3, I_w=p["I_w"],
                            c_w=p["c_w"], n_sub=p["n_sub"])

    def input_values(self, u):
        return [[u[n] for n in U]]

    def compute_outputs(self, inputs):
        """Wheels numbered 1..3 here, 0..2 in the model."""
        s = np.asarray(self.state["s"], dtype=float)
        full = dict(zip(self.model.state_names, s))
        full.update(self.model.outputs(s))
        return {**{k: float(full[k]) for k in ("x", "y", "phi", "v_x", "v_y", "omega")},
                **{f"omega_{i + 1}": float(full[f"omega_{i}"]) for i in range(3)}}


DEFINITION = Definition(
    name="Omni3Dynamics",
    description="Omnidirectional platform dynamics, 3 wheels at theta_0 + 2 pi i/3 (docs/models.md §8, §10)",
    variables=[
        parameter("m", 10.0, "kg", "mass", gt=0.0),
        parameter("J", 0.5, "kg.m2", "yaw inertia about the centre", gt=0.0),
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("R_b", 0.2, "m", "distance from the centre to each wheel", gt=0.0),
        parameter("theta_0", 0.0, "rad", "angular position of wheel 1 from body x"),
        parameter("I_w", 0.005, "kg.m2", "wheel spin inertia", ge=0.0),
        parameter("c_w", 0.0, "N.m.s/rad", "wheel bearing friction", ge=0.0),
        int_parameter("n_sub", 4, "fixed RK4 sub-steps per communication step", min=1),
        *pose_parameters(),
        *[input_(n, 0.0, "N.m", f"wheel {n[-1]} torque") for n in U],
        *pose_outputs(),
        output("v_x", "m/s", "forward speed, body frame", init_depends=()),
        output("v_y", "m/s", "lateral speed (left), body frame", init_depends=()),
        output("omega", "rad/s", "yaw rate", init_depends=()),
        *[output(f"omega_{i}", "rad/s", f"wheel {i} angular speed", init_depends=()) for i in (1, 2, 3)],
    ],
    adapter=Adapter,
    script=piecewise((0.0, dict(zip(U, (0.0, 0.1, -0.1)))), (1.0, dict(zip(U, (0.05, 0.05, 0.05)))),
                     (2.5, dict(zip(U, (-0.1, 0.05, 0.05))))),
    states=("x", "y", "phi", "v_x", "v_y", "omega"),
    cases=(
        dict(c_w=0.01, theta_0=0.5, n_sub=2),
        dict(m=3.0, J=0.2, R_b=0.35, I_w=0.0),
    ),
)
