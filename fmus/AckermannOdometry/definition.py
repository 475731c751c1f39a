"""AckermannOdometry: odometry from the rear-wheel encoders and the steering angle (docs/models.md §4, §7)."""

import math

from wmr_fmu.fmi.adapters import OdometryAdapter, odometry_outputs
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, counter_input, int_input, int_parameter,  # noqa: F401
                                    integrator_parameter, parameter, pose_parameters)
from wmr_fmu.models.odometry import AckermannOdometry

COUNTS = ('count_RL', 'count_RR')
RATES = (2000.0, 2300.0,)  # counts per second of each encoder in the scripted run


class Adapter(OdometryAdapter):
    def make_model(self, p):
        return AckermannOdometry(d=p["d"], l=p["l"], r=p["r"], cpr=p["cpr"], bits=p["bits"], alpha_max=p["alpha_max"], method=p["integrator"], k=p["k"])


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


def script(t):
    return {**{c: wrap16(math.floor(k * t)) for c, k in zip(COUNTS, RATES)}, "alpha": 0.0 if t < 1.0 else (0.35 if t < 2.5 else -0.5)}


DEFINITION = Definition(
    name="AckermannOdometry",
    description="Ackermann odometry from the rear-wheel encoders and the steering angle (docs/models.md §4, §7)",
    variables=[
        parameter("d", 2.5, "m", "wheelbase", gt=0.0),
        parameter("l", 1.5, "m", "track", gt=0.0),
        parameter("r", 0.3, "m", "rear wheel radius", gt=0.0),
        parameter("alpha_max", 0.6, "rad", "saturation of the virtual steering angle", gt=0.0, lt=1.5707963267948966),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count_RL", "rear-left wheel encoder counter reading"),
        counter_input("count_RR", "rear-right wheel encoder counter reading"),
        input_("alpha", 0.0, "rad", "measured steering angle (held over the update interval)"),
        *odometry_outputs(lateral=False),
    ],
    adapter=Adapter,
    script=script,
    cases=(dict(alpha_max=0.2, integrator='rk2'),),
)
