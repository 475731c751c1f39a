"""TricycleTrailer: front-wheel-driven tractor with a hitched trailer, q = [x, y, phi, theta_t] (docs/models.md §6)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, int_parameter, output, parameter,
                                    piecewise, pose_outputs, pose_parameters)
from wmr_fmu.models.trailer import TricycleTrailer

import numpy as np


class Adapter(PoseAdapter):
    q_names = ("x", "y", "phi", "theta_t")

    def make_model(self, p):
        return TricycleTrailer(d=p["d"], L_t=p["L_t"], e=p["e"], n_sub=p["n_sub"])

    def initial_q(self, p):
        return [p["x0"], p["y0"], p["phi0"], p["theta_t0"]]

    def extra_outputs(self, u):
        q = np.asarray(self.state["q"], dtype=float)
        x_t, y_t = self.model.trailer_axle(q)
        return {"beta": self.model.beta(q), "x_t": x_t, "y_t": y_t}


DEFINITION = Definition(
    name="TricycleTrailer",
    description="Front-wheel-driven tricycle tractor with a trailer hitched behind the rear axle (docs/models.md §6)",
    variables=[
        parameter("d", 1.0, "m", "distance from the tractor's rear axle to its steered wheel", gt=0.0),
        parameter("L_t", 1.0, "m", "distance from the hitch to the trailer axle", gt=0.0),
        parameter("e", 0.0, "m", "hitch offset behind the tractor's rear-axle midpoint (< 0: ahead of it)"),
        *pose_parameters(),
        parameter("theta_t0", 0.0, "rad", "start trailer heading"),
        int_parameter("n_sub", 4, "fixed sub-steps per communication step", min=1),
        enum_parameter("integrator", ("rk4", "euler"), "rk4", "SubStepIntegrator",
                       "sub-step integrator: rk4 (classic Runge-Kutta) or euler"),
        input_("v_s", 0.0, "m/s", "ground speed of the tractor's driven steered wheel"),
        input_("alpha", 0.0, "rad", "steering angle, positive turns left"),
        *pose_outputs(),
        output("theta_t", "rad", "trailer heading", init_depends=("theta_t0",)),
        output("beta", "rad", "articulation angle phi - theta_t", init_depends=("phi0", "theta_t0")),
        output("x_t", "m", "trailer axle midpoint x, global frame"),
        output("y_t", "m", "trailer axle midpoint y, global frame"),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"v_s": 1.0, "alpha": 0.0}), (1.0, {"v_s": 1.2, "alpha": 0.45}),
                     (2.5, {"v_s": 0.8, "alpha": -0.6}), (3.5, {"v_s": -0.5, "alpha": 0.1})),
    states=("x", "y", "phi", "theta_t"),
    cases=(
        dict(e=0.4, L_t=2.0, theta_t0=0.3, n_sub=2),
        dict(integrator="euler", e=0.0, n_sub=9),
    ),
)
