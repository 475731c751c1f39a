"""y = k*u + b over each step, evaluated with the input held at the step start (direct feedthrough)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

from _structure import add_dependencies


class Gain(Fmi2Slave):
    DEPENDS = {"y": ("u",)}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k, self.b, self.u, self.y = 1.0, 0.0, 0.0, 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("b", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def to_xml(self, model_options=dict()):
        return add_dependencies(self, super().to_xml(model_options))

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u + self.b
        return True
