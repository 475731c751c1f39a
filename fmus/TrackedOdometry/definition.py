"""TrackedOdometry: skid-steer odometry from sprocket encoders with the slip model (docs/models.md §4, §8)."""

import math

from wmr_fmu.fmi.adapters import OdometryAdapter, odometry_outputs
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, counter_input, int_input, int_parameter,  # noqa: F401
                                    integrator_parameter, parameter, pose_parameters)
from wmr_fmu.models.odometry import TrackedOdometry

COUNTS = ('count_L', 'count_R')
RATES = (3000.0, 5000.0,)  # counts per second of each encoder in the scripted run


class Adapter(OdometryAdapter):
    def make_model(self, p):
        return TrackedOdometry(r=p["r"], B=p["B"], cpr=p["cpr"], bits=p["bits"], chi=p["chi"], x_v=p["x_v"], method=p["integrator"], k=p["k"])


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


def script(t):
    return {**{c: wrap16(math.floor(k * t)) for c, k in zip(COUNTS, RATES)}}


DEFINITION = Definition(
    name="TrackedOdometry",
    description="Tracked-vehicle odometry from sprocket encoders (docs/models.md §4, §8)",
    variables=[
        parameter("r", 0.1, "m", "sprocket radius", gt=0.0),
        parameter("B", 0.5, "m", "track separation", gt=0.0),
        parameter("chi", 1.0, "1", "terrain factor >= 1", ge=1.0),
        parameter("x_v", 0.0, "m", "longitudinal position of the vehicle ICR"),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count_L", "left sprocket encoder counter reading"),
        counter_input("count_R", "right sprocket encoder counter reading"),
        *odometry_outputs(lateral=True),
    ],
    adapter=Adapter,
    script=script,
    cases=(dict(chi=1.5, x_v=0.1, integrator='rk2'),),
)
