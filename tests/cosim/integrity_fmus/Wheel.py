"""A wheel with parameters of every FMI 2 type: x' = sgn * r * omega, count = cpr * steps.

Refuses cpr <= 0 (log message naming cpr, status Error at initialisation), like the
catalog's encoders. Units: r, x in m, omega in rad/s.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String

from _structure import add_dependencies


class Wheel(Fmi2Slave):
    DEPENDS = {"x": (), "count": (), "tag": ()}
    UNITS = {"r": "m", "x": "m", "omega": "rad/s", "x0": "m"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.r, self.x0, self.cpr, self.forward, self.label = 0.05, 0.0, 1024, True, "w"
        self.omega, self.x, self.count, self.tag = 0.0, 0.0, 0, 0
        for name in ("r", "x0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Integer("cpr", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Boolean("forward", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(String("label", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("omega", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Integer("tag", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))

    def to_xml(self, model_options=dict()):
        return add_dependencies(self, super().to_xml(model_options))

    def exit_initialization_mode(self):
        if self.cpr <= 0:
            raise ValueError(f"cpr must be > 0, got {self.cpr}")
        self.x = self.x0
        self.tag = len(self.label)

    def do_step(self, current_time, step_size):
        self.x += (1.0 if self.forward else -1.0) * self.r * self.omega * step_size
        self.count += self.cpr
        return True
