"""FMI 2.0 slave mixin for pythonfmu: ``class <Name>(WmrSlave2, Fmi2Slave)``."""

from __future__ import annotations

from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from .core import SlaveCore

_TYPES = {"Real": Real, "Integer": Integer, "Enumeration": Integer, "Boolean": Boolean}


class WmrSlave2(SlaveCore):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core_init(self.resources)
        self.modelName = self.fmu_name
        self.description = self._def.description
        for var in self._def.variables:
            self.register_variable(_TYPES[var.fmi2_type if var.type == "UInt64" else var.type](
                var.name,
                causality=Fmi2Causality[var.causality],
                variability=Fmi2Variability[var.variability],
                initial=Fmi2Initial[var.initial] if var.initial and var.causality != "input" else None,
                description=var.description,
                getter=lambda var=var: self._get(var),
                setter=lambda value, var=var: self._set_checked(var, value),
            ), nested=False)

    def _set_checked(self, var, value):
        if var.causality == "output":
            err = TypeError(f"{var.name} is an output and cannot be set")
            self._fail(err, self._status_error)
        self._set(var, value)

    _status_error = Fmi2Status.error
    _fmi = 2

    def enter_initialization_mode(self):
        self._core_enter_init()

    def exit_initialization_mode(self):
        self._core_exit_init(Fmi2Status.error)

    def terminate(self):
        self._core_terminate()

    def do_step(self, current_time, step_size):
        return self._core_do_step(current_time, step_size, Fmi2Status.error)

    def _get_fmu_state(self):
        return self._core_get_state()

    def _set_fmu_state(self, state):
        self._core_set_state(state)
