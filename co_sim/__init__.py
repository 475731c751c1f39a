"""Co-simulation master: systems of FMUs and Python components, Jacobi/Gauss–Seidel stepping,
SSP import/export, recording. See ``co_sim.component`` for the interface every component follows."""

from .component import Component, StepFailed, Variable
from .results import Result
from .ssp import export_ssp, import_ssp
from .system import AlgebraicLoopError, System, SystemDefinitionError

__all__ = ["AlgebraicLoopError", "Component", "Result", "StepFailed", "System", "SystemDefinitionError",
           "Variable", "export_ssp", "import_ssp"]
