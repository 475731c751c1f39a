"""MecanumOdometry: odometry from four Mecanum wheel encoders (docs/models.md §4, §8)."""

import math

from wmr_fmu.fmi.adapters import OdometryAdapter, odometry_outputs
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, counter_input, int_input, int_parameter,  # noqa: F401
                                    integrator_parameter, parameter, pose_parameters)
from wmr_fmu.models.odometry import MecanumOdometry

COUNTS = ('count_FL', 'count_FR', 'count_RL', 'count_RR')
RATES = (-2000.0, 6000.0, 5000.0, -1000.0,)  # counts per second of each encoder in the scripted run


class Adapter(OdometryAdapter):
    def make_model(self, p):
        return MecanumOdometry(r=p["r"], l_x=p["l_x"], l_y=p["l_y"], cpr=p["cpr"], bits=p["bits"], method=p["integrator"], k=p["k"])


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


def script(t):
    return {**{c: wrap16(math.floor(k * t)) for c, k in zip(COUNTS, RATES)}}


DEFINITION = Definition(
    name="MecanumOdometry",
    description="Mecanum odometry from four wheel encoders (docs/models.md §4, §8)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("l_x", 0.2, "m", "half wheelbase", gt=0.0),
        parameter("l_y", 0.15, "m", "half track", gt=0.0),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count_FL", "front-left wheel encoder counter reading"),
        counter_input("count_FR", "front-right wheel encoder counter reading"),
        counter_input("count_RL", "rear-left wheel encoder counter reading"),
        counter_input("count_RR", "rear-right wheel encoder counter reading"),
        *odometry_outputs(lateral=True),
    ],
    adapter=Adapter,
    script=script,
    cases=(dict(l_x=0.3, l_y=0.05, integrator='euler'),),
)
