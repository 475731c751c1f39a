"""BicycleSteerRate: q = [x, y, phi, alpha], inputs v and gamma = alpha rate (docs/models.md §6)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, int_parameter, output, parameter,
                                    piecewise, pose_outputs, pose_parameters)
from wmr_fmu.models import _checks
from wmr_fmu.models.bicycle import BicycleSteerRate


class Adapter(PoseAdapter):
    q_names = ("x", "y", "phi", "alpha")

    def make_model(self, p):
        m = BicycleSteerRate(d=p["d"], alpha_max=p["alpha_max"], n_sub=p["n_sub"])
        _checks.in_range("alpha0", p["alpha0"], -m.alpha_max, m.alpha_max)
        return m

    def initial_q(self, p):
        return [p["x0"], p["y0"], p["phi0"], p["alpha0"]]


DEFINITION = Definition(
    name="BicycleSteerRate",
    description="Rear-driven bicycle with steering-rate input, RK4 sub-steps inside a step (docs/models.md §6)",
    variables=[
        parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
        parameter("alpha_max", 1.4, "rad", "steering limit, in (0, pi/2)", gt=0.0, lt=1.5707963267948966),
        *pose_parameters(),
        parameter("alpha0", 0.0, "rad", "start steering angle, within ±alpha_max"),
        int_parameter("n_sub", 4, "fixed sub-steps per communication step", min=1),
        enum_parameter("integrator", ("rk4", "euler"), "rk4", "SubStepIntegrator",
                       "sub-step integrator: rk4 (classic Runge-Kutta) or euler"),
        input_("v", 0.0, "m/s", "ground speed of the rear-axle midpoint"),
        input_("gamma", 0.0, "rad/s", "steering rate d(alpha)/dt"),
        *pose_outputs(),
        output("alpha", "rad", "steering angle, held inside ±alpha_max", init_depends=("alpha0",)),
    ],
    adapter=Adapter,
    script=piecewise((0.0, {"v": 1.0, "gamma": 0.0}), (0.8, {"v": 1.2, "gamma": 0.6}),
                     (2.0, {"v": 0.9, "gamma": -1.1}), (3.2, {"v": -0.7, "gamma": 2.0})),
    states=("x", "y", "phi", "alpha"),
    cases=(
        dict(integrator="euler", n_sub=7),
        dict(d=0.6, alpha_max=0.3, alpha0=-0.25, n_sub=1),
    ),
)
