"""AckermannOdometryCan: the AckermannOdometry estimator fed by WMR_ENC_01 (rear wheels) and WMR_STEER frames
from an FMI-LS-BUS CAN Low-Cut terminal (FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import parameter
from wmr_fmu.fmi.lsbus import odometry_can

DEFINITION = odometry_can(
    "AckermannOdometryCan", "Ackermann", "docs/models.md §4, §7",
    [parameter("d", 2.5, "m", "wheelbase", gt=0.0),
     parameter("l", 1.5, "m", "track", gt=0.0),
     parameter("r", 0.3, "m", "rear wheel radius", gt=0.0),
     parameter("alpha_max", 0.6, "rad", "saturation of the virtual steering angle", gt=0.0, lt=1.5707963267948966)],
    wheels=("rear-left", "rear-right"), steer=True)
