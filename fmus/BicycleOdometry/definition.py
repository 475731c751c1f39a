"""BicycleOdometry: odometry from the driven-wheel encoder and the steering angle (docs/models.md §4, §6)."""

import math

from wmr_fmu.fmi.adapters import OdometryAdapter, odometry_outputs
from wmr_fmu.fmi.definition import (Definition, enum_parameter, input_, counter_input, int_input, int_parameter,  # noqa: F401
                                    integrator_parameter, parameter, pose_parameters)
from wmr_fmu.models import _checks
from wmr_fmu.models.odometry import BicycleOdometry

COUNTS = ('count',)
RATES = (3000.0,)  # counts per second of each encoder in the scripted run


class Adapter(OdometryAdapter):
    def make_model(self, p):
        # checked in every drive mode, also where the model ignores it (front drive)
        _checks.in_range("alpha_max", p["alpha_max"], 0.0, math.pi / 2, lo_open=True, hi_open=True)
        return BicycleOdometry(d=p["d"], r=p["r"], cpr=p["cpr"], bits=p["bits"], drive=p["drive"], alpha_max=p["alpha_max"], method=p["integrator"], k=p["k"])


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


def script(t):
    return {**{c: wrap16(math.floor(k * t)) for c, k in zip(COUNTS, RATES)}, "alpha": 0.0 if t < 1.0 else (0.35 if t < 2.5 else -0.5)}


DEFINITION = Definition(
    name="BicycleOdometry",
    description="Bicycle odometry from the driven-wheel encoder and the measured steering angle (docs/models.md §4, §6)",
    variables=[
        parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
        parameter("r", 0.2, "m", "radius of the encoded (driven) wheel", gt=0.0),
        enum_parameter("drive", ("front", "rear"), "front", "BicycleOdometryDrive", "which wheel carries the encoder: front (steered) or rear"),
        parameter("alpha_max", 1.4, "rad", "steering saturation of the rear drive, in (0, pi/2)", gt=0.0, lt=1.5707963267948966),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count", "encoder counter reading of the driven wheel"),
        input_("alpha", 0.0, "rad", "measured steering angle (held over the update interval)"),
        *odometry_outputs(lateral=False),
    ],
    adapter=Adapter,
    script=script,
    cases=(
        dict(drive="rear", alpha_max=0.3),
        dict(integrator="euler", bits=14),
    ),
)
