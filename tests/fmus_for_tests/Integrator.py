"""x' = u, y = x, exact for an input held over the step (no direct feedthrough)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

from _structure import add_dependencies


class Integrator(Fmi2Slave):
    DEPENDS = {"y": ()}
    UNITS = {"u": "m/s", "y": "m", "x0": "m"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0, self.u, self.y = 0.0, 0.0, 0.0
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def to_xml(self, model_options=dict()):
        return add_dependencies(self, super().to_xml(model_options))

    def exit_initialization_mode(self):
        self.y = self.x0

    def do_step(self, current_time, step_size):
        self.y += self.u * step_size
        return True
