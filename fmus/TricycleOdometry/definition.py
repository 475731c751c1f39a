"""TricycleOdometry: odometry from the steered-wheel encoder and the steering angle (docs/models.md §4, §6)."""

import math

from wmr_fmu.fmi.adapters import OdometryAdapter, odometry_outputs
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, counter_input, int_input, int_parameter,  # noqa: F401
                                    integrator_parameter, parameter, pose_parameters)
from wmr_fmu.models.odometry import TricycleOdometry

COUNTS = ('count_S',)
RATES = (3000.0,)  # counts per second of each encoder in the scripted run


class Adapter(OdometryAdapter):
    def make_model(self, p):
        return TricycleOdometry(d=p["d"], l=p["l"], r=p["r"], cpr=p["cpr"], bits=p["bits"], encoders="steered", method=p["integrator"], k=p["k"])


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


def script(t):
    return {**{c: wrap16(math.floor(k * t)) for c, k in zip(COUNTS, RATES)}, "alpha": 0.0 if t < 1.0 else (0.35 if t < 2.5 else -0.5)}


DEFINITION = Definition(
    name="TricycleOdometry",
    description="Tricycle odometry from the steered-wheel encoder and the steering angle (docs/models.md §4, §6)",
    variables=[
        parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
        parameter("l", 0.5, "m", "rear track", gt=0.0),
        parameter("r", 0.1, "m", "radius of the encoded steered wheel", gt=0.0),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count_S", "encoder counter reading of the steered wheel"),
        input_("alpha", 0.0, "rad", "measured steering angle (held over the update interval)"),
        *odometry_outputs(lateral=False),
    ],
    adapter=Adapter,
    script=script,
    cases=(dict(d=0.6, r=0.15, phi0=1.0),),
)
