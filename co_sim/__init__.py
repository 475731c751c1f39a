"""Co-simulation master: systems of FMUs and Python components, Jacobi/Gauss–Seidel stepping,
SSP import/export, recording. See ``co_sim.component`` for the interface every component follows."""

from .component import Component, StepFailed, Variable

__all__ = ["Component", "StepFailed", "Variable"]
