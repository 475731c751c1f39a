"""The models as plain numpy code: no I/O, no FMI, no buses (docs/models.md).

Every function broadcasts over leading batch dimensions; a pose has shape (..., 3).
"""

from .ackermann import Ackermann
from .bicycle import BicycleFront, BicycleRear, BicycleSteerRate, Tricycle
from .control import WheelSpeedPI
from .diffdrive import DiffDrive
from .dynamics import (BicycleDynamics, DiffDriveDynamics, MecanumDynamics, OmniDynamics,
                       TrackedDynamics, UnicycleDynamics)
from .integrate import METHODS, body_step, rk4, sinc, unicycle_step, wrap_angle
from .motor import DCMotor
from .odometry import (AckermannOdometry, BicycleOdometry, DiffDriveOdometry, MecanumOdometry,
                       OmniOdometry, TrackedOdometry, TricycleOdometry, wrap_delta)
from .omni import Mecanum, Omni
from .paths import Circle, Lemniscate, Line, SampledPath, Trajectory, drive_inputs, turn_drive_turn
from .sensors import Gyro, WheelEncoder
from .tracked import Tracked
from .trailer import TricycleTrailer
from .unicycle import Unicycle

__all__ = [
    "Ackermann", "BicycleDynamics", "BicycleFront", "BicycleRear", "BicycleSteerRate", "Circle",
    "DCMotor", "DiffDrive", "DiffDriveDynamics", "DiffDriveOdometry", "Gyro", "Lemniscate", "Line",
    "METHODS", "Mecanum", "MecanumDynamics", "MecanumOdometry", "Omni", "OmniDynamics",
    "OmniOdometry", "AckermannOdometry", "BicycleOdometry", "SampledPath", "Tracked",
    "TrackedDynamics", "TrackedOdometry", "Trajectory", "Tricycle", "TricycleOdometry",
    "TricycleTrailer", "Unicycle", "UnicycleDynamics", "WheelEncoder", "WheelSpeedPI",
    "body_step", "drive_inputs", "rk4", "sinc", "turn_drive_turn", "unicycle_step", "wrap_angle",
    "wrap_delta",
]
