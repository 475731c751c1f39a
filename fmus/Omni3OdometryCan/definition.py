"""Omni3OdometryCan: the Omni3Odometry estimator fed by WMR_ENC_01 (wheels 1, 2) and WMR_ENC_23 (Ticks2: wheel 3;
Ticks3 ignored) frames from an FMI-LS-BUS CAN Low-Cut terminal (FMI 3, native only; docs/lsbus_fmus.md)."""

from wmr_fmu.fmi.definition import parameter
from wmr_fmu.fmi.lsbus import odometry_can

DEFINITION = odometry_can(
    "Omni3OdometryCan", "Omni3", "docs/models.md §4, §8",
    [parameter("r", 0.05, "m", "wheel radius", gt=0.0),
     parameter("R_b", 0.2, "m", "distance from the centre to each wheel", gt=0.0),
     parameter("theta_0", 0.0, "rad", "angular position of wheel 1 from body x")],
    wheels=("wheel 1", "wheel 2", "wheel 3"), lateral=True)
