"""DiffDriveOdometryCan: the DiffDriveOdometry estimator fed by WMR_ENC_01 frames from an FMI-LS-BUS CAN
Low-Cut terminal, with the bridge's frame checks; pose out as outputs and WMR_ODOM_POSE/WMR_ODOM_TWIST frames
(FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import parameter
from wmr_fmu.fmi.lsbus import odometry_can

DEFINITION = odometry_can(
    "DiffDriveOdometryCan", "DiffDrive", "docs/models.md §4",
    [parameter("r", 0.05, "m", "wheel radius", gt=0.0), parameter("L", 0.3, "m", "wheel separation", gt=0.0)],
    wheels=("left", "right"))
