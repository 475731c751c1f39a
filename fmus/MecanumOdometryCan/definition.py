"""MecanumOdometryCan: the MecanumOdometry estimator fed by WMR_ENC_01/WMR_ENC_23 frames from an FMI-LS-BUS CAN
Low-Cut terminal (FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import parameter
from wmr_fmu.fmi.lsbus import odometry_can

DEFINITION = odometry_can(
    "MecanumOdometryCan", "Mecanum", "docs/models.md §8",
    [parameter("r", 0.05, "m", "wheel radius", gt=0.0), parameter("l_x", 0.2, "m", "half wheelbase", gt=0.0),
     parameter("l_y", 0.15, "m", "half track", gt=0.0)],
    wheels=("front-left", "front-right", "rear-left", "rear-right"), lateral=True)
