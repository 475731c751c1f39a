"""The one interface the co-simulation master steps: FMU instances and Python components alike.

A component has a ``name`` and ``variables`` (name -> :class:`Variable`: causality,
type, unit, description, start, and for outputs the inputs they depend on directly).
The master drives it in this order::

    c.set_parameters({"r": 0.05})          # optional, before setup
    c.bind(["omega_L"], ["v", "omega"])    # once: inputs it sets / variables it reads, in order
    c.setup(start_time, stop_time)         # initial outputs available after this
    loop:
        c.set_inputs(u)                    # float64 array in bound input order
        c.do_step(t, h)                    # advance [t, t + h]; raise StepFailed on failure
        y = c.get_outputs()                # float64 array in bound output order
    c.terminate()

Values cross the interface as float64 arrays: Integer and Boolean variables travel as
exact floats (0.0/1.0 for Boolean) and the component converts them. ``get_outputs`` may
return an internal buffer that the next call overwrites; the master copies what it keeps.

Optional: ``can_get_set_state = True`` with ``get_state()``/``set_state(state)`` (used to
iterate algebraic loops), ``log()`` (recent log text, quoted when a step fails).

A Python component subclasses :class:`Component`, fills ``variables`` and implements
``do_step``; inside it ``self.input(name)`` reads a bound input and
``self.set_output(name, value)`` writes an output. ``Variable.depends_on`` of an output
lists the inputs that reach it within the same step (direct feedthrough); ``None`` means
all inputs, ``()`` none — it decides Gauss–Seidel order and algebraic loops.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

CAUSALITIES = ("input", "output", "parameter", "calculatedParameter", "local", "independent",
               "structuralParameter")
TYPES = ("Real", "Integer", "Boolean")


class StepFailed(RuntimeError):
    """A component could not complete a step (carries the component's log)."""

    def __init__(self, instance: str, time: float, message: str, log: str = ""):
        self.instance, self.time, self.log = instance, time, log
        text = f"instance {instance!r} failed its step at t = {time:.9g} s: {message}"
        if log:
            text += f"\n--- log of {instance!r} ---\n{log.rstrip()}"
        super().__init__(text)


@dataclass(frozen=True)
class Variable:
    name: str
    causality: str
    type: str = "Real"
    unit: str | None = None
    description: str = ""
    start: Any = None
    depends_on: tuple[str, ...] | None = None  # outputs: direct-feedthrough inputs; None = all

    def __post_init__(self):
        if self.causality not in CAUSALITIES:
            raise ValueError(f"variable {self.name!r}: causality must be one of "
                             f"{', '.join(CAUSALITIES)}, got {self.causality!r}")
        if self.type not in TYPES + ("String", "Enumeration", "Binary", "Clock"):
            raise ValueError(f"variable {self.name!r}: type must be one of {', '.join(TYPES)}, "
                             f"got {self.type!r}")


class Component(ABC):
    """Base of everything the master steps (see the module docstring for the protocol)."""

    name: str = ""
    variables: Mapping[str, Variable] = {}
    can_get_set_state: bool = False

    def bind(self, inputs: Sequence[str], outputs: Sequence[str]) -> None:
        """Fix the order of the arrays exchanged by set_inputs/get_outputs."""
        for n, want in [(n, "input") for n in inputs] + [(n, "output") for n in outputs]:
            v = self.variables.get(n)
            if v is None:
                raise KeyError(f"{self.name!r} has no variable {n!r}")
            if want == "input" and v.causality not in ("input", "parameter"):
                raise ValueError(f"{self.name}.{n} is a {v.causality}, not an input")
        self.bound_inputs, self.bound_outputs = list(inputs), list(outputs)
        self._in_index = {n: i for i, n in enumerate(self.bound_inputs)}
        self._out_index = {n: i for i, n in enumerate(self.bound_outputs)}
        self._u = np.array([_start(self.variables[n]) for n in self.bound_inputs], dtype=float)
        self._y = np.array([_start(self.variables[n]) for n in self.bound_outputs], dtype=float)

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Parameters before setup; a Python component keeps them in ``self.parameters``."""
        for n in values:
            if n not in self.variables:
                raise KeyError(f"{self.name!r} has no variable {n!r}")
        self.parameters = {**getattr(self, "parameters", {}), **values}

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        """Prepare to step from start_time; initial outputs must be readable afterwards."""

    def set_inputs(self, values: np.ndarray) -> None:
        self._u[:] = values

    @abstractmethod
    def do_step(self, t: float, h: float) -> None:
        """Advance from t to t + h [s] with the inputs held; raise StepFailed on failure."""

    def get_outputs(self) -> np.ndarray:
        return self._y

    def get_state(self) -> Any:
        raise NotImplementedError(f"{self.name!r} cannot get its state")

    def set_state(self, state: Any) -> None:
        raise NotImplementedError(f"{self.name!r} cannot set its state")

    def terminate(self) -> None:
        """Release resources; called once, also after a failed run."""

    def log(self) -> str:
        return ""

    # helpers for Python components
    def input(self, name: str) -> float:
        """A bound input's value; an unconnected one keeps its parameter value or start."""
        i = self._in_index.get(name)
        if i is not None:
            return float(self._u[i])
        return float(getattr(self, "parameters", {}).get(name, _start(self.variables[name])))

    def set_output(self, name: str, value: float) -> None:
        i = self._out_index.get(name)
        if i is not None:
            self._y[i] = value


def _start(v: Variable) -> float:
    if v.start is None:
        return 0.0
    if isinstance(v.start, str):
        return 1.0 if v.start.lower() == "true" else 0.0 if v.start.lower() == "false" else float(v.start)
    return float(v.start)
