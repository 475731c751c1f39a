"""FMI 3.0 slave mixin for pythonfmu3: ``class <Name>(WmrSlave3, Fmi3Slave)``."""

from __future__ import annotations

from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.variables import Boolean, Enumeration, Float64, Int32, UInt64

from .core import SlaveCore



class _Enumeration(Enumeration):
    """pythonfmu3 0.3.4's Enumeration lacks the scalar shape that get_int64/set_int64 read."""

    dimensions = []

    def size(self, vars):
        return 1


_TYPES = {"Real": Float64, "Integer": Int32, "Enumeration": _Enumeration, "Boolean": Boolean}
_TYPES["UInt64"] = UInt64  # encoder counters (docs/fmus_counters.md)


class WmrSlave3(SlaveCore):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core_init(self.resources)
        self.modelName = self.fmu_name
        self.description = self._def.description
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       description="simulation time",
                                       getter=lambda: self._time, setter=lambda v: None), nested=False)
        for var in self._def.variables:
            kw = {}
            if var.type == "Enumeration":
                kw["declared_type"] = var.enum_type
            self.register_variable(_TYPES[var.type](
                var.name,
                causality=Fmi3Causality[var.causality],
                variability=Fmi3Variability[var.variability],
                initial=Fmi3Initial[var.initial] if var.initial else None,
                description=var.description,
                getter=lambda var=var: self._get(var),
                setter=lambda value, var=var: self._set_checked(var, value),
                **kw,
            ), nested=False)

    def _set_checked(self, var, value):
        if var.causality == "output":
            err = TypeError(f"{var.name} is an output and cannot be set")
            self._fail(err, self._status_error)
        self._set(var, value)

    _status_error = Fmi3Status.error

    def enter_initialization_mode(self):
        self._core_enter_init()

    def exit_initialization_mode(self):
        self._core_exit_init(Fmi3Status.error)

    def terminate(self):
        self._core_terminate()

    def do_step(self, current_time, step_size):
        # pythonfmu3 returns the status of a result object to the host: a clean fmi3Error
        return self._core_do_step(current_time, step_size, Fmi3Status.error,
                                  refuse=lambda: Fmi3StepResult(status=Fmi3Status.error))

    def _get_fmu_state(self):
        return self._core_get_state()

    def _set_fmu_state(self, state):
        self._core_set_state(state)
