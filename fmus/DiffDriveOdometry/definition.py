"""DiffDriveOdometry: dead reckoning from two wrapping wheel encoders (docs/models.md §4)."""

import math

from wmr_fmu.fmi.adapters import OdometryAdapter, odometry_outputs
from wmr_fmu.fmi.definition import Definition, counter_input, int_parameter, integrator_parameter, parameter, pose_parameters
from wmr_fmu.models.odometry import DiffDriveOdometry


class Adapter(OdometryAdapter):
    def make_model(self, p):
        return DiffDriveOdometry(r=p["r"], L=p["L"], cpr=p["cpr"], bits=p["bits"], method=p["integrator"], k=p["k"])


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


def script(t):
    """A left turn read by 1024-count, 16-bit encoders; the right counter wraps near t = 3.6 s."""
    return {"count_L": wrap16(math.floor(4000.0 * t)), "count_R": wrap16(math.floor(9000.0 * t))}


DEFINITION = Definition(
    name="DiffDriveOdometry",
    description="Differential-drive odometry from wrapping wheel encoders, pose and its variances (docs/models.md §4)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("L", 0.3, "m", "wheel separation", gt=0.0),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", ge=0.0),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count_L", "left encoder counter reading"),
        counter_input("count_R", "right encoder counter reading"),
        *odometry_outputs(),
    ],
    adapter=Adapter,
    script=script,
    cases=(
        dict(integrator="euler", bits=12, k=0.0),
        dict(integrator="rk2", r=0.08, L=0.5, cpr=333, x0=1.0, phi0=-2.0),
    ),
)
