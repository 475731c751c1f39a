"""TrackedOdometryCan: the TrackedOdometry (skid-steer) estimator fed by WMR_ENC_01 frames from an FMI-LS-BUS
CAN Low-Cut terminal (FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import parameter
from wmr_fmu.fmi.lsbus import odometry_can

DEFINITION = odometry_can(
    "TrackedOdometryCan", "Tracked", "docs/models.md §8",
    [parameter("r", 0.1, "m", "sprocket radius", gt=0.0), parameter("B", 0.5, "m", "track separation", gt=0.0),
     parameter("chi", 1.0, "1", "terrain factor >= 1", ge=1.0),
     parameter("x_v", 0.0, "m", "longitudinal position of the vehicle ICR")],
    wheels=("left sprocket", "right sprocket"), lateral=True)
