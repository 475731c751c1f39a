"""The models as plain numpy code: no I/O, no FMI, no buses (MODELS.md).

Every function broadcasts over leading batch dimensions; a pose has shape (..., 3).
"""

from .diffdrive import DiffDrive
from .integrate import METHODS, body_step, rk4, sinc, unicycle_step, wrap_angle

__all__ = ["DiffDrive", "METHODS", "body_step", "rk4", "sinc", "unicycle_step", "wrap_angle"]
