"""TricycleOdometryCan: the TricycleOdometry estimator (steered-wheel encoder) fed by WMR_ENC_01 (Ticks0) and
WMR_STEER frames from an FMI-LS-BUS CAN Low-Cut terminal (FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import parameter
from wmr_fmu.fmi.lsbus import odometry_can

DEFINITION = odometry_can(
    "TricycleOdometryCan", "Tricycle", "docs/models.md §4, §6",
    [parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
     parameter("l", 0.5, "m", "rear track", gt=0.0),
     parameter("r", 0.1, "m", "radius of the encoded steered wheel", gt=0.0)],
    wheels=("steered",), steer=True)
