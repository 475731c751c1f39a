"""Counts steps (output n, Integer) and fails the step that starts at or after t_fail."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from _structure import add_dependencies


class Failing(Fmi2Slave):
    DEPENDS = {"n": (), "y": ()}
    UNITS = {"y": "rad/s", "t_fail": "s"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t_fail, self.n, self.y = 0.5, 0, 0.0
        self.register_variable(Real("t_fail", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("n", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def to_xml(self, model_options=dict()):
        return add_dependencies(self, super().to_xml(model_options))

    def do_step(self, current_time, step_size):
        if current_time >= self.t_fail - 1e-12:
            self.log(f"motor stalled at t={current_time:.3f}", status=Fmi2Status.error)
            return False
        self.n += 1
        self.y = float(self.n)
        return True
