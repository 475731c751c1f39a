"""BicycleOdometryCan: the BicycleOdometry estimator fed by WMR_ENC_01 (Ticks0: the driven wheel) and WMR_STEER
frames from an FMI-LS-BUS CAN Low-Cut terminal (FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import enum_parameter, parameter
from wmr_fmu.fmi.lsbus import odometry_can

DEFINITION = odometry_can(
    "BicycleOdometryCan", "Bicycle", "docs/models.md §4, §6",
    [parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel", gt=0.0),
     parameter("r", 0.2, "m", "radius of the encoded (driven) wheel", gt=0.0),
     enum_parameter("drive", ("front", "rear"), "front", "BicycleOdometryDrive",
                    "which wheel carries the encoder: front (steered) or rear"),
     parameter("alpha_max", 1.4, "rad", "steering saturation of the rear drive, in (0, pi/2)", gt=0.0,
               lt=1.5707963267948966)],
    wheels=("driven",), steer=True)
