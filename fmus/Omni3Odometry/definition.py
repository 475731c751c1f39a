"""Omni3Odometry: odometry from three omni-wheel encoders (docs/models.md §4, §8)."""

import math

from wmr_fmu.fmi.adapters import OdometryAdapter, odometry_outputs
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, counter_input, int_input, int_parameter,  # noqa: F401
                                    integrator_parameter, parameter, pose_parameters)
from wmr_fmu.models.odometry import OmniOdometry

COUNTS = ('count_1', 'count_2', 'count_3')
RATES = (1000.0, 4000.0, -3000.0,)  # counts per second of each encoder in the scripted run


class Adapter(OdometryAdapter):
    count_inputs = ("count_1", "count_2", "count_3")

    def make_model(self, p):
        return OmniOdometry(r=p["r"], R_b=p["R_b"], cpr=p["cpr"], bits=p["bits"], theta_0=p["theta_0"], n=3, method=p["integrator"], k=p["k"])


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


def script(t):
    return {**{c: wrap16(math.floor(k * t)) for c, k in zip(COUNTS, RATES)}}


DEFINITION = Definition(
    name="Omni3Odometry",
    description="Three-wheel omni odometry from wheel encoders (docs/models.md §4, §8)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("R_b", 0.2, "m", "distance from the centre to each wheel", gt=0.0),
        parameter("theta_0", 0.0, "rad", "angular position of wheel 1 from body x"),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count_1", "wheel 1 encoder counter reading"),
        counter_input("count_2", "wheel 2 encoder counter reading"),
        counter_input("count_3", "wheel 3 encoder counter reading"),
        *odometry_outputs(lateral=True),
    ],
    adapter=Adapter,
    script=script,
    cases=(dict(theta_0=0.3, R_b=0.3, k=0.0),),
)
